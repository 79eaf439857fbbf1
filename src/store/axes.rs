//! The survey's axes: voxel `i` of level 0 along each lies at `first + i · step` survey units
//! (inline and crossline numbers, time in ms or depth in metres), read from the store's geometry (voxel numbers
//! where it has none). What the server's positions and the pictures' axis labels are in.

use serde_json::Value;

/// One survey axis.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SurveyAxis {
    pub name: &'static str,
    pub first: f64,
    pub step: f64,
    pub count: usize,
}

impl SurveyAxis {
    /// The survey coordinate of level-0 voxel `i`.
    pub fn value(&self, i: usize) -> f64 {
        self.first + self.step * i as f64
    }
}

/// Whether the survey's samples are in depth (metres), not time (ms).
pub fn is_depth(geometry: &Value) -> bool {
    geometry["samples"]["domain"].as_str() == Some("depth")
}

/// The axes of a survey of level-0 `shape` with `geometry` (the store's root attribute).
pub fn survey_axes(geometry: &Value, shape: [usize; 3]) -> [SurveyAxis; 3] {
    let line = |key: &str, name: &'static str, n: usize| SurveyAxis {
        name,
        first: geometry[key]["first"].as_f64().unwrap_or(0.0),
        step: geometry[key]["step"]
            .as_f64()
            .filter(|s| *s != 0.0)
            .unwrap_or(1.0),
        count: n,
    };
    [
        line("inlines", "inline", shape[0]),
        line("crosslines", "crossline", shape[1]),
        SurveyAxis {
            name: if is_depth(geometry) { "depth" } else { "time" },
            first: geometry["samples"]["start"].as_f64().unwrap_or(0.0),
            step: geometry["samples"]["interval_us"]
                .as_f64()
                .filter(|s| *s > 0.0)
                .map_or(1.0, |us| us / 1000.0),
            count: shape[2],
        },
    ]
}
