//! Fiber mechanics: energy, forces, tangents, ghost points, random walks, relaxation and the
//! explicit-Euler time-step limit (`activefiber_fiber`). Points are `(M + 1, 3)`; `Q_mid` is
//! `(M, 6)` symmetric components `xx, xy, xz, yy, yz, zz` (the Python layer converts `(M, 3, 3)`).

use crate::arrays::{check_finite, check_shape, f64_array, f64_array_mut, f64_bytes, require_memory};
use crate::call::detached;
use activefiber_fiber::{self as fiber, Chains, FiberError, FiberMechanics, FiberParams, RelaxOptions, Relaxer};
use ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use std::sync::Mutex;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Largest magnitude of a fiber coordinate: squared differences of coordinates this large,
/// summed over up to 1e9 points and times moduli up to 1e100, stay below the float64 overflow
/// (1.8e308); beyond it the energy and forces would come back infinite without a word.
pub const X_LIMIT: f64 = 1e50;

/// Borrow `X` of shape `(M + 1, 3)`, finite and within [`X_LIMIT`].
fn points<'py>(x: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    let arr = f64_array(x, "X")?;
    check_shape("X", arr.shape(), &[None, Some(3)], "(M + 1, 3)")?;
    check_finite("X", arr.shape(), arr.as_slice()?, Some((X_LIMIT, "beyond it the fiber's energy overflows")))?;
    Ok(arr)
}

/// `X` and the optional `Q_mid` (shape `(M, 6)`), borrowed and checked.
struct FiberArrays<'py> {
    x: PyReadonlyArrayDyn<'py, f64>,
    q: Option<PyReadonlyArrayDyn<'py, f64>>,
}

impl<'py> FiberArrays<'py> {
    fn new(x: &Bound<'py, PyAny>, q: Option<&Bound<'py, PyAny>>) -> PyResult<Self> {
        let x = points(x)?;
        let segments = x.shape()[0].saturating_sub(1);
        let q = q
            .map(|q| {
                let arr = f64_array(q, "Q_mid")?;
                check_shape("Q_mid", arr.shape(), &[Some(segments), Some(6)], &format!("(M, 6) = ({segments}, 6)"))?;
                check_finite("Q_mid", arr.shape(), arr.as_slice()?, None)?;
                Ok::<_, PyErr>(arr)
            })
            .transpose()?;
        Ok(FiberArrays { x, q })
    }

    fn slices(&self) -> PyResult<(&[f64], Option<&[f64]>)> {
        Ok((self.x.as_slice()?, self.q.as_ref().map(|q| q.as_slice()).transpose()?))
    }
}

/// Energy parts `(bending, stretching, alignment)`.
type Parts = (f64, f64, f64);

fn to_points(flat: Vec<f64>) -> Array2<f64> {
    let n = flat.len() / 3;
    Array2::from_shape_vec((n, 3), flat).expect("flat points have 3 components each")
}

fn params(e: f64, k: f64, beta: f64, ds: f64) -> FiberParams {
    FiberParams { e, k, beta, ds }
}

/// `(bending, stretching, alignment)` parts of the discrete energy.
#[pyfunction]
#[pyo3(signature = (x, q_mid, e, k, beta, ds))]
fn fiber_energy(py: Python<'_>, x: &Bound<'_, PyAny>, q_mid: Option<&Bound<'_, PyAny>>, e: f64, k: f64, beta: f64, ds: f64) -> PyResult<Parts> {
    let arrays = FiberArrays::new(x, q_mid)?;
    let (xs, qs) = arrays.slices()?;
    let en = detached(py, || FiberMechanics::new().energy(xs, qs, &params(e, k, beta, ds)))?;
    Ok((en.bending, en.stretching, en.alignment))
}

/// Point forces `F_m = -∂ℰ_h/∂X_m`, shape `(M + 1, 3)`, and the energy parts.
#[pyfunction]
#[pyo3(signature = (x, q_mid, e, k, beta, ds))]
fn fiber_forces<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, q_mid: Option<&Bound<'py, PyAny>>, e: f64, k: f64, beta: f64, ds: f64) -> PyResult<(Bound<'py, PyArray2<f64>>, Parts)> {
    let arrays = FiberArrays::new(x, q_mid)?;
    let (xs, qs) = arrays.slices()?;
    let (f, en) = detached(py, || {
        let mut f = vec![0.0; xs.len()];
        let en = FiberMechanics::new().forces(xs, qs, &params(e, k, beta, ds), &mut f)?;
        Ok::<_, FiberError>((f, en))
    })?;
    Ok((to_points(f).into_pyarray(py), (en.bending, en.stretching, en.alignment)))
}

/// A force evaluator holding its work buffers: repeated calls at the same `M` do not allocate.
#[pyclass(name = "FiberMechanics", module = "activefiber._engine", frozen)]
pub struct PyFiberMechanics {
    params: FiberParams,
    mech: Mutex<FiberMechanics>,
}

#[pymethods]
impl PyFiberMechanics {
    #[new]
    fn new(e: f64, k: f64, beta: f64, ds: f64) -> PyResult<Self> {
        let params = params(e, k, beta, ds);
        params.validate().map_err(crate::errors::to_pyerr)?;
        Ok(PyFiberMechanics { params, mech: Mutex::new(FiberMechanics::new()) })
    }

    /// Write `F = -∂ℰ_h/∂X` into `out` (float64, C-contiguous, shape of `x`); return the parts.
    #[pyo3(signature = (x, q_mid, out))]
    fn forces_into(&self, py: Python<'_>, x: &Bound<'_, PyAny>, q_mid: Option<&Bound<'_, PyAny>>, out: &Bound<'_, PyAny>) -> PyResult<Parts> {
        let arrays = FiberArrays::new(x, q_mid)?;
        let (xs, qs) = arrays.slices()?;
        let mut out = f64_array_mut(out, "out", "X")?;
        check_shape("out", out.shape(), &[Some(xs.len() / 3), Some(3)], "the shape of X")?;
        let os = out.as_slice_mut().expect("checked contiguous");
        let p = self.params;
        let en = detached(py, || {
            let mut mech = self.mech.lock().unwrap_or_else(|e| e.into_inner());
            mech.forces(xs, qs, &p, os)
        })?;
        Ok((en.bending, en.stretching, en.alignment))
    }
}

/// Unit tangents of the `M` segments, shape `(M, 3)`.
#[pyfunction]
fn fiber_tangents<'py>(py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xa = points(x)?;
    let xs = xa.as_slice()?;
    let t = detached(py, || {
        let mut t = vec![0.0; xs.len().saturating_sub(3)];
        fiber::tangents(xs, &mut t).map(|_| t)
    })?;
    Ok(to_points(t).into_pyarray(py))
}

/// `(min, max, mean)` of the stretch `|X_s| - 1` over the segments.
#[pyfunction]
fn fiber_stretch(x: &Bound<'_, PyAny>, ds: f64) -> PyResult<(f64, f64, f64)> {
    let xa = points(x)?;
    let st = fiber::stretch_stats(xa.as_slice()?, ds).map_err(crate::errors::to_pyerr)?;
    Ok((st.min, st.max, st.mean))
}

/// Ghost points `[X_{-2}, X_{-1}, X_{M+1}, X_{M+2}]`, shape `(4, 3)`.
#[pyfunction]
fn fiber_ghost_points<'py>(py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xa = points(x)?;
    let g = fiber::ghost_points(xa.as_slice()?).map_err(crate::errors::to_pyerr)?;
    Ok(to_points(g.concat()).into_pyarray(py))
}

/// Discrete `X_ss` at the points with the ghost points, shape `(M + 1, 3)`.
#[pyfunction]
fn fiber_second_differences<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, ds: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let xa = points(x)?;
    let xs = xa.as_slice()?;
    let mut out = vec![0.0; xs.len()];
    fiber::second_differences(xs, ds, &mut out).map_err(crate::errors::to_pyerr)?;
    Ok(to_points(out).into_pyarray(py))
}

/// Reproducible random walk of `n_points` points with steps `ds` inside the sphere of `radius`.
#[pyfunction]
fn fiber_random_walk(py: Python<'_>, n_points: usize, ds: f64, radius: f64, seed: u64) -> PyResult<Bound<'_, PyArray2<f64>>> {
    require_memory(walk_bytes(n_points as f64), || format!("a random walk of M = {} segments", n_points.saturating_sub(1)))?;
    let x = detached(py, || fiber::random_walk(n_points, ds, radius, seed))?;
    Ok(to_points(x).into_pyarray(py))
}

/// Bytes of a random walk of `points` points: its coordinates and the copy handed to Python.
fn walk_bytes(points: f64) -> f64 {
    f64_bytes(2.0 * 3.0 * points)
}

/// Several fibers' random walks (`points[c]` points each) one after the other, and their
/// point offsets `[0, …, N]`: one fiber is [`fiber_random_walk`]; several start apart
/// (`activefiber_fiber::random_walks`).
#[pyfunction]
fn fiber_random_walks(py: Python<'_>, points: Vec<usize>, ds: f64, radius: f64, seed: u64) -> PyResult<(Bound<'_, PyArray2<f64>>, Vec<usize>)> {
    let total: f64 = points.iter().map(|&p| p as f64).sum();
    require_memory(walk_bytes(total), || format!("random walks of {total} points"))?;
    let (x, chains) = detached(py, || fiber::random_walks(&points, ds, radius, seed))?;
    Ok((to_points(x).into_pyarray(py), chains.offsets().to_vec()))
}

/// The chains of `offsets` (one fiber of all `n` points when None).
fn chains(offsets: Option<Vec<usize>>, n: usize) -> PyResult<Chains> {
    offsets.map_or_else(|| Chains::single(n), Chains::from_offsets).map_err(crate::errors::to_pyerr)
}

/// The default relaxation options for these parameters, as a dict.
#[pyfunction]
fn fiber_relax_defaults(py: Python<'_>, e: f64, k: f64, beta: f64, ds: f64, radius: f64) -> PyResult<Bound<'_, PyDict>> {
    let p = params(e, k, beta, ds);
    p.validate().map_err(crate::errors::to_pyerr)?;
    let o = RelaxOptions::for_fiber(&p, radius);
    let d = PyDict::new(py);
    d.set_item("radius", o.radius)?;
    d.set_item("ev_strength", o.ev_strength)?;
    d.set_item("cutoff", o.cutoff)?;
    d.set_item("dt", o.dt)?;
    d.set_item("max_steps", o.max_steps)?;
    d.set_item("force_tol", o.force_tol)?;
    Ok(d)
}

/// Relax a conformation (several fibers when `offsets` is given); returns the new points and a
/// report dict.
#[pyfunction]
#[pyo3(signature = (x, q_mid, e, k, beta, ds, radius, ev_strength, cutoff, dt, max_steps, force_tol, offsets=None))]
fn fiber_relax<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    q_mid: Option<&Bound<'py, PyAny>>,
    e: f64,
    k: f64,
    beta: f64,
    ds: f64,
    radius: f64,
    ev_strength: f64,
    cutoff: f64,
    dt: f64,
    max_steps: usize,
    force_tol: f64,
    offsets: Option<Vec<usize>>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
    let arrays = FiberArrays::new(x, q_mid)?;
    let (xs, qs) = arrays.slices()?;
    let chains = chains(offsets, xs.len() / 3)?;
    let o = RelaxOptions { radius, ev_strength, cutoff, dt, max_steps, force_tol };
    let (out, rep) = detached(py, || {
        let mut out = xs.to_vec();
        let rep = Relaxer::new().relax_chains(&mut out, &chains, qs, &params(e, k, beta, ds), &o)?;
        Ok::<_, FiberError>((out, rep))
    })?;
    let d = PyDict::new(py);
    d.set_item("steps", rep.steps)?;
    d.set_item("rejected", rep.rejected)?;
    d.set_item("energies", rep.energies.into_pyarray(py))?;
    d.set_item("max_force", rep.max_force)?;
    d.set_item("converged", rep.converged)?;
    d.set_item("min_distance", rep.min_distance)?;
    Ok((to_points(out).into_pyarray(py), d))
}

/// Smallest distance between points that are not neighbours along one fiber closer than
/// `cutoff`, or `None`.
#[pyfunction]
#[pyo3(signature = (x, cutoff, offsets=None))]
fn fiber_min_nonneighbour_distance(py: Python<'_>, x: &Bound<'_, PyAny>, cutoff: f64, offsets: Option<Vec<usize>>) -> PyResult<Option<f64>> {
    let xa = points(x)?;
    let xs = xa.as_slice()?;
    let chains = chains(offsets, xs.len() / 3)?;
    detached(py, || fiber::min_nonneighbour_distance(xs, &chains, cutoff))
}

/// `(stretching, bending)` time-step limits of the 6-point kernel for the fiber scheme
/// `"explicit"` or `"implicit"`.
#[pyfunction]
#[pyo3(signature = (h, k, e, scheme="explicit"))]
fn fiber_dt_limit(h: f64, k: f64, e: f64, scheme: &str) -> PyResult<(f64, f64)> {
    let lim = fiber::time_step_limit(h, k, e, fiber_scheme(scheme)?);
    Ok((lim.stretching, lim.bending))
}

/// The fiber scheme named `name` (`time.fiber_scheme` of a scene).
pub fn fiber_scheme(name: &str) -> PyResult<fiber::FiberScheme> {
    match name {
        "explicit" => Ok(fiber::FiberScheme::Explicit),
        "implicit" => Ok(fiber::FiberScheme::Implicit),
        "sbdf2" => Ok(fiber::FiberScheme::Sbdf2),
        other => Err(PyValueError::new_err(format!("time.fiber_scheme = {other:?} is not allowed; expected \"explicit\", \"implicit\" or \"sbdf2\""))),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFiberMechanics>()?;
    m.add_function(wrap_pyfunction!(fiber_energy, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_forces, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_tangents, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_stretch, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_ghost_points, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_second_differences, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_random_walk, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_random_walks, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_relax_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_relax, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_min_nonneighbour_distance, m)?)?;
    m.add_function(wrap_pyfunction!(fiber_dt_limit, m)?)?;
    Ok(())
}
