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
    // the sphere's boundary markers: default and largest spacing, default inset (grid spacings)
    m.add("DEFAULT_MARKER_SPACING_H", activefiber_sphere::DEFAULT_SPACING_H)?;
    m.add("MAX_MARKER_SPACING_H", activefiber_sphere::MAX_SPACING_H)?;
    m.add("DEFAULT_MARKER_INSET_H", activefiber_sphere::DEFAULT_INSET_H)?;
    // the marker sets by name, and the default one
    m.add("MARKER_SETS", activefiber_sphere::MarkerSet::NAMES.to_vec())?;
    m.add("DEFAULT_MARKERS", activefiber_sphere::MarkerSet::default().name())?;
    // the fiber's limits dt < C_K h²/K and dt < C_E h⁴/E (6-point kernel), per scheme
    m.add("FIBER_DT_CONSTANTS", [("explicit", (activefiber_fiber::BKP6_STRETCH, activefiber_fiber::BKP6_BEND)), ("implicit", (activefiber_fiber::IMPLICIT_STRETCH, activefiber_fiber::IMPLICIT_BEND)), ("sbdf2", (activefiber_fiber::SBDF2_STRETCH, activefiber_fiber::SBDF2_BEND))].into_iter().collect::<std::collections::HashMap<_, _>>())?;
    // the one memory check of allocations sized by user input, for the Python layer too
    m.add("MEMORY_SHARE", arrays::MEMORY_SHARE)?;
    m.add_function(wrap_pyfunction!(require_memory, m)?)?;
    threads::register(m)?;
    grid::register(m)?;
    ib::register(m)?;
    fiber::register(m)?;
    closure::register(m)?;
    stepper::register(m)?;
    sphere::register(m)?;
    Ok(())
}

/// Raise MemoryError if `nbytes` exceed the share of the available memory one request may take
/// (`arrays::require_memory`, which every binding allocation sized by user input calls).
#[pyfunction]
fn require_memory(nbytes: f64, what: String) -> PyResult<()> {
    arrays::require_memory(nbytes, || what)
}
