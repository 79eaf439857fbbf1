#!/usr/bin/env python3
"""Oracle: dump what segyio (and numpy, for ObsPy's .npy files) decodes from SEG-Y files.

Usage: segyio_dump.py OUTDIR FILE [FILE ...]

For the i-th FILE it writes OUTDIR/i.json and, when segyio opened it, OUTDIR/i.f32
(every trace, every sample, as little-endian float32, trace after trace). If
FILE.npy exists, OUTDIR/i.npy.f32 holds its samples as little-endian float32.

segyio is opened as a user would: endian big, then little; the geometry it infers
first, and only when that fails, unstructured (ignore_geometry=True).
"""
import json
import os
import sys
import warnings

import numpy as np
import segyio


def try_open(path):
    errors = []
    for endian in ("big", "little"):
        for ignore_geometry in (False, True):
            try:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    f = segyio.open(path, "r", endian=endian, ignore_geometry=ignore_geometry)
                return f, endian, ignore_geometry, [str(w.message) for w in caught], errors
            except Exception as e:  # segyio raises RuntimeError, ValueError, IndexError...
                errors.append(f"{endian}/{'unstructured' if ignore_geometry else 'structured'}: {e}")
    return None, None, None, [], errors


def dump(path, stem):
    out = {"path": path, "opened": False}
    f, endian, unstructured, warns, errors = try_open(path)
    out["errors"] = errors
    if f is not None:
        with f:
            out["opened"] = True
            out["endian"] = endian
            out["unstructured"] = unstructured
            out["warnings"] = warns
            out["format"] = int(f.format) if f.format is not None else None
            out["dtype"] = str(f.dtype)
            out["tracecount"] = int(f.tracecount)
            out["samples"] = [float(s) for s in f.samples]
            out["ext_headers"] = int(f.ext_headers)
            out["text"] = [bytes(f.text[i]).decode("latin-1") for i in range(1 + f.ext_headers)]
            out["bin"] = {str(int(k)): int(v) for k, v in f.bin.items()}
            if not unstructured:
                out["sorting"] = int(f.sorting)
                out["ilines"] = [int(x) for x in f.ilines]
                out["xlines"] = [int(x) for x in f.xlines]
                out["offsets"] = [int(x) for x in f.offsets]
            headers = {}
            for i in range(f.tracecount):
                for k, v in f.header[i].items():
                    headers.setdefault(str(int(k)), []).append(int(v))
            out["headers"] = headers
            data = f.trace.raw[:] if f.tracecount > 0 else np.zeros((0, len(f.samples)))
            np.ascontiguousarray(np.asarray(data).astype("<f4")).tofile(stem + ".f32")
    npy = path + ".npy"
    if os.path.exists(npy):
        a = np.load(npy)
        out["npy_len"] = int(a.size)
        np.ascontiguousarray(a.astype("<f4")).tofile(stem + ".npy.f32")
    with open(stem + ".json", "w") as fh:
        json.dump(out, fh)


def main():
    outdir = sys.argv[1]
    os.makedirs(outdir, exist_ok=True)
    for i, path in enumerate(sys.argv[2:]):
        dump(path, os.path.join(outdir, str(i)))


if __name__ == "__main__":
    main()
