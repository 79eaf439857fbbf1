//! Intensity normalisation and visibility mappings: amplitude → S ∈ \[0,1\] → M(S) ∈ \[0,1\].
//!
//! Both run in f64 (an f32 range such as ±3e38 overflows in f32 arithmetic). The mappings are
//! those of Correa & Ma (Fig. 1.5 of the thesis) plus the thesis's seismic ramps (§6.2.1),
//! a 1D transfer function's opacity and a user LUT:
//!
//! | spec | M(S) |
//! |---|---|
//! | `linear` | S |
//! | `truncated:T0,T1` | S where T0 < S < T1, else 0 (the thesis's formula) |
//! | `distance:SIGMA` | S, with a Gaussian weight e^(−d²/2σ²) on the mask (the weight, not the divisor: Correa & Ma's distance-weighted mapping) |
//! | `opacity:TF.json` | α of a 1D transfer function, piecewise linear over S |
//! | `seismic-ramp:C,S[,M]` | clamp((|S − M| − C)/(S − C), 0, 1): symmetric about the middle peak M (default: the normalised median) |
//! | `lut:FILE.csv` | piecewise linear over rows `intensity,visibility` |
//! | `points:S0,M0;S1,M1;…` | piecewise linear over the points given (what the page's painter sends) |

use std::path::{Path, PathBuf};

/// The amplitude range mapped onto [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Normalisation {
    pub lo: f64,
    pub hi: f64,
}

impl Normalisation {
    /// S(a) = (a − lo)·(1 / (hi − lo)), clamped to [0, 1]. A degenerate range (hi ≤ lo, a
    /// constant survey) is a step: 1 at or above `lo`, 0 below. (A reciprocal, not a division:
    /// loops hoist it, and every kernel uses this one formula, so they agree bit for bit.)
    #[inline]
    pub fn apply(&self, a: f64) -> f64 {
        if self.hi > self.lo {
            ((a - self.lo) * (1.0 / (self.hi - self.lo))).clamp(0.0, 1.0)
        } else if a >= self.lo {
            1.0
        } else {
            0.0
        }
    }
}

/// A visibility mapping.
#[derive(Clone, Debug, PartialEq)]
pub enum Mapping {
    Linear,
    Truncated {
        t0: f64,
        t1: f64,
    },
    /// Linear visibility with a spatial Gaussian weight of this σ (voxels) in the numerator.
    Distance {
        sigma: f64,
    },
    /// Piecewise linear (intensity, visibility) points, sorted by intensity: `opacity:` and
    /// `lut:` (read from `source`), `points:` (given inline, no source).
    Table {
        points: Vec<(f64, f64)>,
        source: PathBuf,
        kind: &'static str,
    },
    SeismicRamp {
        c: f64,
        s: f64,
        middle: Option<f64>,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum MappingError {
    #[error("--mapping '{spec}': {problem}")]
    Spec { spec: String, problem: String },
    #[error("{path}: {problem}")]
    File { path: PathBuf, problem: String },
}

fn numbers(
    spec: &str,
    args: &str,
    want: std::ops::RangeInclusive<usize>,
) -> Result<Vec<f64>, MappingError> {
    let bad = |problem: String| MappingError::Spec {
        spec: spec.into(),
        problem,
    };
    let v: Vec<f64> = args
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| bad(format!("'{args}' is not a list of numbers")))?;
    if !want.contains(&v.len()) {
        return Err(bad(format!("expected {want:?} numbers, got {}", v.len())));
    }
    Ok(v)
}

impl std::str::FromStr for Mapping {
    type Err = MappingError;

    fn from_str(spec: &str) -> Result<Mapping, MappingError> {
        let bad = |problem: &str| MappingError::Spec {
            spec: spec.into(),
            problem: problem.into(),
        };
        let (name, args) = spec.split_once(':').unwrap_or((spec, ""));
        match name {
            "linear" if args.is_empty() => Ok(Mapping::Linear),
            "truncated" => {
                let v = numbers(spec, args, 2..=2)?;
                if !(0.0..=1.0).contains(&v[0]) || !(0.0..=1.0).contains(&v[1]) || v[0] >= v[1] {
                    return Err(bad("needs 0 <= T0 < T1 <= 1 (normalised intensities)"));
                }
                Ok(Mapping::Truncated { t0: v[0], t1: v[1] })
            }
            "distance" => {
                let v = numbers(spec, args, 1..=1)?;
                if v[0] <= 0.0 {
                    return Err(bad("SIGMA must be positive (voxels)"));
                }
                Ok(Mapping::Distance { sigma: v[0] })
            }
            "seismic-ramp" => {
                let v = numbers(spec, args, 2..=3)?;
                if v[0] < 0.0 || v[1] <= v[0] || v[1] > 1.0 {
                    return Err(bad("needs 0 <= C < S <= 1 (distances from the middle peak)"));
                }
                if v.len() == 3 && !(0.0..=1.0).contains(&v[2]) {
                    return Err(bad("the middle M must lie in [0, 1]"));
                }
                Ok(Mapping::SeismicRamp {
                    c: v[0],
                    s: v[1],
                    middle: v.get(2).copied(),
                })
            }
            "points" if !args.is_empty() => {
                let mut points = Vec::new();
                for pair in args.split(';') {
                    let v = numbers(spec, pair, 2..=2)?;
                    points.push((v[0], v[1]));
                }
                Ok(Mapping::Table {
                    points: check_points(points, |problem| MappingError::Spec {
                        spec: spec.into(),
                        problem,
                    })?,
                    source: PathBuf::new(),
                    kind: "points",
                })
            }
            "opacity" | "lut" if !args.is_empty() => {
                let path = PathBuf::from(args);
                let points = if name == "opacity" {
                    read_transfer_function(&path)?
                } else {
                    read_lut(&path)?
                };
                Ok(Mapping::Table {
                    points,
                    source: path,
                    kind: if name == "opacity" { "opacity" } else { "lut" },
                })
            }
            _ => Err(bad(
                "expected linear, truncated:T0,T1, distance:SIGMA, opacity:TF.json, seismic-ramp:C,S[,M], lut:FILE.csv or points:S0,M0;S1,M1;…",
            )),
        }
    }
}

impl Mapping {
    /// Fills in what depends on the survey (the seismic ramp's middle: the normalised median).
    pub fn resolved(mut self, median: Option<f64>) -> Mapping {
        if let Mapping::SeismicRamp { middle, .. } = &mut self {
            if middle.is_none() {
                *middle = Some(median.unwrap_or(0.5));
            }
        }
        self
    }

    /// The mapping on LOD level k: a distance weight's σ (in voxels) scaled by 2^-k.
    pub fn at_level(self, k: usize) -> Mapping {
        match self {
            Mapping::Distance { sigma } => Mapping::Distance {
                sigma: sigma / (1u64 << k) as f64,
            },
            m => m,
        }
    }

    /// M(S) for S ∈ [0, 1], in [0, 1].
    #[inline]
    pub fn visibility(&self, s: f64) -> f64 {
        match self {
            Mapping::Linear | Mapping::Distance { .. } => s,
            Mapping::Truncated { t0, t1 } => {
                if *t0 < s && s < *t1 {
                    s
                } else {
                    0.0
                }
            }
            Mapping::SeismicRamp { c, s: top, middle } => {
                let d = (s - middle.unwrap_or(0.5)).abs();
                ((d - c) / (top - c)).clamp(0.0, 1.0)
            }
            Mapping::Table { points, .. } => interpolate(points, s),
        }
    }

    /// The Gaussian σ of a distance-weighted mapping.
    pub fn distance_sigma(&self) -> Option<f64> {
        match self {
            Mapping::Distance { sigma } => Some(*sigma),
            _ => None,
        }
    }

    /// The spec as a user writes it (recorded in the output's attributes).
    pub fn describe(&self) -> String {
        match self {
            Mapping::Linear => "linear".into(),
            Mapping::Truncated { t0, t1 } => format!("truncated:{t0},{t1}"),
            Mapping::Distance { sigma } => format!("distance:{sigma}"),
            Mapping::SeismicRamp { c, s, middle } => match middle {
                Some(m) => format!("seismic-ramp:{c},{s},{m}"),
                None => format!("seismic-ramp:{c},{s}"),
            },
            Mapping::Table { points, kind, .. } if *kind == "points" => {
                let pairs: Vec<String> = points.iter().map(|(s, m)| format!("{s},{m}")).collect();
                format!("points:{}", pairs.join(";"))
            }
            Mapping::Table { source, kind, .. } => format!("{kind}:{}", source.display()),
        }
    }
}

fn interpolate(points: &[(f64, f64)], s: f64) -> f64 {
    let i = points.partition_point(|p| p.0 <= s);
    let v = if i == 0 {
        points[0].1
    } else if i == points.len() {
        points[points.len() - 1].1
    } else {
        let (a, b) = (points[i - 1], points[i]);
        a.1 + (b.1 - a.1) * (s - a.0) / (b.0 - a.0)
    };
    v.clamp(0.0, 1.0)
}

/// The points in range, sorted by intensity, one per intensity.
fn check_points(
    mut points: Vec<(f64, f64)>,
    bad: impl Fn(String) -> MappingError,
) -> Result<Vec<(f64, f64)>, MappingError> {
    if points.is_empty() {
        return Err(bad("no points".into()));
    }
    for (n, &(x, v)) in points.iter().enumerate() {
        if !(0.0..=1.0).contains(&x) || !(0.0..=1.0).contains(&v) {
            return Err(bad(format!(
                "point {} ({x}, {v}): intensity and visibility must lie in [0, 1]",
                n + 1
            )));
        }
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points.dedup_by(|b, a| a.0 == b.0);
    Ok(points)
}

/// A 1D transfer function: `{"points": [[intensity, alpha], …]}` (or a bare list of pairs),
/// intensities normalised to [0, 1].
fn read_transfer_function(path: &Path) -> Result<Vec<(f64, f64)>, MappingError> {
    let bad = |problem: String| MappingError::File {
        path: path.to_path_buf(),
        problem,
    };
    let text =
        bricks::durable::read_small_text(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let list = json.get("points").unwrap_or(&json);
    let points: Vec<(f64, f64)> = serde_json::from_value(list.clone()).map_err(|_| {
        bad("expected {\"points\": [[intensity, alpha], ...]} with intensities in [0, 1]".into())
    })?;
    check_points(points, |problem| MappingError::File {
        path: path.to_path_buf(),
        problem,
    })
}

/// A LUT: CSV rows `intensity,visibility` (a header line and `#` comments are skipped).
fn read_lut(path: &Path) -> Result<Vec<(f64, f64)>, MappingError> {
    let bad = |problem: String| MappingError::File {
        path: path.to_path_buf(),
        problem,
    };
    let text =
        bricks::durable::read_small_text(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed = (cells.len() == 2)
            .then(|| Some((cells[0].parse::<f64>().ok()?, cells[1].parse::<f64>().ok()?)))
            .flatten();
        match parsed {
            Some(p) => points.push(p),
            None if n == 0 && points.is_empty() => continue, // a header
            None => {
                return Err(bad(format!(
                    "line {}: expected 'intensity,visibility'",
                    n + 1
                )))
            }
        }
    }
    check_points(points, |problem| MappingError::File {
        path: path.to_path_buf(),
        problem,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_evaluates_every_mapping() {
        let m: Mapping = "truncated:0.2,0.8".parse().unwrap();
        assert_eq!(m.visibility(0.5), 0.5);
        assert_eq!(m.visibility(0.9), 0.0);
        let m: Mapping = "seismic-ramp:0.1,0.3,0.5".parse().unwrap();
        assert_eq!(m.visibility(0.5), 0.0);
        assert!((m.visibility(0.7) - 0.5).abs() < 1e-12);
        assert!((m.visibility(0.3) - 0.5).abs() < 1e-12);
        assert_eq!(m.visibility(1.0), 1.0);
        let m = "seismic-ramp:0.1,0.3"
            .parse::<Mapping>()
            .unwrap()
            .resolved(Some(0.4));
        assert_eq!(m.describe(), "seismic-ramp:0.1,0.3,0.4");
        assert_eq!(
            "distance:2".parse::<Mapping>().unwrap().distance_sigma(),
            Some(2.0)
        );
        let m: Mapping = "points:0,0;0.5,1;1,0.25".parse().unwrap();
        assert_eq!(m.visibility(0.25), 0.5);
        assert_eq!(m.visibility(0.75), 0.625);
        assert_eq!(m.describe().parse::<Mapping>().unwrap(), m);
        for bad in [
            "points:",
            "points:0.5",
            "points:0,0;2,1",
            "points:0,0;x,1",
            "truncated:0.8,0.2",
            "linear:1",
            "distance:0",
            "foo",
            "lut:",
            "truncated:a,b",
        ] {
            assert!(bad.parse::<Mapping>().is_err(), "{bad}");
        }
    }

    #[test]
    fn tables_interpolate_and_reject_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let lut = dir.path().join("m.csv");
        std::fs::write(&lut, "intensity,visibility\n0,0\n0.5,1\n1,0\n").unwrap();
        let m: Mapping = format!("lut:{}", lut.display()).parse().unwrap();
        assert!((m.visibility(0.25) - 0.5).abs() < 1e-12);
        let tf = dir.path().join("tf.json");
        std::fs::write(&tf, r#"{"points": [[0.2, 0.0], [0.6, 0.8]]}"#).unwrap();
        let m: Mapping = format!("opacity:{}", tf.display()).parse().unwrap();
        assert_eq!(m.visibility(0.0), 0.0);
        assert!((m.visibility(0.4) - 0.4).abs() < 1e-12);
        assert!((m.visibility(1.0) - 0.8).abs() < 1e-12);
        std::fs::write(&lut, "0,0\n0.5,x\n").unwrap();
        let e = format!("lut:{}", lut.display())
            .parse::<Mapping>()
            .unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        std::fs::write(&tf, r#"{"points": [[2, 0.0]]}"#).unwrap();
        assert!(format!("opacity:{}", tf.display())
            .parse::<Mapping>()
            .is_err());
    }

    #[test]
    fn normalisation_clamps_and_handles_a_constant_survey() {
        let n = Normalisation {
            lo: -3e38,
            hi: 3e38,
        };
        assert_eq!(n.apply(3e38), 1.0);
        assert_eq!(n.apply(0.0), 0.5);
        let c = Normalisation { lo: 5.0, hi: 5.0 };
        assert_eq!((c.apply(5.0), c.apply(4.0)), (1.0, 0.0));
    }
}
