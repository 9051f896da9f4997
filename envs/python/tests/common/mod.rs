//! Helpers shared by the bridge's tests.
#![allow(dead_code)]

use eftb_api::{EnvError, Params};

/// Parameters from `(key, value)` pairs.
pub fn params(pairs: &[(&str, &str)]) -> Params {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// The error building `id` gives (panics if it builds).
pub fn make_err(id: &str, p: &Params) -> EnvError {
    match eftb_python::make(id, p) {
        Ok(_) => panic!("{id} built"),
        Err(e) => e,
    }
}
