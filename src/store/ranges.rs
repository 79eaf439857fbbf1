//! What a stored volume's statistics were recorded as (its histogram's attributes), and the
//! intensity range read from them: the 0.1 / 99.9 percentiles (and the median), which map
//! amplitudes to normalised intensity.

use bricks::{BrickError, Store};
use serde_json::Value;

use super::names;

/// The statistics recorded for volume `name` (its histogram's attributes: count, min, max,
/// moments, percentiles); `None` where it has no histogram. A histogram whose metadata cannot
/// be read, parsed or verified against its checksum is an error, not an absence.
pub fn stored_statistics(store: &Store, name: &str) -> Result<Option<Value>, BrickError> {
    let Some(meta) = store.metadata(&names::histogram(name))? else {
        return Ok(None);
    };
    Ok(Some(meta["attributes"]["statistics"].clone()).filter(|s| s.is_object()))
}

/// The amplitude range (0.1 / 99.9 percentiles) and median recorded for volume `input`.
pub fn stored_range(
    store: &Store,
    input: &str,
) -> Result<Option<(f64, f64, Option<f64>)>, BrickError> {
    let Some(statistics) = stored_statistics(store, input)? else {
        return Ok(None);
    };
    let Some(pct) = statistics["percentiles"].as_array() else {
        return Ok(None);
    };
    let at = |p: f64| {
        pct.iter()
            .find(|e| e["percent"].as_f64() == Some(p))
            .and_then(|e| e["value"].as_f64())
    };
    Ok(at(0.1).zip(at(99.9)).map(|(lo, hi)| (lo, hi, at(50.0))))
}
