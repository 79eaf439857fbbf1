//! Where exported voxels lie in the world: the survey's index → world affine at any level.

use serde_json::Value;

/// Where the voxels of a level lie: index (i, j, k) of level K ↦ world (x, y, z), affine.
///
/// Voxel i of level K is the mean of level-0 voxels 2^K·i .. 2^K·i + 2^K − 1, so it sits at
/// level-0 index f = 2^K·i + (2^K − 1)/2. x, y come from the survey's fitted affine over
/// (inline, crossline) numbers (line numbers themselves where the survey has no coordinates);
/// z is the sample axis in its unit (ms for time, increasing downwards).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Placement {
    /// World position of index (0, 0, 0).
    pub origin: [f64; 3],
    /// World step along each index axis: rows i, j, k.
    pub axes: [[f64; 3]; 3],
    /// What x and y are.
    pub world: &'static str,
}

impl Placement {
    pub fn of_level(geometry: &Value, level: usize) -> Placement {
        let f = (1u64 << level) as f64;
        let c = (f - 1.0) / 2.0;
        let axis = |name: &str| {
            let a = &geometry[name];
            (
                a["first"].as_f64().unwrap_or(0.0),
                a["step"].as_f64().unwrap_or(1.0),
            )
        };
        let (il0, ils) = axis("inlines");
        let (xl0, xls) = axis("crosslines");
        let s = &geometry["samples"];
        let t0 = s["start"].as_f64().unwrap_or(0.0);
        let dt = s["interval_us"]
            .as_f64()
            .filter(|d| *d > 0.0)
            .unwrap_or(1000.0)
            / 1000.0;
        // World (x, y) of (inline number, crossline number).
        let a = &geometry["affine"];
        let pair = |v: &Value| Some([v.get(0)?.as_f64()?, v.get(1)?.as_f64()?]);
        let affine = (|| {
            Some((
                a["inline0"].as_f64()?,
                a["crossline0"].as_f64()?,
                pair(&a["origin"])?,
                pair(&a["per_inline"])?,
                pair(&a["per_crossline"])?,
            ))
        })();
        // An affine whose inline and crossline directions are parallel (coordinates that do
        // not describe a grid) cannot place voxels: line numbers do instead.
        let usable = |pi: [f64; 2], px: [f64; 2]| {
            let det = pi[0] * px[1] - pi[1] * px[0];
            let scale = pi[0].hypot(pi[1]) * px[0].hypot(px[1]);
            det.is_finite() && det.abs() > 1e-9 * scale && scale > 0.0
        };
        let (base, pi, px, world) = match affine {
            Some((i0, x0, o, pi, px)) if usable(pi, px) => {
                let base = [0, 1].map(|d| o[d] + (il0 - i0) * pi[d] + (xl0 - x0) * px[d]);
                (base, pi, px, "survey coordinates (the fitted affine)")
            }
            Some(_) => (
                [il0, xl0],
                [1.0, 0.0],
                [0.0, 1.0],
                "line numbers (the survey's coordinates do not span a grid)",
            ),
            None => (
                [il0, xl0],
                [1.0, 0.0],
                [0.0, 1.0],
                "line numbers (the survey has no coordinates)",
            ),
        };
        let step_i = [pi[0] * ils * f, pi[1] * ils * f, 0.0];
        let step_j = [px[0] * xls * f, px[1] * xls * f, 0.0];
        let step_k = [0.0, 0.0, dt * f];
        let origin = [
            base[0] + c * (step_i[0] + step_j[0]) / f,
            base[1] + c * (step_i[1] + step_j[1]) / f,
            t0 + c * dt,
        ];
        Placement {
            origin,
            axes: [step_i, step_j, step_k],
            world,
        }
    }

    pub fn world(&self, ijk: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|d| self.origin[d] + (0..3).map(|a| ijk[a] * self.axes[a][d]).sum::<f64>())
    }
}
