//! `BinghamClosure`: the fitted Bingham closure, `S_B(Q):A` and the full fourth moment.

use crate::arrays::{check_finite, f64_array, f64_array_mut, f64_bytes, require_memory};
use crate::call::detached;
use activefiber_closure::{BinghamClosure, ClosureError, MomentTable};
use ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Check full tensors: shape `(..., 3, 3)`.
fn tensor_shape(name: &str, shape: &[usize]) -> PyResult<()> {
    if shape.len() < 2 || shape[shape.len() - 2..] != [3, 3] {
        return Err(PyValueError::new_err(format!("{name}: shape {shape:?} is not allowed; expected (..., 3, 3)")));
    }
    Ok(())
}

/// Check a structure-of-arrays symmetric field: shape `(6, ...)`.
fn sym_field_shape(name: &str, shape: &[usize]) -> PyResult<()> {
    if shape.is_empty() || shape[0] != 6 {
        return Err(PyValueError::new_err(format!(
            "{name}: shape {shape:?} is not allowed; expected (6, ...) with components xx, xy, xz, yy, yz, zz"
        )));
    }
    Ok(())
}

/// Largest magnitude of a component of Q the closure takes. A feasible Q (trace 1, eigenvalues
/// in [0, 1]) has components in [-1/2, 1]; round-off and under-resolved advection leave it by
/// far less, and the projection onto the feasible set of a Q a thousand times outside it
/// returns a moment that has nothing to do with the input, so such a Q is refused instead.
pub const Q_LIMIT: f64 = 1e3;

/// The checks every closure entry point makes before the kernel runs: `q` finite and within
/// [`Q_LIMIT`], `a` (if any) finite, each naming the array and its first bad element.
fn check_inputs(q: (&str, &PyReadonlyArrayDyn<'_, f64>), a: Option<(&str, &PyReadonlyArrayDyn<'_, f64>)>) -> PyResult<()> {
    let (name, q) = q;
    check_finite(name, q.shape(), q.as_slice()?, Some((Q_LIMIT, "the closure's domain: a feasible Q has components in [-1/2, 1]")))?;
    if let Some((name, a)) = a {
        check_finite(name, a.shape(), a.as_slice()?, None)?;
    }
    Ok(())
}

/// The Bingham closure built from the arrays of the coefficient file.
#[pyclass(name = "BinghamClosure", module = "activefiber._engine", frozen)]
pub struct PyBinghamClosure {
    pub(crate) core: BinghamClosure,
}

#[pymethods]
impl PyBinghamClosure {
    #[new]
    fn new(r_breaks: &Bound<'_, PyAny>, s_breaks: &Bound<'_, PyAny>, coeffs: &Bound<'_, PyAny>, tolerance: f64) -> PyResult<Self> {
        let rb = f64_array(r_breaks, "r_breaks")?;
        let sb = f64_array(s_breaks, "s_breaks")?;
        let c = f64_array(coeffs, "coeffs")?;
        let shape = c.shape().to_vec();
        if shape.len() != 5 || shape[2] != 3 || shape[3] != shape[4] || shape[3] == 0 {
            return Err(PyValueError::new_err(format!(
                "coeffs: shape {shape:?} is not allowed; expected (patches_r, patches_s, 3, degree+1, degree+1)"
            )));
        }
        let table = MomentTable::new(rb.as_slice().expect("checked contiguous"), sb.as_slice().expect("checked contiguous"), shape[3] - 1, c.as_slice().expect("checked contiguous"))
            .map_err(crate::errors::to_pyerr)?;
        let core = BinghamClosure::new(table, tolerance).map_err(crate::errors::to_pyerr)?;
        Ok(PyBinghamClosure { core })
    }

    #[getter]
    fn degree(&self) -> usize {
        self.core.table().degree()
    }

    /// `S_B(Q):A` on `(6, ...)` fields, or on `k` stacked A fields `(k, 6, ...)` sharing Q;
    /// returns `(out, projected)` with `out` shaped like `a`. With `out` given (float64,
    /// C-contiguous, the shape of `a`), the result is written there and no memory is allocated,
    /// as in the time step.
    #[pyo3(signature = (q, a, out=None))]
    fn contract<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>, a: &Bound<'py, PyAny>, out: Option<&Bound<'py, PyAny>>) -> PyResult<(Bound<'py, PyAny>, usize)> {
        let q = f64_array(q, "q6")?;
        let a = f64_array(a, "a6")?;
        sym_field_shape("q6", q.shape())?;
        let stacked = a.shape().len() == q.shape().len() + 1 && a.shape()[1..] == *q.shape();
        if a.shape() != q.shape() && !stacked {
            return Err(PyValueError::new_err(format!(
                "a6: shape {:?} is not allowed; expected the shape of q6, {:?}, or (k,) + that shape",
                a.shape(),
                q.shape()
            )));
        }
        check_inputs(("q6", &q), Some(("a6", &a)))?;
        let shape = a.shape().to_vec();
        let (qs, as_) = (q.as_slice().expect("checked contiguous"), a.as_slice().expect("checked contiguous"));
        if let Some(target) = out {
            let mut rw = f64_array_mut(target, "out", "q6 or a6")?;
            if rw.shape() != shape.as_slice() {
                return Err(PyValueError::new_err(format!("out: shape {:?} is not allowed; expected the shape of a, {shape:?}", rw.shape())));
            }
            let os = rw.as_slice_mut().expect("checked contiguous");
            let count = detached(py, || self.core.contract_many(qs, as_, os))?;
            return Ok((target.clone(), count));
        }
        let (out, count) = detached(py, || {
            let mut out = ArrayD::<f64>::zeros(IxDyn(&shape));
            let count = self.core.contract_many(qs, as_, out.as_slice_mut().expect("fresh array"))?;
            Ok::<_, ClosureError>((out, count))
        })?;
        Ok((out.into_pyarray(py).into_any(), count))
    }

    /// `S_B(Q):A` on full tensors `(..., 3, 3)` (float64, C-contiguous, finite, symmetric),
    /// copied per task into the kernel's structure-of-arrays layout and back; returns `(out, projected)` with `out` the
    /// shape of `a` (written into `out` when given).
    #[pyo3(signature = (q, a, out=None))]
    fn contract_tensors<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>, a: &Bound<'py, PyAny>, out: Option<&Bound<'py, PyAny>>) -> PyResult<(Bound<'py, PyAny>, usize)> {
        let q = f64_array(q, "Q")?;
        let a = f64_array(a, "A")?;
        tensor_shape("Q", q.shape())?;
        if a.shape() != q.shape() {
            return Err(PyValueError::new_err(format!("A: shape {:?} is not allowed; expected the shape of Q, {:?}", a.shape(), q.shape())));
        }
        check_inputs(("Q", &q), Some(("A", &a)))?;
        let shape = a.shape().to_vec();
        let (qs, as_) = (q.as_slice().expect("checked contiguous"), a.as_slice().expect("checked contiguous"));
        if let Some(target) = out {
            let mut rw = f64_array_mut(target, "out", "Q or A")?;
            if rw.shape() != shape.as_slice() {
                return Err(PyValueError::new_err(format!("out: shape {:?} is not allowed; expected the shape of A, {shape:?}", rw.shape())));
            }
            let os = rw.as_slice_mut().expect("checked contiguous");
            let count = detached(py, || self.core.contract_tensors(qs, as_, os))?;
            return Ok((target.clone(), count));
        }
        let (out, count) = detached(py, || {
            // not zeroed: the kernel writes every value of every tensor (both triangles)
            let mut out = ArrayD::<f64>::uninit(IxDyn(&shape));
            let slice = out.as_slice_mut().expect("fresh array");
            // SAFETY: MaybeUninit<f64> has the layout of f64, and the values are only read after
            // `contract_tensors` returned Ok, having written all of them.
            let values = unsafe { std::slice::from_raw_parts_mut(slice.as_mut_ptr().cast::<f64>(), slice.len()) };
            let count = self.core.contract_tensors(qs, as_, values)?;
            // SAFETY: as above.
            Ok::<_, ClosureError>((unsafe { out.assume_init() }, count))
        })?;
        Ok((out.into_pyarray(py).into_any(), count))
    }

    /// Full fourth moments of full tensors `(..., 3, 3)`; returns `(S of shape (..., 3, 3, 3, 3),
    /// projected)`.
    fn fourth_moment_tensors<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, usize)> {
        let q = f64_array(q, "Q")?;
        tensor_shape("Q", q.shape())?;
        check_inputs(("Q", &q), None)?;
        let mut shape = q.shape().to_vec();
        shape.extend([3, 3]);
        require_memory(f64_bytes(9.0 * q.len() as f64), || format!("fourth moments of {} tensors", q.len() / 9))?;
        let qs = q.as_slice().expect("checked contiguous");
        let (out, count) = detached(py, || {
            let mut out = ArrayD::<f64>::zeros(IxDyn(&shape));
            let count = self.core.fourth_moment_tensors(qs, out.as_slice_mut().expect("fresh array"))?;
            Ok::<_, ClosureError>((out, count))
        })?;
        Ok((out.into_pyarray(py), count))
    }

    /// Full fourth moments of a `(6, m)` field; returns `(S of shape (m, 3, 3, 3, 3), projected)`.
    fn fourth_moment<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, usize)> {
        let q = f64_array(q, "q")?;
        sym_field_shape("q", q.shape())?;
        check_inputs(("q", &q), None)?;
        let m = q.len() / 6;
        require_memory(f64_bytes(81.0 * m as f64), || format!("fourth moments of {m} tensors"))?;
        let qs = q.as_slice().expect("checked contiguous");
        let (out, count) = detached(py, || {
            let mut out = ArrayD::<f64>::zeros(IxDyn(&[m, 3, 3, 3, 3]));
            let count = self.core.fourth_moment(qs, out.as_slice_mut().expect("fresh array"))?;
            Ok::<_, ClosureError>((out, count))
        })?;
        Ok((out.into_pyarray(py), count))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBinghamClosure>()?;
    Ok(())
}
