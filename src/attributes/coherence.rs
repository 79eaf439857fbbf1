//! Coherence of a window of traces around every sample: Marfurt et al.'s (1998) semblance C2 and
//! Gersztenkorn & Marfurt's (1999) eigenstructure coherence C3, optionally dip-steered.
//!
//! The window around sample t of trace (i, j) is the traces (i + di, j + dj), |di| ≤ a,
//! |dj| ≤ b (`--window a,b,w`, half-widths; default [`DEFAULT_WINDOW`] = 1,1,5: 3 × 3 traces and
//! 11 samples, 44 ms at 4 ms, about one period of a 25 Hz wavelet), over samples t + k, |k| ≤ w.
//! With u_j(t + k) the J traces' samples:
//!
//! - semblance C2 = Σ_k (Σ_j u_j(t+k))² / (J · Σ_k Σ_j u_j(t+k)²);
//! - eigenstructure coherence C3 = λ_max(C) / trace(C), C the J × J covariance
//!   C_ij = Σ_k u_i(t+k) u_j(t+k) (uncentred, as in the paper), λ_max by [`super::eigen`].
//!
//! Both lie in [0, 1] (C3 ≥ C2, as 1ᵀC1 / J ≤ λ_max); 1 where the traces are equal up to a
//! scale (C3) or equal (C2). Everything is computed in f64 and stored as f32.
//!
//! **Dip steering** (`--dip-steered`): the window follows a plane of dip (p, q) samples per trace
//! along inlines and crosslines: trace (di, dj) is read at t + k + p·di + q·dj, linearly
//! interpolated between samples. The dips scanned are p, q ∈ {−[`DIP_MAX`], …, +[`DIP_MAX`]} in
//! steps of [`DIP_STEP`] (±1 sample per trace in steps of ½: 25 dips, which covers the dips of
//! most surveys at their bin size and the synthetic scenes'), and the largest coherence is kept.
//!
//! **Edge cases.**
//! - A trace with an invalid sample (NaN, ±Inf; a missing trace is all NaN) is invalid as a
//!   whole, as for the complex-trace attributes: it is left out of J for every window it lies in.
//! - An invalid centre trace gives NaN at all its samples, so the volume is as sparse as the
//!   survey.
//! - At the survey's sides the window is clipped to the traces there are (J is smaller); at its
//!   top and bottom the vertical window is clipped to the samples there are (|k| ≤ w and
//!   0 ≤ t + k < ns). A dip-steered position beyond the trace's ends reads the end sample (the
//!   clamp `numpy.interp` makes). A window with J = 1 (an isolated trace) gives 1.
//! - A window with zero energy (every sample 0: a muted zone, dead traces) gives **1**. Its
//!   traces are identical, which is what C2 and C3 measure (each is 1 for any set of equal
//!   traces, of any amplitude), and a mute is not a discontinuity: 0 would draw every mute's
//!   edge as a fault, and NaN would make the muted zone invalid for occlusion and rendering,
//!   where it is data.

use std::str::FromStr;

use ndarray::{s, Array3, ArrayView3};
use rayon::prelude::*;

use super::eigen::Eigen;

/// C2 or C3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Measure {
    /// Marfurt et al. 1998's C2.
    Semblance,
    /// Gersztenkorn & Marfurt 1999's C3.
    Coherence,
}

impl Measure {
    pub fn name(self) -> &'static str {
        match self {
            Measure::Semblance => "semblance",
            Measure::Coherence => "coherence",
        }
    }
}

/// Half-widths of the window: traces along inlines and crosslines, samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Window {
    pub inline: usize,
    pub crossline: usize,
    pub samples: usize,
}

pub const DEFAULT_WINDOW: Window = Window {
    inline: 1,
    crossline: 1,
    samples: 5,
};

/// The largest |dip| scanned, samples per trace.
pub const DIP_MAX: f64 = 1.0;
/// The step of the dip scan, samples per trace.
pub const DIP_STEP: f64 = 0.5;
/// The most traces a window may hold (21 × 21): C3 costs J³ per sample.
pub const MAX_TRACES: usize = 441;
/// The most values a window may hold (J × (2w + 1)).
pub const MAX_WINDOW_VALUES: usize = 1 << 20;

impl FromStr for Window {
    type Err = String;
    fn from_str(s: &str) -> Result<Window, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let bad =
            || format!("'{s}' is not IL,XL,T: three half-widths (whole numbers ≥ 0), e.g. 1,1,5");
        if parts.len() != 3 {
            return Err(bad());
        }
        let v: Vec<usize> = parts
            .iter()
            .map(|p| p.parse::<usize>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        Ok(Window {
            inline: v[0],
            crossline: v[1],
            samples: v[2],
        })
    }
}

impl Window {
    /// The most traces in a window.
    pub fn traces(&self) -> usize {
        (2 * self.inline + 1).saturating_mul(2 * self.crossline + 1)
    }

    /// Why this window cannot be used on a survey of `shape`, if it cannot.
    pub fn check(&self, shape: [usize; 3]) -> Result<(), String> {
        let full = [self.inline, self.crossline, self.samples]
            .map(|h| h.saturating_mul(2).saturating_add(1));
        for (axis, (&f, &n)) in ["inlines", "crosslines", "samples"]
            .iter()
            .zip(full.iter().zip(&shape))
        {
            if f > n {
                return Err(format!(
                    "the window ({} {axis} across) is larger than the survey ({n} {axis})",
                    f
                ));
            }
        }
        if self.traces() > MAX_TRACES {
            return Err(format!(
                "the window holds {} traces; at most {MAX_TRACES} (21 × 21)",
                self.traces()
            ));
        }
        if self.traces().saturating_mul(full[2]) > MAX_WINDOW_VALUES {
            return Err(format!(
                "the window holds {} × {} values; at most {MAX_WINDOW_VALUES}",
                self.traces(),
                full[2]
            ));
        }
        Ok(())
    }
}

/// What to compute.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoherenceSpec {
    pub measure: Measure,
    pub window: Window,
    pub dip_steered: bool,
}

impl CoherenceSpec {
    /// The dips (p, q) scanned: (0, 0) alone without dip steering.
    pub fn dips(&self) -> Vec<(f64, f64)> {
        if !self.dip_steered {
            return vec![(0.0, 0.0)];
        }
        let n = (DIP_MAX / DIP_STEP).round() as i64;
        let steps: Vec<f64> = (-n..=n).map(|i| i as f64 * DIP_STEP).collect();
        steps
            .iter()
            .flat_map(|&p| steps.iter().map(move |&q| (p, q)))
            .collect()
    }
}

/// Per-task buffers: the window's samples, the covariance, the eigen-solver's.
struct Work {
    u: Vec<f64>,
    c: Vec<f64>,
    eigen: Eigen,
}

/// The coherence of the traces `inner` (ranges of inlines and crosslines of `data`) of `data`,
/// a region of the survey holding them and every trace within the window's half-widths of them
/// that the survey has (so that the region's sides are the survey's, or beyond the window).
/// Returns inner's inlines × crosslines × samples.
pub fn column(
    spec: &CoherenceSpec,
    data: ArrayView3<f32>,
    inner: [std::ops::Range<usize>; 2],
) -> Array3<f32> {
    let [ni, nj, ns] = [data.shape()[0], data.shape()[1], data.shape()[2]];
    let valid: Vec<bool> = (0..ni * nj)
        .map(|t| {
            data.slice(s![t / nj, t % nj, ..])
                .iter()
                .all(|v| v.is_finite())
        })
        .collect();
    let dips = spec.dips();
    let (a, b, w) = (
        spec.window.inline as isize,
        spec.window.crossline as isize,
        spec.window.samples,
    );
    let (ci, cj) = (inner[0].len(), inner[1].len());
    let rows: Vec<Vec<f32>> = inner[0]
        .clone()
        .into_par_iter()
        .map(|i| {
            let mut work = Work {
                u: Vec::new(),
                c: Vec::new(),
                eigen: Eigen::new(spec.window.traces()),
            };
            let mut row = vec![f32::NAN; cj * ns];
            for (jj, j) in inner[1].clone().enumerate() {
                if !valid[i * nj + j] {
                    continue;
                }
                // The window's valid traces and their offsets.
                let mut traces: Vec<(f64, f64, Vec<f64>)> = Vec::new();
                for di in -a..=a {
                    for dj in -b..=b {
                        let (ti, tj) = (i as isize + di, j as isize + dj);
                        if ti < 0 || tj < 0 || ti >= ni as isize || tj >= nj as isize {
                            continue;
                        }
                        let (ti, tj) = (ti as usize, tj as usize);
                        if valid[ti * nj + tj] {
                            let tr = data
                                .slice(s![ti, tj, ..])
                                .iter()
                                .map(|&v| v as f64)
                                .collect();
                            traces.push((di as f64, dj as f64, tr));
                        }
                    }
                }
                let out = &mut row[jj * ns..(jj + 1) * ns];
                let mut best = vec![f64::NEG_INFINITY; ns];
                for &(p, q) in &dips {
                    // Each trace read along the dip: its samples at t + p·di + q·dj, all t (a
                    // shift constant along the trace, so interpolated once per dip).
                    let shifted: Vec<std::borrow::Cow<[f64]>> = traces
                        .iter()
                        .map(|(di, dj, tr)| {
                            let shift = p * di + q * dj;
                            if shift == 0.0 {
                                std::borrow::Cow::Borrowed(tr.as_slice())
                            } else {
                                (0..ns).map(|t| sample(tr, t as f64 + shift)).collect()
                            }
                        })
                        .collect();
                    for (t, b) in best.iter_mut().enumerate() {
                        let ks = t.saturating_sub(w)..(t + w).min(ns - 1) + 1;
                        *b = b.max(window_value(spec.measure, &shifted, ks, &mut work));
                    }
                }
                for (o, b) in out.iter_mut().zip(&best) {
                    *o = *b as f32;
                }
            }
            row
        })
        .collect();
    Array3::from_shape_fn((ci, cj, ns), |(i, j, t)| rows[i][j * ns + t])
}

/// Trace `tr` at fractional sample `x`, linearly interpolated, clamped to its ends.
fn sample(tr: &[f64], x: f64) -> f64 {
    let last = tr.len() - 1;
    let x = x.clamp(0.0, last as f64);
    // x ≥ 0: truncation is the floor.
    let i = (x as usize).min(last);
    let f = x - i as f64;
    if f == 0.0 || i >= last {
        tr[i]
    } else {
        tr[i] + f * (tr[i + 1] - tr[i])
    }
}

/// C2 or C3 of `traces` (each already read along the dip) over samples `ks`.
fn window_value(
    measure: Measure,
    traces: &[std::borrow::Cow<[f64]>],
    ks: std::ops::Range<usize>,
    work: &mut Work,
) -> f64 {
    let (nj, nk) = (traces.len(), ks.len());
    work.u.clear();
    for tr in traces {
        work.u.extend_from_slice(&tr[ks.clone()]);
    }
    let u = &work.u;
    let energy: f64 = u.iter().map(|v| v * v).sum();
    if energy == 0.0 || !energy.is_finite() {
        return if energy == 0.0 { 1.0 } else { f64::NAN };
    }
    match measure {
        Measure::Semblance => {
            let stacked: f64 = (0..nk)
                .map(|k| {
                    let s: f64 = (0..nj).map(|j| u[j * nk + k]).sum();
                    s * s
                })
                .sum();
            (stacked / (nj as f64 * energy)).min(1.0)
        }
        Measure::Coherence => {
            work.c.clear();
            work.c.resize(nj * nj, 0.0);
            for x in 0..nj {
                for y in 0..=x {
                    let c: f64 = (0..nk).map(|k| u[x * nk + k] * u[y * nk + k]).sum();
                    work.c[x * nj + y] = c;
                    work.c[y * nj + x] = c;
                }
            }
            let trace: f64 = (0..nj).map(|x| work.c[x * nj + x]).sum();
            (work.eigen.largest(&mut work.c, nj) / trace).clamp(0.0, 1.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(measure: Measure, dip: bool) -> CoherenceSpec {
        CoherenceSpec {
            measure,
            window: DEFAULT_WINDOW,
            dip_steered: dip,
        }
    }

    #[test]
    fn windows_parse_and_are_checked() {
        assert_eq!("1,2,3".parse::<Window>().unwrap().crossline, 2);
        for bad in ["1,1", "a,1,1", "-1,1,1", "1,1,1,1", ""] {
            assert!(bad.parse::<Window>().is_err(), "{bad}");
        }
        assert!(DEFAULT_WINDOW.check([3, 3, 11]).is_ok());
        assert!(DEFAULT_WINDOW.check([2, 3, 11]).is_err());
        assert!(DEFAULT_WINDOW.check([3, 3, 10]).is_err());
        let big: Window = "11,11,1".parse().unwrap();
        assert!(big.check([100, 100, 100]).unwrap_err().contains("at most"));
        assert_eq!(spec(Measure::Semblance, true).dips().len(), 25);
    }

    #[test]
    fn equal_dipping_and_zero_traces() {
        // 5 × 5 traces of one wavelet: equal traces give 1; a dip of one sample per inline gives
        // 1 only when steered; all-zero traces give 1; a NaN trace is left out; a NaN centre is NaN.
        let ns = 40;
        let wave = |t: f64| (-(t - 20.0).powi(2) / 8.0).exp() * (t * 0.9).cos();
        let flat = Array3::from_shape_fn((5, 5, ns), |(_, _, t)| wave(t as f64) as f32);
        let dipping =
            Array3::from_shape_fn((5, 5, ns), |(i, _, t)| wave(t as f64 - i as f64) as f32);
        let all = [0..5, 0..5];
        for m in [Measure::Semblance, Measure::Coherence] {
            let c = column(&spec(m, false), flat.view(), all.clone());
            assert!(c.iter().all(|v| (v - 1.0).abs() < 1e-6), "{m:?} flat");
            let plain = column(&spec(m, false), dipping.view(), all.clone());
            let steered = column(&spec(m, true), dipping.view(), all.clone());
            let v = plain[[2, 2, 20]];
            assert!(v < 0.95, "{m:?} unsteered {v}");
            assert!((steered[[2, 2, 20]] - 1.0).abs() < 1e-6, "{m:?} steered");
            let zero = column(
                &spec(m, true),
                Array3::zeros((3, 3, 11)).view(),
                [0..3, 0..3],
            );
            assert!(zero.iter().all(|&v| v == 1.0));
            let mut holes = flat.clone();
            holes.slice_mut(s![1, 1, ..]).fill(f32::NAN);
            holes[[2, 3, 7]] = f32::NAN;
            let c = column(&spec(m, false), holes.view(), all.clone());
            assert!(c.slice(s![1, 1, ..]).iter().all(|v| v.is_nan()));
            assert!(c.slice(s![2, 3, ..]).iter().all(|v| v.is_nan()));
            assert!(
                (c[[2, 2, 20]] - 1.0).abs() < 1e-6,
                "{m:?}: the NaN traces are left out"
            );
        }
    }
}
