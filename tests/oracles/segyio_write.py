#!/usr/bin/env python3
"""Oracle: files written by segyio, and statistics computed by numpy.

Usage:
  segyio_write.py write OUT.sgy FORMAT ENDIAN IL XL NS   write a cube with segyio.create
      (FORMAT 1 = IBM, 5 = IEEE; ENDIAN big|little); prints JSON with the inline and crossline
      numbers and writes OUT.sgy.f32: the samples segyio reads back (little-endian float32).
  segyio_write.py stats FILE.sgy ENDIAN                    numpy statistics of every sample
      segyio reads, as JSON (mean and rms in float64, percentiles by numpy's linear method).
"""
import json
import sys

import numpy as np
import segyio


def cube(il, xl, ns):
    i, j, k = np.meshgrid(np.arange(il), np.arange(xl), np.arange(ns), indexing="ij")
    data = np.sin(0.3 * i + 0.05 * k) * 1000.0 + np.cos(0.7 * j) * 37.5 + k * 0.001
    data = data.astype(np.float32)
    # Values that stress the conversions: zero, negative zero, tiny, large.
    data[0, 0, :4] = [0.0, -0.0, 1.5e-30, -3.0e30]
    return data


def write(out, fmt, endian, il, xl, ns):
    data = cube(il, xl, ns)
    spec = segyio.spec()
    spec.format = fmt
    spec.sorting = segyio.TraceSortingFormat.INLINE_SORTING
    spec.ilines = list(range(10, 10 + 2 * il, 2))
    spec.xlines = list(range(200, 200 + xl))
    spec.samples = list(range(ns))
    spec.endian = endian
    with segyio.create(out, spec) as f:
        tr = 0
        for a, iline in enumerate(spec.ilines):
            for b, xline in enumerate(spec.xlines):
                f.header[tr] = {
                    segyio.su.iline: iline,
                    segyio.su.xline: xline,
                    segyio.su.cdpx: 100000 + 25 * a,
                    segyio.su.cdpy: 200000 + 12 * b,
                    segyio.su.scalco: 1,
                    segyio.su.ns: ns,
                    segyio.su.dt: 2000,
                }
                # segyio converts IBM in place: hand it a copy.
                f.trace[tr] = data[a, b].copy()
                tr += 1
        f.bin.update(hns=ns, hdt=2000, format=fmt)
    with segyio.open(out, endian=endian) as f:
        back = segyio.tools.cube(f)
    np.ascontiguousarray(back.astype("<f4")).tofile(out + ".f32")
    print(json.dumps({"ilines": spec.ilines, "xlines": spec.xlines}))


def stats(path, endian):
    with segyio.open(path, endian=endian, ignore_geometry=True) as f:
        a = f.trace.raw[:].astype(np.float64).ravel()
    finite = a[np.isfinite(a)]
    p = [0.1, 1.0, 50.0, 99.0, 99.9]
    print(json.dumps({
        "count": int(finite.size),
        "nan": int(np.isnan(a).sum()),
        "inf": int(np.isinf(a).sum()),
        "min": float(finite.min()),
        "max": float(finite.max()),
        "mean": float(finite.mean()),
        "rms": float(np.sqrt(np.mean(finite * finite))),
        "percentiles": [float(v) for v in np.percentile(finite.astype(np.float32), p)],
    }))


if __name__ == "__main__":
    if sys.argv[1] == "write":
        write(sys.argv[2], int(sys.argv[3]), sys.argv[4], *map(int, sys.argv[5:8]))
    elif sys.argv[1] == "stats":
        stats(sys.argv[2], sys.argv[3])
    else:
        sys.exit(f"unknown mode {sys.argv[1]}")
