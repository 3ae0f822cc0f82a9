//! The one helper for long calls: release the GIL, run inside the activefiber pool, turn core
//! errors and panics into Python exceptions.

use crate::errors::{panic_error, to_pyerr, ToPyErr};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Run `f` without the GIL inside the activefiber thread pool.
pub fn detached<T, E, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    E: ToPyErr + Send,
    F: FnOnce() -> Result<T, E> + Send,
{
    let pool = crate::threads::pool();
    let out = py.detach(move || catch_unwind(AssertUnwindSafe(|| pool.install(f))));
    match out {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(e)),
        Err(payload) => Err(panic_error(payload)),
    }
}
