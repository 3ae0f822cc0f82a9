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
    finish(py.detach(move || catch_unwind(AssertUnwindSafe(|| pool.install(f)))))
}

/// The Python result of a long call: its value, its error, or the panic it caught.
fn finish<T, E: ToPyErr>(out: std::thread::Result<Result<T, E>>) -> PyResult<T> {
    match out {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_pyerr(e)),
        Err(payload) => Err(panic_error(payload)),
    }
}

/// As [`detached`], for calls that may form the sphere's matrices (minutes at n = 64): while `f`
/// runs, the calling thread checks for Ctrl-C every 50 ms; on one it asks the formation to stop
/// (`activefiber_sphere::interrupt`), waits for `f` to return, and raises the KeyboardInterrupt.
/// Nothing is cached from an interrupted formation.
pub fn detached_interruptible<T, E, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    E: ToPyErr + Send,
    F: FnOnce() -> Result<T, E> + Send,
{
    use activefiber_sphere::interrupt;
    let pool = crate::threads::pool();
    interrupt::clear();
    let (out, signal) = py.detach(move || {
        std::thread::scope(|scope| {
            let worker = scope.spawn(move || catch_unwind(AssertUnwindSafe(|| pool.install(f))));
            let mut signal = None;
            while !worker.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(50));
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        interrupt::request();
                        signal = Some(e);
                    }
                }
            }
            (worker.join().expect("the worker catches its panics"), signal)
        })
    });
    interrupt::clear();
    match signal {
        Some(e) => Err(e),
        None => finish(out),
    }
}
