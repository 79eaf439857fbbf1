//! The intensity range a stored volume was recorded with: the 0.1 / 99.9 percentiles (and the
//! median) its histogram's statistics hold, which map amplitudes to normalised intensity.

use bricks::Store;
use serde_json::Value;

use super::names;

/// The amplitude range (0.1 / 99.9 percentiles) and median recorded for volume `input`.
pub fn stored_range(store: &Store, input: &str) -> Option<(f64, f64, Option<f64>)> {
    let path = store
        .path()
        .join(names::histogram(input).trim_start_matches('/'))
        .join("zarr.json");
    let meta: Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    let pct = meta["attributes"]["statistics"]["percentiles"].as_array()?;
    let at = |p: f64| {
        pct.iter()
            .find(|e| e["percent"].as_f64() == Some(p))
            .and_then(|e| e["value"].as_f64())
    };
    Some((at(0.1)?, at(99.9)?, at(50.0)))
}
