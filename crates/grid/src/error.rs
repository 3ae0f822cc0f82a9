use thiserror::Error;

/// Errors of the grid crate; every message names the offending argument and what is allowed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GridError {
    #[error("n = {0} is not allowed: the grid needs at least 8 cells per side")]
    TooFewCells(usize),
    #[error("n = {0} is not allowed: n must be even (the real FFT pairs the Nyquist plane)")]
    OddCells(usize),
    #[error("length = {0} is not allowed: the box side must be a positive finite number")]
    BadLength(f64),
    #[error("{name}: shape {got:?} is not allowed; expected {expected:?}")]
    Shape {
        name: &'static str,
        got: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error("kappa = {0} is not allowed: the screening coefficient must be finite and >= 0")]
    BadKappa(f64),
}
