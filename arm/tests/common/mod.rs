//! Helpers shared by the tests that compare a loaded model with pinocchio's reference values
//! (`reference.rs`, `panda_reference.rs`): the JSON readers and the relative difference both use.

use serde_json::Value;
use std::path::PathBuf;

/// The workspace root (the reference files name URDFs relative to it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The reference document `arm/tests/data/NAME`, parsed.
pub fn reference_doc(name: &str) -> Value {
    let path = root().join("arm/tests/data").join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The numbers of the array `v[key]` (panics naming the key when it is missing).
pub fn nums(v: &Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("{key}: not a number")))
        .collect()
}

/// Relative difference `max |a - b| / max(max |b|, 1e-300)` of two slices of equal length.
pub fn rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// Row-major entries of a matrix (the order the generators write).
pub fn row_major<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<f64> {
    let mut out = Vec::with_capacity(R * C);
    for i in 0..R {
        for j in 0..C {
            out.push(m[(i, j)]);
        }
    }
    out
}
