//! Shared error vocabulary for parameter validation.

use thiserror::Error;

/// A parameter value that cannot be used, with its name and what was expected.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("parameter `{name}` = {value} is invalid: expected {expected}")]
pub struct ParamError {
    /// Name of the parameter as it appears in configs (`k`, `tau`, `glass_radius_m`, …).
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
    /// What a valid value looks like (`"finite and > 0"`).
    pub expected: &'static str,
}

/// Checks that `value` is finite and strictly positive.
pub fn positive(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError { name, value, expected: "finite and > 0" })
    }
}

/// Checks that `value` is finite and not negative.
pub fn non_negative(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError { name, value, expected: "finite and >= 0" })
    }
}

/// Checks that `value` is finite.
pub fn finite(name: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() { Ok(value) } else { Err(ParamError { name, value, expected: "a finite number" }) }
}

/// Checks that a count is at least `min`.
pub fn count_at_least(name: &'static str, value: usize, min: usize) -> Result<usize, ParamError> {
    if value >= min {
        Ok(value)
    } else {
        Err(ParamError { name, value: value as f64, expected: if min <= 1 { "at least 1" } else { "at least 2" } })
    }
}
