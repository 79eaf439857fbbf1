//! What a stored volume's statistics were recorded as (its histogram's attributes), and the
//! intensity range read from them: the 0.1 / 99.9 percentiles (and the median), which map
//! amplitudes to normalised intensity.

use bricks::Store;
use serde_json::Value;

use super::names;

/// The statistics recorded for volume `name` (its histogram's attributes: count, min, max,
/// moments, percentiles), if any.
pub fn stored_statistics(store: &Store, name: &str) -> Option<Value> {
    let path = store
        .path()
        .join(names::histogram(name).trim_start_matches('/'))
        .join("zarr.json");
    let meta: Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    Some(meta["attributes"]["statistics"].clone()).filter(|s| s.is_object())
}

/// The amplitude range (0.1 / 99.9 percentiles) and median recorded for volume `input`.
pub fn stored_range(store: &Store, input: &str) -> Option<(f64, f64, Option<f64>)> {
    let statistics = stored_statistics(store, input)?;
    let pct = statistics["percentiles"].as_array()?;
    let at = |p: f64| {
        pct.iter()
            .find(|e| e["percent"].as_f64() == Some(p))
            .and_then(|e| e["value"].as_f64())
    };
    Some((at(0.1)?, at(99.9)?, at(50.0)))
}
