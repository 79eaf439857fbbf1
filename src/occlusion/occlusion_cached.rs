//! The thesis's cached occlusion (ch. 5.1.2, 5.2), faithfully: a box mask pushed through the
//! field along the inline axis, a 2D cache of the current sums between the two active border
//! planes, and for each step `o(x) = o(x−1) + (add − subt)`, where `add` and `subt` are the
//! border planes' (2ry+1)·(2rz+1) sums, sampled voxel by voxel as the thesis's threads do.
//!
//! The four phases, by where the two border planes lie relative to the field:
//! 1. the mask enters from outside (centre < 0): add only, cache only;
//! 2. the centre is inside, the subtraction plane is not: add only, cache and save;
//! 3. both planes inside: add and subtract (most steps);
//! 4. the addition plane has left: subtract only.
//!
//! Accumulators: `Integer` (fixed-point input, exact: the default, bit-identical to the other
//! exact kernels), `F64` (f64 sums of raw visibility: drifts by rounding), and `F32`, the
//! thesis's own arithmetic `o += (add − subt) / N` in f32, kept for the accuracy bench.

use rayon::prelude::*;

use super::prepare::Window;

/// How the cached sweep accumulates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Accumulator {
    Integer,
    F64,
    F32,
}

trait Acc: Copy + Send + Sync + Default + std::ops::AddAssign + std::ops::SubAssign {
    fn of(v: f64) -> Self;
    fn f64(self) -> f64;
}
impl Acc for f64 {
    fn of(v: f64) -> f64 {
        v
    }
    fn f64(self) -> f64 {
        self
    }
}
impl Acc for f32 {
    fn of(v: f64) -> f32 {
        v as f32
    }
    fn f64(self) -> f64 {
        self as f64
    }
}

/// Steps taken in each phase, and samples read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Phases {
    pub steps: [u64; 4],
    pub samples: u64,
}

/// The cached sweep over the window. Returns the per-voxel sums (Integer, F64) or averages
/// over `n_full` (F32), and the phases.
pub fn cached_sums(
    v: &[f64],
    shape: [usize; 3],
    window: Window,
    radii: [usize; 3],
    acc: Accumulator,
    n_full: f64,
) -> (Vec<f64>, Phases) {
    match acc {
        Accumulator::Integer | Accumulator::F64 => sweep::<f64>(v, shape, window, radii, None),
        Accumulator::F32 => sweep::<f32>(v, shape, window, radii, Some(n_full)),
    }
}

fn sweep<T: Acc>(
    v: &[f64],
    shape: [usize; 3],
    window: Window,
    radii: [usize; 3],
    divide: Option<f64>,
) -> (Vec<f64>, Phases) {
    let [ax, ay, az] = shape;
    let [rx, ry, rz] = radii.map(|r| r as isize);
    let [wx, wy, wz] = window.shape;
    let plane = wy * wz;
    let mut out = vec![0.0; wx * plane];
    let mut cache = vec![T::default(); plane];
    let mut border = vec![T::default(); plane];
    let mut phases = Phases::default();
    let ox = window.offset[0] as isize;
    // The border plane p's sums at every (y, z) of the window; samples outside the field are
    // not taken.
    let border_sums = |p: usize, dst: &mut [T]| -> u64 {
        dst.par_chunks_mut(wz.max(1))
            .enumerate()
            .map(|(y, row)| {
                let cy = (window.offset[1] + y) as isize;
                let (y0, y1) = ((cy - ry).max(0), (cy + ry).min(ay as isize - 1));
                let mut taken = 0u64;
                for (z, d) in row.iter_mut().enumerate() {
                    let cz = (window.offset[2] + z) as isize;
                    let (z0, z1) = ((cz - rz).max(0), (cz + rz).min(az as isize - 1));
                    let mut s = T::default();
                    for jj in y0..=y1 {
                        let base = (p * ay + jj as usize) * az;
                        for kk in z0..=z1 {
                            s += T::of(v[base + kk as usize]);
                        }
                    }
                    taken += ((y1 - y0 + 1).max(0) * (z1 - z0 + 1).max(0)) as u64;
                    *d = s;
                }
                taken
            })
            .sum()
    };
    let scale = divide.map(T::of);
    let apply = |cache: &mut [T], border: &[T], add: bool| {
        for (c, &b) in cache.iter_mut().zip(border) {
            let b = match scale {
                Some(n) => T::of(b.f64() / n.f64()),
                None => b,
            };
            if add {
                *c += b;
            } else {
                *c -= b;
            }
        }
    };
    for c in -rx..ox + wx as isize {
        let add_plane = c + rx;
        let sub_plane = c - rx - 1;
        let phase = if c < 0 {
            0
        } else if add_plane >= ax as isize {
            3
        } else if sub_plane < 0 {
            1
        } else {
            2
        };
        phases.steps[phase] += 1;
        if (0..ax as isize).contains(&add_plane) {
            phases.samples += border_sums(add_plane as usize, &mut border);
            apply(&mut cache, &border, true);
        }
        if (0..ax as isize).contains(&sub_plane) {
            phases.samples += border_sums(sub_plane as usize, &mut border);
            apply(&mut cache, &border, false);
        }
        if c >= ox {
            let x = (c - ox) as usize;
            for (o, &s) in out[x * plane..(x + 1) * plane].iter_mut().zip(&cache) {
                *o = s.f64();
            }
        }
    }
    (out, phases)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_sweep_equals_box_sums_and_visits_all_four_phases() {
        let shape = [9, 5, 6];
        let f: Vec<f64> = (0..shape.iter().product::<usize>())
            .map(|i| ((i * 13) % 7) as f64)
            .collect();
        let w = Window {
            offset: [0; 3],
            shape,
        };
        let (out, phases) = cached_sums(&f, shape, w, [2, 1, 1], Accumulator::Integer, 45.0);
        assert!(phases.steps.iter().all(|&s| s > 0), "{phases:?}");
        for x in 0..9isize {
            for y in 0..5isize {
                for z in 0..6isize {
                    let mut want = 0.0;
                    for i in (x - 2).max(0)..=(x + 2).min(8) {
                        for j in (y - 1).max(0)..=(y + 1).min(4) {
                            for k in (z - 1).max(0)..=(z + 1).min(5) {
                                want += f[((i * 5 + j) * 6 + k) as usize];
                            }
                        }
                    }
                    assert_eq!(out[((x * 5 + y) * 6 + z) as usize], want);
                }
            }
        }
    }
}
