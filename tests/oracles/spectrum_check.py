#!/usr/bin/env python3
"""Oracle for the occlusion spectrum: numpy.histogram2d over raw volumes.

Usage:
  spectrum_check.py OCC.f32 AMP.f32 I J K LO HI BINS BRICK [I0 I1 J0 J1 K0 K1]

OCC.f32 and AMP.f32 are one level of the occlusion and amplitude volumes (little-endian f32,
C order, shape I x J x K, NaN where invalid). A voxel counts where both are finite (and inside
the half-open voxel box I0:I1, J0:J1, K0:K1 if given). Intensity is clip((a - LO)/(HI - LO), 0, 1)
in float64 (a step at LO when HI <= LO), occlusion is clipped to [0, 1]; the histogram is
numpy.histogram2d(occlusion, intensity, BINS, range=[[0, 1], [0, 1]]).

Prints JSON: {"counts": [... BINS*BINS, occlusion bins outer ...], "voxels": n,
"skipped_invalid": m}, where m counts the voxels (inside the box) that are invalid in either
volume but lie in an occlusion brick (BRICK^3 blocks) holding any non-NaN value: the bricks a
store keeps.
"""
import json
import sys

import numpy as np


def main(a):
    shape = tuple(map(int, a[2:5]))
    lo, hi = float(a[5]), float(a[6])
    bins, brick = int(a[7]), int(a[8])
    occ = np.fromfile(a[0], dtype="<f4").reshape(shape)
    amp = np.fromfile(a[1], dtype="<f4").reshape(shape)
    box = np.zeros(shape, dtype=bool)
    if len(a) > 9:
        i0, i1, j0, j1, k0, k1 = map(int, a[9:15])
        box[i0:i1, j0:j1, k0:k1] = True
    else:
        box[...] = True
    # Bricks the store keeps: those with any non-NaN occlusion voxel.
    stored = np.zeros(shape, dtype=bool)
    for i in range(0, shape[0], brick):
        for j in range(0, shape[1], brick):
            for k in range(0, shape[2], brick):
                block = (slice(i, i + brick), slice(j, j + brick), slice(k, k + brick))
                stored[block] = bool(np.any(~np.isnan(occ[block])))
    valid = np.isfinite(occ) & np.isfinite(amp) & box
    a64 = amp[valid].astype(np.float64)
    if hi > lo:
        s = np.clip((a64 - lo) / (hi - lo), 0.0, 1.0)
    else:
        s = np.where(a64 >= lo, 1.0, 0.0)
    o = np.clip(occ[valid].astype(np.float64), 0.0, 1.0)
    h, _, _ = np.histogram2d(o, s, bins=bins, range=[[0.0, 1.0], [0.0, 1.0]])
    skipped = int(np.count_nonzero(box & stored & ~(np.isfinite(occ) & np.isfinite(amp))))
    print(json.dumps({
        "counts": [int(c) for c in h.astype(np.int64).ravel()],
        "voxels": int(valid.sum()),
        "skipped_invalid": skipped,
    }))


if __name__ == "__main__":
    main(sys.argv[1:])
