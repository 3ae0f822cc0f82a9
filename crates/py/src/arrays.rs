//! Argument checks for arrays crossing the boundary, with messages naming the argument.

use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyReadwriteArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Accept only a C-contiguous float64 array; name the argument in the error.
pub fn f64_array<'py>(arg: &Bound<'py, PyAny>, name: &str) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let arr = arg.cast::<PyArrayDyn<f64>>().map_err(|_| {
        let dtype = arg
            .getattr("dtype")
            .map(|d| d.to_string())
            .unwrap_or_else(|_| arg.get_type().to_string());
        PyValueError::new_err(format!(
            "{name}: expected a numpy array of dtype float64, got {dtype}"
        ))
    })?;
    let ro = arr.try_readonly().map_err(|e| {
        PyValueError::new_err(format!("{name}: the array cannot be borrowed ({e})"))
    })?;
    if !ro.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name}: the array must be C-contiguous (use numpy.ascontiguousarray)"
        )));
    }
    Ok(ro)
}

/// A writable float64 C-contiguous numpy array argument (an output); `alias` names what it
/// must not share memory with, for the error raised when it cannot be borrowed.
pub fn f64_array_mut<'py>(arg: &Bound<'py, PyAny>, name: &str, alias: &str) -> PyResult<PyReadwriteArrayDyn<'py, f64>> {
    let arr = arg
        .cast::<PyArrayDyn<f64>>()
        .map_err(|_| PyValueError::new_err(format!("{name}: expected a numpy array of dtype float64")))?;
    let rw = arr
        .try_readwrite()
        .map_err(|e| PyValueError::new_err(format!("{name}: the array cannot be written ({e}); it must not alias {alias}")))?;
    if !rw.is_c_contiguous() {
        return Err(PyValueError::new_err(format!("{name}: the array must be C-contiguous")));
    }
    Ok(rw)
}

/// Check an array's shape against the expected one; `None` entries match any length.
pub fn check_shape(name: &str, shape: &[usize], expected: &[Option<usize>], what: &str) -> PyResult<()> {
    let ok = shape.len() == expected.len()
        && shape.iter().zip(expected).all(|(s, e)| e.is_none_or(|e| e == *s));
    if ok {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name}: shape {shape:?} is not allowed; expected {what}"
        )))
    }
}

/// Fraction of the memory available now that one request may take (as the sphere's matrix
/// check and the scene validation allow).
pub const MEMORY_SHARE: f64 = 0.9;

/// Refuse a request of `bytes` (an estimate, as `f64` so that absurd sizes do not wrap around)
/// beyond [`MEMORY_SHARE`] of the memory available now, as a Python `MemoryError` naming
/// `what`. Every allocation sized by user input goes through this before it is made: the Rust
/// allocator does not return an error, it aborts the process.
pub fn require_memory(bytes: f64, what: impl FnOnce() -> String) -> PyResult<()> {
    let Some(avail) = activefiber_sphere::available_memory() else { return Ok(()) };
    let allowed = MEMORY_SHARE * avail as f64;
    if bytes.is_nan() || bytes > allowed {
        return Err(pyo3::exceptions::PyMemoryError::new_err(format!(
            "{} needs {} GB, more than the {} GB this machine has available",
            what(),
            three_digits(bytes / 1e9),
            three_digits(allowed / 1e9)
        )));
    }
    Ok(())
}

/// `x` to about three significant digits, as Python's `:.3g` shows sizes in the other messages.
fn three_digits(x: f64) -> String {
    match x {
        x if !x.is_finite() || x >= 1e5 => format!("{x:.2e}"),
        x if x >= 100.0 => format!("{x:.0}"),
        x if x >= 10.0 => format!("{x:.1}"),
        x => format!("{x:.2}"),
    }
}

/// Bytes of `count` float64 values, for [`require_memory`].
pub fn f64_bytes(count: f64) -> f64 {
    8.0 * count
}

/// Bytes of one complex spectrum of a real `n³` transform (`n² (n/2 + 1)` complex values).
pub fn spectrum_bytes(n: usize) -> f64 {
    let n = n as f64;
    16.0 * n * n * (n / 2.0 + 1.0).floor()
}

/// Refuse NaN, infinite or larger than `limit` in magnitude values of the array `name`, naming
/// the first bad element's index; `limit` says what the bound means (e.g. "the closure's domain").
/// A pass over the array, before the kernel is called (the kernels assume finite input).
pub fn check_finite(name: &str, shape: &[usize], values: &[f64], limit: Option<(f64, &str)>) -> PyResult<()> {
    let bound = limit.map_or(f64::INFINITY, |(l, _)| l);
    let Some(i) = values.iter().position(|v| !(v.is_finite() && v.abs() <= bound)) else { return Ok(()) };
    let mut index = vec![0; shape.len()];
    let mut rest = i;
    for (k, len) in shape.iter().enumerate().rev() {
        index[k] = rest % len;
        rest /= len;
    }
    let shown = index.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(", ");
    let v = values[i];
    let value = if v.is_nan() { "nan".to_string() } else if v.is_infinite() { format!("{}inf", if v < 0.0 { "-" } else { "" }) } else { format!("{v:e}") };
    let why = match limit {
        Some((l, what)) if v.is_finite() => format!("expected values of magnitude at most {l:e} ({what})"),
        _ => "expected finite values".to_string(),
    };
    Err(PyValueError::new_err(format!("{name}: element ({shown}) is {value}; {why}")))
}
