//! Reading a run's `summary.json` values: the study tables and the claims checked against them.

use serde_json::Value;

/// A summary's number at `path`, NaN when absent.
pub(crate) fn num(s: &Value, path: &[&str]) -> f64 {
    path.iter()
        .try_fold(s, |v, k| v.get(k))
        .and_then(Value::as_f64)
        .unwrap_or(f64::NAN)
}

pub(crate) fn diverged(s: &Value) -> bool {
    s.get("diverged").and_then(Value::as_bool) == Some(true)
}
