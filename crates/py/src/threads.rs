//! The one explicit rayon pool every long call runs in.
//!
//! Its size comes from `ACTIVEFIBER_NUM_THREADS` (default: all cores) and can be changed with
//! `activefiber.set_num_threads(n)`. Kernels partition work independently of the pool size, so
//! results do not depend on the thread count beyond round-off.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::sync::{Arc, OnceLock, RwLock};

static POOL: OnceLock<RwLock<Arc<rayon::ThreadPool>>> = OnceLock::new();

fn build_pool(n: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|i| format!("activefiber-{i}"))
        .build()
        .map_err(|e| e.to_string())
}

fn default_threads() -> usize {
    std::env::var("ACTIVEFIBER_NUM_THREADS")
        .ok()
        .and_then(|s| s.trim().parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
}

/// The current pool (built on first use).
pub fn pool() -> Arc<rayon::ThreadPool> {
    let lock = POOL.get_or_init(|| {
        let pool = build_pool(default_threads()).expect("cannot start the activefiber thread pool");
        RwLock::new(Arc::new(pool))
    });
    lock.read().unwrap_or_else(|e| e.into_inner()).clone()
}

/// Set the number of worker threads used by every later call.
#[pyfunction]
fn set_num_threads(n: i64) -> PyResult<()> {
    if n < 1 {
        return Err(PyValueError::new_err(format!(
            "set_num_threads: n = {n} is not allowed; it must be a positive integer"
        )));
    }
    let new = Arc::new(build_pool(n as usize).map_err(PyValueError::new_err)?);
    let lock = POOL.get_or_init(|| RwLock::new(new.clone()));
    *lock.write().unwrap_or_else(|e| e.into_inner()) = new;
    Ok(())
}

/// The number of worker threads long calls use.
#[pyfunction]
fn get_num_threads() -> usize {
    pool().current_num_threads()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    Ok(())
}
