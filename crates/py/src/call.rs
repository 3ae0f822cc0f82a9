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
/// Nothing is cached from an interrupted formation. The worker signals its end, so a short call
/// (a solve with the factors formed) returns at once rather than at the next 50 ms check.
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
            use std::sync::mpsc::{channel, RecvTimeoutError};
            let (done, finished) = channel::<()>();
            let worker = scope.spawn(move || {
                let out = catch_unwind(AssertUnwindSafe(|| pool.install(f)));
                let _ = done.send(());
                out
            });
            let mut signal = None;
            while let Err(RecvTimeoutError::Timeout) = finished.recv_timeout(std::time::Duration::from_millis(50)) {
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
