//! Mapping of core-crate errors to the Python hierarchy in `activefiber.errors`.
//!
//! Invalid input becomes `ValueError` (naming the argument, the value and what is allowed);
//! numerical failures become `activefiber.errors.NumericalError`; anything else becomes
//! `activefiber.errors.ActiveFiberError`. The Python classes are looked up at raise time so the
//! hierarchy lives in one pure-Python module.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Which Python exception a core error becomes.
pub enum Kind {
    InvalidInput,
    Numerical,
    Engine,
}

/// Implemented in each binding file for its core crate's error type.
pub trait ToPyErr {
    fn kind(&self) -> Kind;
    fn message(&self) -> String;
}

fn hierarchy_error(class: &str, msg: String) -> PyErr {
    Python::attach(|py| {
        let cls = py
            .import("activefiber.errors")
            .and_then(|m| m.getattr(class));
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
    match e.kind() {
        Kind::InvalidInput => PyValueError::new_err(e.message()),
        Kind::Numerical => hierarchy_error("NumericalError", e.message()),
        Kind::Engine => hierarchy_error("ActiveFiberError", e.message()),
    }
}

/// A Rust panic that reached the boundary: a bug, reported instead of aborting Python.
pub fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string());
    hierarchy_error(
        "ActiveFiberError",
        format!("internal error in the Rust engine (please report): {msg}"),
    )
}
