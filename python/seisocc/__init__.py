"""seisocc from Python: a thin layer over the ``seisocc`` binary (``$SEISOCC_BIN`` or the PATH).

- ``seisocc.dask.run(store, client)``: a store's plan of tasks (``seisocc plan``) on a Dask
  cluster, then finalized;
- ``seisocc.occlusion(array, radius=…, mapping=…)``: the occlusion of a numpy volume by the
  binary's exact kernels;
- ``seisocc.open(path)``: a store's volume as an xarray DataArray (zarr-python reads it).

A wrapper of the binary rather than an extension module: the binary is the one build that is
tested, a task is a process either way (a worker that dies takes nothing down with it), and
array jobs and Dask then run the very same command.
"""
import os
import tempfile

import numpy as np

from ._binary import SeisoccError, binary, call

__all__ = ["SeisoccError", "binary", "call", "occlusion", "open"]


def occlusion(array, radius=4, mapping="linear", mask="box", boundary="zero", range=None, brick=64, **options):
    """The occlusion of the 3D volume ``array`` (inline, crossline, sample; NaN invalid) as
    float32, computed by ``seisocc occlusion``: ``radius``, ``mapping`` (the CLI's specs),
    ``mask``, ``boundary``, ``range`` (lo, hi) and any other option of the command, by name
    (``range_sigma=0.1`` → ``--range-sigma 0.1``)."""
    data = np.ascontiguousarray(array, dtype=np.float32)
    if data.ndim != 3:
        raise ValueError(f"a 3D volume, not {data.ndim}D")
    with tempfile.TemporaryDirectory(prefix="seisocc-") as tmp:
        raw = os.path.join(tmp, "volume.f32")
        data.astype("<f4").tofile(raw)
        store = os.path.join(tmp, "volume.zarr")
        dims = ",".join(str(n) for n in data.shape)
        call("import-raw", raw, "--dims", dims, "-o", store, "--brick", brick)
        args = ["occlusion", store, "--radius", radius, "--mapping", mapping, "--mask", mask, "--boundary", boundary]
        if range is not None:
            args += ["--range", f"{range[0]}:{range[1]}"]
        for name, value in options.items():
            flag = "--" + name.replace("_", "-")
            args += [flag] if value is True else [flag, value]
        call(*args)
        return _read_level(store, "occlusion", 0)


def _read_level(store, volume, level):
    import warnings

    import zarr

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = zarr.open_array(os.path.join(store, volume, str(level)), mode="r")
        return np.asarray(a[...], dtype=np.float32)


def open(path, volume="amplitude", level=0):
    """Volume ``volume`` at ``level`` of the store at ``path`` as a lazy xarray DataArray with
    its dimension names (quantised values decoded by xarray's CF rules)."""
    import warnings

    import xarray as xr

    with warnings.catch_warnings():
        # zarr-python warns of the bricks' numcodecs codecs, which it reads.
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(path, group=volume, consolidated=False)
    return ds[str(level)]
