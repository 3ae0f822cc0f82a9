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

/// Where a numerical failure of a run happened: the attributes `step`, `time` and `field` of
/// `NumericalError` (each `None` where the error does not know it).
#[derive(Default)]
pub struct Location {
    pub step: Option<u64>,
    pub time: Option<f64>,
    pub field: Option<&'static str>,
}

/// A core error the binding can raise: its class; the message is its `Display`.
pub trait ToPyErr: std::fmt::Display {
    fn kind(&self) -> Kind;
    /// Where a numerical failure happened, for `NumericalError`'s attributes.
    fn location(&self) -> Location {
        Location::default()
    }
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
    fn location(&self) -> Location {
        match *self {
            EngineError::Blowup { step, time, field } => Location { step: Some(step), time: Some(time), field: Some(field) },
            EngineError::NotConverged { step, .. } => Location { step: Some(step), time: None, field: Some("u") },
            _ => Location::default(),
        }
    }
}

/// An instance of `activefiber.errors.<class>` with the message, and for a `NumericalError`
/// the location's attributes set.
fn hierarchy_error(class: &str, msg: String, at: Location) -> PyErr {
    Python::attach(|py| {
        let made = py.import("activefiber.errors").and_then(|m| m.getattr(class)).and_then(|cls| cls.call1((msg.clone(),)));
        let inst = match made {
            Ok(inst) => inst,
            Err(_) => return PyRuntimeError::new_err(msg),
        };
        let set = inst.setattr("step", at.step).and_then(|_| inst.setattr("time", at.time)).and_then(|_| inst.setattr("field", at.field));
        match set {
            Ok(()) => PyErr::from_value(inst),
            Err(e) => e,
        }
    })
}

pub fn to_pyerr<E: ToPyErr>(e: E) -> PyErr {
    let msg = e.to_string();
    match e.kind() {
        Kind::InvalidInput => PyValueError::new_err(msg),
        Kind::Numerical => hierarchy_error("NumericalError", msg, e.location()),
        Kind::Engine => hierarchy_error("ActiveFiberError", msg, Location::default()),
    }
}

/// A Rust panic that reached the boundary: a bug, reported instead of aborting Python.
pub fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string());
    hierarchy_error("ActiveFiberError", format!("internal error in the Rust engine (please report): {msg}"), Location::default())
}
