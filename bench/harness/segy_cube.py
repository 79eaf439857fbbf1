#!/usr/bin/env python3
"""segyio peer: read a whole SEG-Y cube into numpy with segyio.tools.cube.

    segy_cube.py PATH [--stats]

Prints one JSON line: the cube shape and dtype, and the in-process seconds of
the cube() call alone (the harness times the whole process from outside).
With --stats it also prints min/max/mean/rms in float64 and the percentiles (used once, untimed,
to cross-check seisocc's numbers; not part of the timed runs).
"""
import json
import sys
import time

import numpy as np
import segyio


PERCENTILES = [0.1, 1.0, 50.0, 99.0, 99.9]


def main():
    path = sys.argv[1]
    t0 = time.perf_counter()
    cube = segyio.tools.cube(path)  # inline/crossline at bytes 189/193 (defaults)
    out = {"shape": list(cube.shape), "dtype": str(cube.dtype),
           "cube_s": time.perf_counter() - t0}
    if "--stats" in sys.argv[2:]:
        d = cube.astype(np.float64)
        out["stats"] = {"min": float(d.min()), "max": float(d.max()),
                        "mean": float(d.mean()), "rms": float(np.sqrt((d * d).mean())),
                        # numpy's linear percentiles, the definition seisocc approximates
                        "percentiles": {str(p): float(v) for p, v in zip(
                            PERCENTILES, np.percentile(cube.ravel(), PERCENTILES))}}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
