//! Subvolumes (the thesis's subvolume extraction): `--region IL0:IL1,XL0:XL1,T0:T1` in survey
//! units (inline and crossline numbers, time or depth in the survey's vertical unit, ms for
//! time), resolved against a store's geometry into voxel index ranges.
//!
//! Each range is inclusive (in either order), like a geophysicist's "inlines 1200 to 1300"; a
//! part left empty (`:`, or nothing) means the whole axis, and either end may be left out
//! (`1200:`). Ranges are clipped to the survey; a range that misses the survey entirely is an
//! error naming the axis.

use serde_json::Value;

/// Voxel index ranges at level 0, half-open: `lo[a] .. hi[a]` on axis a (inline, crossline,
/// sample).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct VoxelRegion {
    pub lo: [usize; 3],
    pub hi: [usize; 3],
}

impl VoxelRegion {
    /// The whole volume of `shape`.
    pub fn all(shape: [usize; 3]) -> VoxelRegion {
        VoxelRegion {
            lo: [0; 3],
            hi: shape,
        }
    }

    /// The voxels of level `k` (each axis halved k times) that hold any of this region.
    pub fn at_level(&self, k: usize) -> VoxelRegion {
        VoxelRegion {
            lo: self.lo.map(|l| l >> k),
            hi: self.hi.map(|h| h.div_ceil(1 << k)),
        }
    }

    pub fn shape(&self) -> [usize; 3] {
        [0, 1, 2].map(|a| self.hi[a] - self.lo[a])
    }

    pub fn contains(&self, p: [usize; 3]) -> bool {
        (0..3).all(|a| self.lo[a] <= p[a] && p[a] < self.hi[a])
    }

    /// Whether the box `lo .. hi` overlaps this region.
    pub fn overlaps(&self, lo: [usize; 3], hi: [usize; 3]) -> bool {
        (0..3).all(|a| lo[a] < self.hi[a] && self.lo[a] < hi[a])
    }
}

/// A region as the user wrote it: per axis an optional inclusive (first, last) in survey units.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize)]
pub struct RegionSpec {
    pub axes: [(Option<f64>, Option<f64>); 3],
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RegionError {
    #[error("--region '{text}': {problem} (expected IL0:IL1,XL0:XL1,T0:T1, for example 1200:1300,,500:1500)")]
    Syntax { text: String, problem: String },
    #[error("--region: the {axis} range {first}..{last} lies outside the survey ({lo}..{hi})")]
    Outside {
        axis: &'static str,
        first: f64,
        last: f64,
        lo: f64,
        hi: f64,
    },
    #[error("--region: the store's geometry has no usable '{0}' axis")]
    Geometry(&'static str),
}

const AXES: [&str; 3] = ["inline", "crossline", "sample"];

impl std::str::FromStr for RegionSpec {
    type Err = RegionError;

    fn from_str(text: &str) -> Result<RegionSpec, RegionError> {
        let syntax = |problem: String| RegionError::Syntax {
            text: text.into(),
            problem,
        };
        let parts: Vec<&str> = text.split(',').collect();
        if parts.len() > 3 {
            return Err(syntax(format!("{} ranges, at most 3", parts.len())));
        }
        let mut spec = RegionSpec::default();
        for (a, part) in parts.iter().enumerate() {
            let part = part.trim();
            if part.is_empty() || part == ":" {
                continue;
            }
            let (first, last) = match part.split_once(':') {
                Some((f, l)) => (f.trim(), l.trim()),
                None => (part, part),
            };
            let number = |s: &str| -> Result<Option<f64>, RegionError> {
                if s.is_empty() {
                    return Ok(None);
                }
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .map(Some)
                    .ok_or_else(|| syntax(format!("'{s}' ({} axis) is not a number", AXES[a])))
            };
            // Either order: crossline numbers often run downwards.
            spec.axes[a] = (number(first)?, number(last)?);
        }
        Ok(spec)
    }
}

impl RegionSpec {
    /// Voxel ranges on the grid described by `geometry` (the store's root `geometry`
    /// attribute) of level-0 `shape`.
    pub fn resolve(&self, geometry: &Value, shape: [usize; 3]) -> Result<VoxelRegion, RegionError> {
        let mut region = VoxelRegion::all(shape);
        for a in 0..3 {
            let (first, last) = self.axes[a];
            if first.is_none() && last.is_none() {
                continue;
            }
            // Coordinate of index i: c0 + i·step (step may be negative for line numbers).
            let (c0, step) = if a < 2 {
                let axis = &geometry[if a == 0 { "inlines" } else { "crosslines" }];
                let c0 = axis["first"]
                    .as_f64()
                    .ok_or(RegionError::Geometry(AXES[a]))?;
                let step = axis["step"]
                    .as_f64()
                    .ok_or(RegionError::Geometry(AXES[a]))?;
                (c0, step)
            } else {
                let s = &geometry["samples"];
                let start = s["start"].as_f64().ok_or(RegionError::Geometry("sample"))?;
                let dt = s["interval_us"]
                    .as_f64()
                    .ok_or(RegionError::Geometry("sample"))?
                    / 1000.0;
                (start, dt)
            };
            if step == 0.0 {
                return Err(RegionError::Geometry(AXES[a]));
            }
            let n = shape[a];
            let at = |i: usize| c0 + i as f64 * step;
            let (lo_c, hi_c) = (at(0).min(at(n - 1)), at(0).max(at(n - 1)));
            let f = first.unwrap_or(lo_c);
            let l = last.unwrap_or(hi_c);
            // Indices whose coordinate lies in [f, l] (a tolerance for decimal times).
            let eps = step.abs() * 1e-6;
            let (i_f, i_l) = ((f - c0) / step, (l - c0) / step);
            let (i_lo, i_hi) = (i_f.min(i_l), i_f.max(i_l));
            let lo = (i_lo - eps / step.abs()).ceil().max(0.0);
            let hi = (i_hi + eps / step.abs()).floor().min(n as f64 - 1.0);
            if lo > hi {
                return Err(RegionError::Outside {
                    axis: AXES[a],
                    first: f,
                    last: l,
                    lo: lo_c,
                    hi: hi_c,
                });
            }
            region.lo[a] = lo as usize;
            region.hi[a] = hi as usize + 1;
        }
        Ok(region)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn geometry() -> Value {
        json!({
            "inlines": {"first": 100, "last": 190, "step": 10, "count": 10},
            "crosslines": {"first": 300, "last": 291, "step": -1, "count": 10},
            "samples": {"count": 50, "interval_us": 4000.0, "start": 100.0},
        })
    }

    #[test]
    fn resolves_survey_units_to_voxels() {
        let r: RegionSpec = "120:150,298:295,104:120".parse().unwrap();
        let v = r.resolve(&geometry(), [10, 10, 50]).unwrap();
        assert_eq!(v.lo, [2, 2, 1]);
        assert_eq!(v.hi, [6, 6, 6]);
    }

    #[test]
    fn empty_parts_and_open_ends_take_the_whole_axis() {
        let r: RegionSpec = ",:,140:".parse().unwrap();
        let v = r.resolve(&geometry(), [10, 10, 50]).unwrap();
        assert_eq!(
            v,
            VoxelRegion {
                lo: [0, 0, 10],
                hi: [10, 10, 50]
            }
        );
        let r: RegionSpec = "".parse().unwrap();
        assert_eq!(
            r.resolve(&geometry(), [10, 10, 50]).unwrap(),
            VoxelRegion::all([10, 10, 50])
        );
    }

    #[test]
    fn clips_and_refuses_ranges_outside() {
        let r: RegionSpec = "0:125".parse().unwrap();
        assert_eq!(r.resolve(&geometry(), [10, 10, 50]).unwrap().hi[0], 3);
        let r: RegionSpec = "500:600".parse().unwrap();
        assert!(matches!(
            r.resolve(&geometry(), [10, 10, 50]),
            Err(RegionError::Outside { axis: "inline", .. })
        ));
        assert!("a:b".parse::<RegionSpec>().is_err());
        assert!("1,2,3,4".parse::<RegionSpec>().is_err());
    }

    #[test]
    fn levels_cover_the_region() {
        let v = VoxelRegion {
            lo: [3, 0, 5],
            hi: [9, 4, 6],
        };
        assert_eq!(
            v.at_level(1),
            VoxelRegion {
                lo: [1, 0, 2],
                hi: [5, 2, 3]
            }
        );
    }
}
