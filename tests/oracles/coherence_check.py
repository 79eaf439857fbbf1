#!/usr/bin/env python3
"""Oracle for semblance (Marfurt et al. 1998, C2) and eigenstructure coherence (Gersztenkorn &
Marfurt 1999, C3), in float64 numpy, from the papers' definitions.

Usage:
  coherence_check.py AMP.f32 I J K A B W DIP_MAX DIP_STEP OUTDIR

AMP.f32 is a volume (little-endian f32, C order, I x J x K). For every sample t of trace (i, j),
the analysis window is the traces (i+di, j+dj), |di| <= A, |dj| <= B, inside the survey and
without a non-finite sample (a trace with one is left out), over the times t+k, |k| <= W,
0 <= t+k < K. Along a dip (p, q) the trace (di, dj) is read at t + k + p*di + q*dj by linear
interpolation (numpy.interp, which repeats the end samples beyond the trace). With U the J x K'
matrix of the window's samples:

  C2 = sum_k (sum_j U[j, k])^2 / (J * sum U^2)
  C3 = max eigenvalue of U U^T / trace(U U^T)       (numpy.linalg.eigvalsh)

A window with sum U^2 == 0 gives 1; a trace that is not valid gives NaN. Writes
semblance.f32 and coherence.f32 (dips (0, 0) only) and semblance_dip.f32 and coherence_dip.f32
(the maximum over p, q in -DIP_MAX..DIP_MAX by DIP_STEP) to OUTDIR, as float32.
"""
import os
import sys

import numpy as np


def measures(x, valid, i, j, a, b, w, dips):
    """C2 and C3 at every t of trace (i, j): arrays (len(dips), K) each."""
    ni, nj, nk = x.shape
    offs = [(di, dj) for di in range(-a, a + 1) for dj in range(-b, b + 1)
            if 0 <= i + di < ni and 0 <= j + dj < nj and valid[i + di, j + dj]]
    t = np.arange(nk)[:, None]
    k = np.arange(-w, w + 1)[None, :]
    inside = (t + k >= 0) & (t + k < nk)            # the window clipped at the trace's ends
    grid = np.arange(nk, dtype=np.float64)
    c2 = np.empty((len(dips), nk))
    c3 = np.empty((len(dips), nk))
    for n, (p, q) in enumerate(dips):
        # U[t, trace, k]; samples outside the clipped window are 0, so they add nothing.
        u = np.stack([np.interp((t + k + p * di + q * dj).ravel(), grid, x[i + di, j + dj]).reshape(t.shape[0], k.shape[1])
                      for di, dj in offs], axis=1)
        u = u * inside[:, None, :]
        energy = (u * u).sum(axis=(1, 2))
        stack = (u.sum(axis=1) ** 2).sum(axis=1)
        cov = np.einsum("tak,tbk->tab", u, u)
        lam = np.linalg.eigvalsh(cov)[:, -1]
        tr = np.trace(cov, axis1=1, axis2=2)
        zero = energy == 0
        with np.errstate(invalid="ignore", divide="ignore"):
            c2[n] = np.where(zero, 1.0, stack / (len(offs) * energy))
            c3[n] = np.where(zero, 1.0, lam / tr)
    return c2, c3


def main(args):
    shape = tuple(map(int, args[1:4]))
    a, b, w = map(int, args[4:7])
    dip_max, dip_step = float(args[7]), float(args[8])
    out = args[9]
    x = np.fromfile(args[0], dtype="<f4").reshape(shape).astype(np.float64)
    valid = np.isfinite(x).all(axis=-1)
    steps = np.arange(-dip_max, dip_max + dip_step / 2, dip_step)
    dips = [(p, q) for p in steps for q in steps]
    flat = [n for n, d in enumerate(dips) if d == (0.0, 0.0)]
    res = {name: np.full(shape, np.nan) for name in ["semblance", "coherence", "semblance_dip", "coherence_dip"]}
    for i in range(shape[0]):
        for j in range(shape[1]):
            if not valid[i, j]:
                continue
            c2, c3 = measures(x, valid, i, j, a, b, w, dips)
            res["semblance"][i, j] = c2[flat[0]]
            res["coherence"][i, j] = c3[flat[0]]
            res["semblance_dip"][i, j] = c2.max(axis=0)
            res["coherence_dip"][i, j] = c3.max(axis=0)
    for name, v in res.items():
        v.astype("<f4").tofile(os.path.join(out, name + ".f32"))


if __name__ == "__main__":
    main(sys.argv[1:])
