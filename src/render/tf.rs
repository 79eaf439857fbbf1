//! Transfer functions: the JSON a user writes (`--tf tf.json`), checked field by field, and
//! the tables the renderers read — a 1D colour and opacity table over normalised intensity, a
//! 2D table over (intensity, occlusion) rasterised from selection polygons (thesis §7.4), and a
//! summed-area table of the opacity that says in O(1) whether any opacity lies over a
//! rectangle [i0, i1] × [o0, o1] (the empty-space test of a brick's min/max).
//!
//! Schema (axes are normalised intensity and occlusion in [0, 1]):
//!
//! ```json
//! {"colormap": "seismic",
//!  "opacity": [[0.0, 0.0], [0.45, 0.0], [0.5, 0.8], [0.55, 0.0], [1.0, 0.0]],
//!  "polygons": [{"points": [[0.4, 0.6], [0.6, 0.6], [0.6, 1.0], [0.4, 1.0]],
//!                "color": [1.0, 0.5, 0.0], "opacity": 0.8}]}
//! ```
//!
//! `colormap`: `seismic` (blue–white–red), `greys`, `viridis` (default `seismic`). `opacity`:
//! points (x, α) with increasing x, α per level-0 voxel of travel, interpolated linearly,
//! constant beyond the ends (default: 0.3 at both extremes falling to 0 over 0.3..0.7, so
//! strong reflections of either polarity show). `polygons`: with any, the TF classifies by
//! occlusion: a sample takes the colour and opacity of the last polygon containing (intensity,
//! occlusion) — later polygons are drawn over earlier ones — and elsewhere is transparent; the
//! 1D opacity is then unused, and the colour map colours only MIP and cutting planes. Without
//! polygons, colour and opacity come from intensity alone.

use serde_json::Value;

use super::error::RenderError;
use crate::util::colormap::Colormap;

/// Entries per table axis.
pub const BINS: usize = 256;

/// A selection polygon in (intensity, occlusion).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Polygon {
    pub points: Vec<[f64; 2]>,
    pub color: [f64; 3],
    pub opacity: f64,
}

impl Polygon {
    /// Whether (x, y) lies inside (even–odd rule, as the thesis's point-in-polygon test).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let p = &self.points;
        let mut inside = false;
        let mut j = p.len() - 1;
        for i in 0..p.len() {
            let ([xi, yi], [xj, yj]) = (p[i], p[j]);
            if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
                inside = !inside;
            }
            j = i;
        }
        inside
    }
}

/// A transfer function as written.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TransferFunction {
    pub colormap: Colormap,
    pub opacity: Vec<[f64; 2]>,
    pub polygons: Vec<Polygon>,
}

impl Default for TransferFunction {
    fn default() -> Self {
        TransferFunction {
            colormap: Colormap::Seismic,
            // Strong amplitudes of either polarity, the quiet middle clear.
            opacity: vec![[0.0, 0.3], [0.3, 0.0], [0.7, 0.0], [1.0, 0.3]],
            polygons: Vec::new(),
        }
    }
}

fn bad(field: String, why: impl Into<String>) -> RenderError {
    RenderError::TransferFunction {
        field,
        why: why.into(),
    }
}

/// A number in [0, 1] at `field`.
fn unit(v: &Value, field: &str) -> Result<f64, RenderError> {
    let x = v
        .as_f64()
        .ok_or_else(|| bad(field.into(), format!("expected a number, found {v}")))?;
    if !(0.0..=1.0).contains(&x) {
        return Err(bad(field.into(), format!("{x} is outside [0, 1]")));
    }
    Ok(x)
}

/// A pair of numbers in [0, 1] at `field`.
fn pair(v: &Value, field: &str) -> Result<[f64; 2], RenderError> {
    match v.as_array().map(|a| a.as_slice()) {
        Some([x, y]) => Ok([
            unit(x, &format!("{field}[0]"))?,
            unit(y, &format!("{field}[1]"))?,
        ]),
        _ => Err(bad(field.into(), format!("expected [x, y], found {v}"))),
    }
}

impl TransferFunction {
    /// Parses and checks a TF; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<TransferFunction, RenderError> {
        let v: Value =
            serde_json::from_str(text).map_err(|e| RenderError::TransferFunctionSyntax {
                path: origin.into(),
                line: e.line(),
                column: e.column(),
                why: e.to_string(),
            })?;
        let obj = v
            .as_object()
            .ok_or_else(|| bad("(top level)".into(), "expected a JSON object"))?;
        let mut tf = TransferFunction::default();
        for key in obj.keys() {
            if !["colormap", "opacity", "polygons"].contains(&key.as_str()) {
                return Err(bad(
                    key.clone(),
                    "unknown field (expected colormap, opacity, polygons)",
                ));
            }
        }
        if let Some(c) = obj.get("colormap") {
            tf.colormap = match c.as_str() {
                Some("seismic") => Colormap::Seismic,
                Some("greys") | Some("grays") => Colormap::Greys,
                Some("viridis") => Colormap::Viridis,
                _ => {
                    return Err(bad(
                        "colormap".into(),
                        format!("{c}: expected \"seismic\", \"greys\" or \"viridis\""),
                    ))
                }
            };
        }
        if let Some(o) = obj.get("opacity") {
            let points = o
                .as_array()
                .ok_or_else(|| bad("opacity".into(), "expected a list of [x, opacity] points"))?;
            if points.is_empty() {
                return Err(bad("opacity".into(), "needs at least one point"));
            }
            tf.opacity = points
                .iter()
                .enumerate()
                .map(|(i, p)| pair(p, &format!("opacity[{i}]")))
                .collect::<Result<_, _>>()?;
            if let Some(i) =
                (1..tf.opacity.len()).find(|&i| tf.opacity[i][0] < tf.opacity[i - 1][0])
            {
                return Err(bad(format!("opacity[{i}]"), "x must not decrease"));
            }
        }
        if let Some(p) = obj.get("polygons") {
            let list = p
                .as_array()
                .ok_or_else(|| bad("polygons".into(), "expected a list of polygons"))?;
            for (i, poly) in list.iter().enumerate() {
                let at = |f: &str| format!("polygons[{i}].{f}");
                let points = poly
                    .get("points")
                    .and_then(Value::as_array)
                    .ok_or_else(|| {
                        bad(
                            at("points"),
                            "expected a list of [intensity, occlusion] points",
                        )
                    })?;
                if points.len() < 3 {
                    return Err(bad(
                        at("points"),
                        format!("a polygon needs at least 3 points, found {}", points.len()),
                    ));
                }
                let points = points
                    .iter()
                    .enumerate()
                    .map(|(j, q)| pair(q, &format!("{}[{j}]", at("points"))))
                    .collect::<Result<Vec<_>, _>>()?;
                let color = match poly
                    .get("color")
                    .and_then(Value::as_array)
                    .map(|a| a.as_slice())
                {
                    Some([r, g, b]) => [
                        unit(r, &format!("{}[0]", at("color")))?,
                        unit(g, &format!("{}[1]", at("color")))?,
                        unit(b, &format!("{}[2]", at("color")))?,
                    ],
                    _ => return Err(bad(at("color"), "expected [r, g, b] in [0, 1]")),
                };
                let opacity = match poly.get("opacity") {
                    Some(o) => unit(o, &at("opacity"))?,
                    None => 1.0,
                };
                tf.polygons.push(Polygon {
                    points,
                    color,
                    opacity,
                });
            }
        }
        Ok(tf)
    }

    /// Reads and parses a TF file.
    pub fn load(path: &std::path::Path) -> Result<TransferFunction, RenderError> {
        let text = bricks::durable::read_small_text(path).map_err(|source| RenderError::Read {
            path: path.display().to_string(),
            source,
        })?;
        TransferFunction::parse(&text, &path.display().to_string())
    }

    /// Whether the TF classifies by occlusion (it has polygons).
    pub fn uses_occlusion(&self) -> bool {
        !self.polygons.is_empty()
    }

    /// The 1D opacity at intensity x.
    pub fn opacity_at(&self, x: f64) -> f64 {
        let p = &self.opacity;
        if x <= p[0][0] {
            return p[0][1];
        }
        for w in p.windows(2) {
            let ([x0, a0], [x1, a1]) = (w[0], w[1]);
            if x <= x1 {
                return if x1 > x0 {
                    a0 + (a1 - a0) * (x - x0) / (x1 - x0)
                } else {
                    a1
                };
            }
        }
        p[p.len() - 1][1]
    }

    /// The tables the renderers read.
    pub fn bake(&self) -> Tables {
        let centre = |i: usize| (i as f64 + 0.5) / BINS as f64;
        let rows = if self.uses_occlusion() { BINS } else { 1 };
        let mut rgba = vec![[0.0f32; 4]; rows * BINS];
        for o in 0..rows {
            for i in 0..BINS {
                let x = centre(i);
                rgba[o * BINS + i] = if self.uses_occlusion() {
                    let y = centre(o);
                    match self.polygons.iter().rev().find(|p| p.contains(x, y)) {
                        Some(p) => [
                            p.color[0] as f32,
                            p.color[1] as f32,
                            p.color[2] as f32,
                            p.opacity as f32,
                        ],
                        None => [0.0; 4],
                    }
                } else {
                    let c = self.colormap.rgb(x);
                    [
                        c[0] as f32,
                        c[1] as f32,
                        c[2] as f32,
                        self.opacity_at(x) as f32,
                    ]
                };
            }
        }
        // Summed-area table of "has opacity" counts, (rows + 1) × (BINS + 1).
        let w = BINS + 1;
        let mut sat = vec![0u32; (rows + 1) * w];
        for o in 0..rows {
            for i in 0..BINS {
                let has = (rgba[o * BINS + i][3] > 0.0) as u32;
                sat[(o + 1) * w + i + 1] =
                    has + sat[o * w + i + 1] + sat[(o + 1) * w + i] - sat[o * w + i];
            }
        }
        Tables {
            rgba,
            rows,
            sat,
            colormap: self.colormap,
        }
    }
}

/// The baked tables: `rows` = 1 (intensity only) or [`BINS`] (intensity × occlusion).
#[derive(Clone, Debug)]
pub struct Tables {
    /// RGBA (opacity per unit step) at bin (occlusion row, intensity column).
    pub rgba: Vec<[f32; 4]>,
    pub rows: usize,
    sat: Vec<u32>,
    /// The colour map (for MIP and cutting planes).
    pub colormap: Colormap,
}

/// The table bin of a value in [0, 1].
#[inline]
pub fn bin(x: f32) -> usize {
    ((x * BINS as f32) as isize).clamp(0, BINS as isize - 1) as usize
}

impl Tables {
    /// RGBA of a sample (occlusion ignored by a 1D TF); nearest bin.
    #[inline]
    pub fn lookup(&self, intensity: f32, occlusion: f32) -> [f32; 4] {
        let row = if self.rows == 1 { 0 } else { bin(occlusion) };
        self.rgba[row * BINS + bin(intensity)]
    }

    /// The table with each opacity α (per unit step) corrected for a step of `steps` units:
    /// 1 − (1 − α)^steps.
    pub fn corrected(&self, steps: f32) -> Tables {
        let mut t = self.clone();
        for c in &mut t.rgba {
            c[3] = 1.0 - (1.0 - c[3].min(1.0)).powf(steps);
        }
        t
    }

    /// Whether any bin over [i0, i1] × [o0, o1] (values in [0, 1]) has opacity: O(1).
    pub fn any_opacity(&self, i: [f32; 2], o: [f32; 2]) -> bool {
        let (c0, c1) = (bin(i[0]), bin(i[1]));
        let (r0, r1) = if self.rows == 1 {
            (0, 0)
        } else {
            (bin(o[0]), bin(o[1]))
        };
        let w = BINS + 1;
        let s = |r: usize, c: usize| self.sat[r * w + c] as i64;
        s(r1 + 1, c1 + 1) - s(r0, c1 + 1) - s(r1 + 1, c0) + s(r0, c0) > 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_issue_schema_parses_and_selects_its_polygon() {
        let tf = TransferFunction::parse(
            r#"{"colormap": "seismic", "opacity": [[0.0,0.0],[0.45,0.0],[0.5,0.8],[0.55,0.0],[1.0,0.0]],
                "polygons": [{"points": [[0.4,0.6],[0.6,0.6],[0.6,1.0],[0.4,1.0]], "color": [1.0,0.5,0.0], "opacity": 0.8}]}"#,
            "t.json",
        )
        .unwrap();
        let t = tf.bake();
        assert_eq!(t.lookup(0.5, 0.8), [1.0, 0.5, 0.0, 0.8]);
        assert_eq!(t.lookup(0.5, 0.3)[3], 0.0);
        assert!(t.any_opacity([0.0, 1.0], [0.0, 1.0]));
        assert!(t.any_opacity([0.55, 0.58], [0.9, 0.95]));
        assert!(!t.any_opacity([0.0, 0.3], [0.0, 1.0]));
        assert!(!t.any_opacity([0.4, 0.6], [0.0, 0.5]));
    }

    #[test]
    fn one_dimensional_opacity_interpolates_and_skips_transparent_ranges() {
        let tf = TransferFunction::parse(r#"{"opacity": [[0.4,0.0],[0.5,1.0],[0.6,0.0]]}"#, "t")
            .unwrap();
        assert!((tf.opacity_at(0.45) - 0.5).abs() < 1e-12);
        assert_eq!(tf.opacity_at(0.0), 0.0);
        let t = tf.bake();
        assert!(!t.any_opacity([0.0, 0.39], [0.0, 0.0]));
        assert!(t.any_opacity([0.0, 0.45], [0.0, 0.0]));
    }

    #[test]
    fn bad_files_name_the_field() {
        let err = |s: &str| {
            TransferFunction::parse(s, "tf.json")
                .unwrap_err()
                .to_string()
        };
        assert!(err("{\"opacity\": [[0, 0],").contains("tf.json"));
        assert!(
            err(r#"{"polygons": [{"points": [[0,0],[1,1]], "color": [1,0,0]}]}"#)
                .contains("polygons[0].points")
        );
        assert!(err(r#"{"colormap": "jet"}"#).contains("colormap"));
        assert!(err(r#"{"opacity": [[0.5, 2.0]]}"#).contains("opacity[0][1]"));
        assert!(err(r#"{"opacity": [[0.5, 0.1], [0.2, 0.3]]}"#).contains("opacity[1]"));
        assert!(err(r#"{"colour": "greys"}"#).contains("colour"));
    }
}
