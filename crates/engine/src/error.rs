//! The engine's error: the crate errors it comes from, kept as variants (so the binding maps
//! each to its Python class by what it is), plus the engine's own failures.

use activefiber_closure::ClosureError;
use activefiber_fiber::FiberError;
use activefiber_grid::GridError;
use activefiber_ib::IbError;
use activefiber_sphere::SphereError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum EngineError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Ib(#[from] IbError),
    #[error(transparent)]
    Fiber(#[from] FiberError),
    #[error(transparent)]
    Sphere(#[from] SphereError),
    #[error(transparent)]
    Closure(#[from] ClosureError),
    /// A field of the step became non-finite, a fiber point left every scale of the scene, or a
    /// fiber segment collapsed.
    #[error("the {field} field became non-finite or unbounded at step {step} (t = {time:.6}): the run blew up; lower time.dt or check the scene")]
    Blowup { step: u64, time: f64, field: &'static str },
    /// The fixed point of the flow with the constraint stress did not converge.
    #[error("the flow with the constraint stress (suspension.sigma_b) did not converge at step {step}: relative change {change:.3e} after {iterations} iterations (tolerance 1e-8): the constraint stress is too strong for this Q; lower suspension.sigma_b")]
    NotConverged { step: u64, iterations: usize, change: f64 },
    /// An array handed to the engine has the wrong number of values.
    #[error("{name}: {got} values given, expected {expected} ({what})")]
    Length { name: &'static str, got: usize, expected: usize, what: &'static str },
    /// A scalar parameter outside its range.
    #[error("{name} = {value} is not allowed; expected {allowed}")]
    Parameter { name: &'static str, value: String, allowed: &'static str },
    /// Components of a configuration that exclude each other.
    #[error("{0}")]
    Conflict(&'static str),
}

impl EngineError {
    /// Whether this is a numerical failure of a valid scene (as opposed to invalid input).
    pub fn is_numerical(&self) -> bool {
        match self {
            EngineError::Blowup { .. } | EngineError::NotConverged { .. } => true,
            EngineError::Fiber(e) => e.is_numerical(),
            EngineError::Sphere(e) => matches!(e, SphereError::NotPositiveDefinite { .. }),
            _ => false,
        }
    }
}
