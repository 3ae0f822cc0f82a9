//! The one mapping of core-crate errors to the Python hierarchy in `activefiber.errors`.
//!
//! Invalid input becomes `ValueError` (naming the argument, the value and what is allowed);
//! numerical failures become `activefiber.errors.NumericalError`; anything else becomes
//! `activefiber.errors.ActiveFiberError`. The Python classes are looked up at raise time so the
//! hierarchy lives in one pure-Python module. The message is always the error's `Display`.

use activefiber_closure::ClosureError;
use activefiber_engine::EngineError;
use activefiber_fiber::FiberError;
use activefiber_grid::GridError;
use activefiber_ib::IbError;
use activefiber_sphere::SphereError;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Which Python exception a core error becomes.
pub enum Kind {
    InvalidInput,
    Numerical,
    Engine,
}

/// A core error the binding can raise: its class; the message is its `Display`.
pub trait ToPyErr: std::fmt::Display {
    fn kind(&self) -> Kind;
}

macro_rules! invalid_input {
    ($($t:ty),*) => {$(impl ToPyErr for $t {
        fn kind(&self) -> Kind {
            Kind::InvalidInput
        }
    })*};
}
invalid_input!(GridError, IbError, ClosureError);

impl ToPyErr for FiberError {
    fn kind(&self) -> Kind {
        if self.is_numerical() { Kind::Numerical } else { Kind::InvalidInput }
    }
}

impl ToPyErr for SphereError {
    fn kind(&self) -> Kind {
        match self {
            SphereError::Invalid { .. } | SphereError::TooLarge { .. } => Kind::InvalidInput,
            SphereError::NotPositiveDefinite { .. } => Kind::Numerical,
            SphereError::Cache { .. } | SphereError::Interrupted => Kind::Engine,
        }
    }
}

impl ToPyErr for EngineError {
    fn kind(&self) -> Kind {
        match self {
            EngineError::Grid(e) => e.kind(),
            EngineError::Ib(e) => e.kind(),
            EngineError::Fiber(e) => e.kind(),
            EngineError::Sphere(e) => e.kind(),
            EngineError::Closure(e) => e.kind(),
            EngineError::Blowup { .. } | EngineError::NotConverged { .. } => Kind::Numerical,
            EngineError::Length { .. } | EngineError::Parameter { .. } | EngineError::Conflict(_) => Kind::InvalidInput,
        }
    }
}

fn hierarchy_error(class: &str, msg: String) -> PyErr {
    Python::attach(|py| {
        let cls = py.import("activefiber.errors").and_then(|m| m.getattr(class));
        match cls {
            Ok(cls) => match cls.call1((msg.clone(),)) {
                Ok(inst) => PyErr::from_value(inst),
                Err(e) => e,
            },
            Err(_) => PyRuntimeError::new_err(msg),
        }
    })
}

pub fn to_pyerr<E: ToPyErr>(e: E) -> PyErr {
    let msg = e.to_string();
    match e.kind() {
        Kind::InvalidInput => PyValueError::new_err(msg),
        Kind::Numerical => hierarchy_error("NumericalError", msg),
        Kind::Engine => hierarchy_error("ActiveFiberError", msg),
    }
}

/// A Rust panic that reached the boundary: a bug, reported instead of aborting Python.
pub fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string());
    hierarchy_error("ActiveFiberError", format!("internal error in the Rust engine (please report): {msg}"))
}
