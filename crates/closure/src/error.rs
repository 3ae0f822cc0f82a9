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
    #[error("{name}: length {got} is not allowed; expected {expected} (6 components of {points} points)")]
    Length { name: &'static str, got: usize, expected: usize, points: usize },
}
