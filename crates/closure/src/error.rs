use thiserror::Error;

/// Errors of the closure crate; every message names the argument, its value and what is allowed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ClosureError {
    #[error("{name}: {got} breakpoints are not allowed; expected at least 2, increasing from 0 to 1")]
    Breaks { name: &'static str, got: usize },
    #[error("degree = {0} is not allowed; expected 0..={max}", max = crate::table::MAX_DEGREE)]
    Degree(usize),
    #[error("coeffs: {got} values are not allowed; expected {expected} = patches_r * patches_s * 3 * (degree + 1)^2")]
    Coeffs { got: usize, expected: usize },
    #[error("tolerance = {0} is not allowed; expected a finite number >= 0")]
    Tolerance(f64),
    #[error("{name}: tensor {index} has a non-finite value (NaN or inf); expected finite tensors")]
    NonFinite { name: &'static str, index: usize },
    #[error("{name}: tensor {index} is not symmetric (max |{name} - {name}ᵀ| = {asymmetry:.3e}); expected symmetric tensors")]
    NotSymmetric { name: &'static str, index: usize, asymmetry: f64 },
    #[error("{name}: length {got} is not allowed; expected {expected} (the components of {points} points)")]
    Length { name: &'static str, got: usize, expected: usize, points: usize },
}
