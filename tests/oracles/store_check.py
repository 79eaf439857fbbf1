#!/usr/bin/env python3
"""Oracles for the brick store: segyio cubes, zarr-python and xarray reads, numpy references.

Usage:
  store_check.py cube FILE.sgy OUT.f32          segyio.tools.cube, reordered to (inline,
      crossline, sample) in file order; prints {"shape": [...]}.
  store_check.py zarr STORE.zarr OUTDIR         every level of amplitude/ read by zarr-python
      (decoded with scale_factor/add_offset, invalid -> NaN) into OUTDIR/level{k}.f32, and the
      group opened by xarray; prints {"levels": [shapes], "xarray": {name: shape}, ...}.
  store_check.py lod IN.f32 I J K OUTDIR        the f64 LOD reference: level k+1 is the mean of
      the existing valid (non-NaN) voxels of each 2x2x2 block of level k, rounded to f32 once.
  store_check.py pad IN.f32 I J K R MODE OUT.f32   numpy.pad of the volume by R on every side,
      MODE zero|clamp|mirror|invalid (constant 0, edge, reflect, constant NaN).
"""
import json
import os
import sys
import warnings

import numpy as np


def cube(path, out):
    import segyio

    for endian in ("big", "little"):
        try:
            f = segyio.open(path, endian=endian)
            break
        except Exception:
            continue
    with f:
        c = segyio.tools.cube(f)
        if f.sorting == segyio.TraceSortingFormat.CROSSLINE_SORTING:
            c = np.swapaxes(c, 0, 1)
    c = np.ascontiguousarray(c.astype("<f4"))
    c.tofile(out)
    print(json.dumps({"shape": list(c.shape)}))


def read_zarr(path, outdir):
    import zarr
    import xarray as xr

    os.makedirs(outdir, exist_ok=True)
    group = zarr.open_group(path, mode="r")
    amp = group["amplitude"]
    levels = sorted(int(k) for k in amp.array_keys() if k.isdigit())
    shapes = []
    for k in levels:
        a = amp[str(k)]
        data = a[...]
        attrs = dict(a.attrs)
        if "scale_factor" in attrs:
            invalid = attrs["_FillValue"]
            mask = data == invalid
            data = data.astype(np.float64) * attrs["scale_factor"] + attrs["add_offset"]
            data[mask] = np.nan
        np.ascontiguousarray(data.astype("<f4")).tofile(os.path.join(outdir, f"level{k}.f32"))
        shapes.append(list(data.shape))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = xr.open_zarr(path, group="amplitude", consolidated=False)
    xarray = {name: list(ds[name].shape) for name in ds.data_vars}
    level0 = ds["0"].values
    np.ascontiguousarray(level0.astype("<f4")).tofile(os.path.join(outdir, "xarray0.f32"))
    print(json.dumps({"levels": shapes, "xarray": xarray, "dims0": list(ds["0"].dims),
                      "root_attrs": sorted(dict(group.attrs).keys())}))


def lod(path, shape, outdir):
    os.makedirs(outdir, exist_ok=True)
    v = np.fromfile(path, dtype="<f4").reshape(shape).astype(np.float64)
    k = 0
    brick_fits = False
    while True:
        k += 1
        i, j, l = v.shape
        pad = np.full((i + i % 2, j + j % 2, l + l % 2), np.nan)
        pad[:i, :j, :l] = v
        blocks = pad.reshape(pad.shape[0] // 2, 2, pad.shape[1] // 2, 2, pad.shape[2] // 2, 2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v = np.nanmean(blocks, axis=(1, 3, 5))
        v = v.astype(np.float32).astype(np.float64)  # each level is stored in f32
        np.ascontiguousarray(v.astype("<f4")).tofile(os.path.join(outdir, f"level{k}.f32"))
        if max(v.shape) <= 1 or k > 12:
            break
    print(json.dumps({"levels": k}))


def pad(path, shape, r, mode, out):
    v = np.fromfile(path, dtype="<f4").reshape(shape)
    if mode == "zero":
        p = np.pad(v, r, mode="constant", constant_values=0)
    elif mode == "clamp":
        p = np.pad(v, r, mode="edge")
    elif mode == "mirror":
        p = np.pad(v, r, mode="reflect")
    else:
        p = np.pad(v, r, mode="constant", constant_values=np.nan)
    np.ascontiguousarray(p.astype("<f4")).tofile(out)
    print(json.dumps({"shape": list(p.shape)}))


if __name__ == "__main__":
    a = sys.argv
    if a[1] == "cube":
        cube(a[2], a[3])
    elif a[1] == "zarr":
        read_zarr(a[2], a[3])
    elif a[1] == "lod":
        lod(a[2], tuple(map(int, a[3:6])), a[6])
    elif a[1] == "pad":
        pad(a[2], tuple(map(int, a[3:6])), int(a[6]), a[7], a[8])
    else:
        sys.exit(f"unknown mode {a[1]}")
