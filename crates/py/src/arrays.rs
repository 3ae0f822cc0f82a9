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
