"""zarr-python reads `seisocc serve`'s /zarr/ view over HTTP and gets the arrays on disk.

    serve_zarr_check.py BASE_URL ID STORE [ID STORE ...]

For each store: every volume's every level read through HTTP (fsspec's HTTP file system, byte
ranges into the shards) equals the level read from the store's files (zarr-python with
numcodecs' shuffle); the group metadata carries OME-Zarr 0.5 multiscales naming each level;
the served array metadata has no `numcodecs.shuffle` (so readers without it open it).
"""

import json
import sys
import urllib.request

import numpy as np
import zarr
import numcodecs.zarr3  # noqa: F401  (registers numcodecs.shuffle for the files on disk)


def main():
    base = sys.argv[1]
    pairs = list(zip(sys.argv[2::2], sys.argv[3::2]))
    checked = 0
    for sid, path in pairs:
        local = zarr.open_group(path, mode="r")
        for name in sorted(local.group_keys()):
            group = local[name]
            levels = group.attrs.get("levels")
            if not isinstance(levels, int):
                continue
            meta = json.load(urllib.request.urlopen(f"{base}/{sid}/{name}/zarr.json"))
            ms = meta["attributes"]["ome"]["multiscales"][0]
            assert meta["attributes"]["ome"]["version"] == "0.5", meta["attributes"]["ome"]
            assert [d["path"] for d in ms["datasets"]] == [str(k) for k in range(levels)], ms
            remote_group = zarr.open_group(f"{base}/{sid}/{name}", mode="r")
            for k in range(levels):
                am = json.load(urllib.request.urlopen(f"{base}/{sid}/{name}/{k}/zarr.json"))
                inner = [c["name"] for c in am["codecs"][0]["configuration"]["codecs"]]
                assert "numcodecs.shuffle" not in inner, inner
                want = local[f"{name}/{k}"][...]
                got = remote_group[str(k)][...]
                assert got.shape == want.shape and got.dtype == want.dtype, (got.shape, want.shape)
                same = (got == want) | (np.isnan(got) & np.isnan(want)) if got.dtype.kind == "f" else got == want
                assert same.all(), f"{sid}/{name}/{k}: {np.count_nonzero(~same)} values differ"
                checked += 1
    print(f"arrays equal: {checked}")


if __name__ == "__main__":
    main()
