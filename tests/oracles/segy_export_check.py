#!/usr/bin/env python3
"""Oracle: segyio reads a SEG-Y file seisocc exported, against its source.

Usage:
  segy_export_check.py compare SRC OUT ENDIAN MODE [EXPECT.f32]
      Both files opened by segyio (ENDIAN big|little): the same inline, crossline and sample
      axes, the same sorting, every trace header field equal but the sample count (and delay,
      where the samples were cut). MODE: 'same' (traces equal bit for bit) or 'expect' (the
      cube equals EXPECT.f32, little-endian f32 in C order of the exported grid). Prints JSON.
  segy_export_check.py crossline SRC OUT ENDIAN   rewrite SRC crossline-sorted with segyio
"""
import json
import sys

import numpy as np
import segyio


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def compare(src_path, out_path, endian, mode, expect=None):
    with segyio.open(src_path, "r", endian=endian) as src, segyio.open(out_path, "r", endian=endian) as out:
        for axis in ("ilines", "xlines", "offsets"):
            if not np.array_equal(getattr(src, axis), getattr(out, axis)):
                fail(f"{axis}: {getattr(out, axis)} != source {getattr(src, axis)}")
        if src.sorting != out.sorting:
            fail(f"sorting {out.sorting} != source {src.sorting}")
        if mode == "same":
            if not np.array_equal(src.samples, out.samples):
                fail("sample axis differs")
            a = segyio.tools.collect(src.trace[:])
            b = segyio.tools.collect(out.trace[:])
            if not np.array_equal(a.view(np.uint32), b.view(np.uint32)):
                fail("traces differ from the source's")
        else:
            cube = segyio.tools.cube(out).astype(np.float32)
            if out.sorting == segyio.TraceSortingFormat.CROSSLINE_SORTING:
                cube = cube.transpose(1, 0, 2)  # segyio's cube is (crossline, inline, sample)
            want = np.fromfile(expect, dtype="<f4").reshape(cube.shape)
            if not np.array_equal(cube.view(np.uint32), want.view(np.uint32)):
                bad = np.argwhere(cube.view(np.uint32) != want.view(np.uint32))[0]
                fail(f"value at {tuple(bad)} is {cube[tuple(bad)]}, the store has {want[tuple(bad)]}")
        skip = {segyio.TraceField.TRACE_SAMPLE_COUNT, segyio.TraceField.DelayRecordingTime}
        for t in range(src.tracecount):
            hs, ho = src.header[t], out.header[t]
            for k in hs.keys():
                if k not in skip and hs[k] != ho[k]:
                    fail(f"trace {t}: header field {k} is {ho[k]}, the source's {hs[k]}")
        print(json.dumps({"traces": out.tracecount, "samples": len(out.samples), "format": int(out.format),
                          "sorting": int(out.sorting)}))


def crossline(src_path, out_path, endian):
    with segyio.open(src_path, "r", endian=endian) as src:
        spec = segyio.tools.metadata(src)
        spec.sorting = segyio.TraceSortingFormat.CROSSLINE_SORTING
        spec.endian = endian
        il = src.attributes(segyio.TraceField.INLINE_3D)[:]
        xl = src.attributes(segyio.TraceField.CROSSLINE_3D)[:]
        order = sorted(range(src.tracecount), key=lambda t: (xl[t], il[t]))
        with segyio.create(out_path, spec) as dst:
            dst.text[0] = src.text[0]
            dst.bin = src.bin
            for n, t in enumerate(order):
                dst.header[n] = src.header[t]
                dst.trace[n] = src.trace[t]


if sys.argv[1] == "compare":
    compare(*sys.argv[2:])
else:
    crossline(*sys.argv[2:5])
