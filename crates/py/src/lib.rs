//! `activefiber._engine`: thin PyO3 wrappers over the plain-Rust core crates.
//!
//! This is the only crate that knows Python. Each file wraps one Python-facing object or module
//! (`grid.rs` for `PeriodicGrid`, ...). Every wrapper checks its arguments with messages naming
//! the argument, converts arrays, and runs the core call through [`call::detached`], which
//! releases the GIL, runs inside the activefiber thread pool and maps errors and panics.

use pyo3::prelude::*;

mod arrays;
mod call;
mod closure;
mod errors;
mod fiber;
mod grid;
mod ib;
mod stepper;
mod sphere;
mod threads;

#[pymodule]
fn _engine(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // the storage order of the six components of every symmetric tensor field
    m.add("SYM_COMPONENTS", activefiber_grid::SYM_COMPONENTS.to_vec())?;
    threads::register(m)?;
    grid::register(m)?;
    ib::register(m)?;
    fiber::register(m)?;
    closure::register(m)?;
    stepper::register(m)?;
    sphere::register(m)?;
    Ok(())
}
