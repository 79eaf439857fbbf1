#!/usr/bin/env python3
"""Oracle for the complex-trace attributes: scipy.signal.hilbert along the samples.

Usage:
  attributes_check.py AMP.f32 I J K DT_S OUTDIR

AMP.f32 is a volume (little-endian f32, C order, I x J x K, NaN traces allowed). Writes
envelope.f32, phase.f32, frequency.f32 and sweetness.f32 to OUTDIR (float32, the same shape):
envelope = |hilbert(x)|, phase = angle(hilbert(x)), frequency = np.gradient(np.unwrap(phase)) /
(2 pi DT_S) in Hz, sweetness = envelope / sqrt(max(|frequency|, 0.01 * Nyquist)), all in
float64 before the cast; a trace with a NaN gives NaN.
"""
import os
import sys

import numpy as np
from scipy.signal import hilbert


def main(a):
    shape = tuple(map(int, a[1:4]))
    dt = float(a[4])
    x = np.fromfile(a[0], dtype="<f4").reshape(shape).astype(np.float64)
    bad = ~np.isfinite(x).all(axis=-1, keepdims=True)
    z = hilbert(np.where(bad, 0.0, x), axis=-1)
    env = np.abs(z)
    phase = np.angle(z)
    freq = np.gradient(np.unwrap(phase, axis=-1), axis=-1) / (2 * np.pi * dt)
    floor = 0.01 * 0.5 / dt
    sweet = env / np.sqrt(np.maximum(np.abs(freq), floor))
    for name, v in [("envelope", env), ("phase", phase), ("frequency", freq), ("sweetness", sweet)]:
        v = np.where(bad, np.nan, v).astype("<f4")
        v.tofile(os.path.join(a[5], name + ".f32"))


if __name__ == "__main__":
    main(sys.argv[1:])
