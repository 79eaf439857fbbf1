//! JSON values the stores and reports write.

use serde_json::Value;

/// A JSON number: an integer where `v` is one (line numbers), else a float.
pub fn number(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() < 9.0e15 {
        Value::from(v as i64)
    } else {
        Value::from(v)
    }
}
