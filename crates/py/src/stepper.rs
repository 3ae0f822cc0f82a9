//! `Stepper`: the engine's time step for one scene. The binding reads the validated `Scene`
//! into the engine's typed [`StepConfig`] and makes one detached call that assembles it.

use crate::arrays::f64_array;
use crate::call::{detached, detached_interruptible};
use crate::closure::PyBinghamClosure;
use activefiber_engine::{AdaptiveConfig, DomainConfig, FiberConfig, StepConfig, Stepper, SuspensionConfig, SuspensionParams, TangentField};
use activefiber_fiber::{Chains, FiberParams};
use activefiber_grid::Grid;
use activefiber_ib::kernel;
use activefiber_sphere::{DomainOptions, MarkerSet};
use ndarray::{Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArray4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

/// `scene.<section>.<name>`, naming the field when it is missing or of the wrong type.
fn field<'py, T: pyo3::conversion::FromPyObjectOwned<'py>>(scene: &Bound<'py, PyAny>, section: &str, name: &str) -> PyResult<T> {
    let v = scene.getattr(section)?.getattr(name)?;
    v.extract::<T>().map_err(|_| PyValueError::new_err(format!("{section}.{name} = {v} has the wrong type")))
}

/// An optional float64 array argument as a flat vector.
fn flat(a: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<Vec<f64>>> {
    match a {
        Some(a) if !a.is_none() => Ok(Some(f64_array(a, name)?.as_slice().expect("checked contiguous").to_vec())),
        _ => Ok(None),
    }
}

/// The adaptive step's tolerances of `scene.time`, or `None` when `time.adaptive` is false.
fn adaptive_config(scene: &Bound<'_, PyAny>) -> PyResult<Option<AdaptiveConfig>> {
    if !field::<bool>(scene, "time", "adaptive")? {
        return Ok(None);
    }
    Ok(Some(AdaptiveConfig {
        levels: field(scene, "time", "adaptive_levels")?,
        cfl: field(scene, "time", "cfl")?,
        max_dstretch: field(scene, "time", "max_dstretch")?,
    }))
}

/// The engine's configuration of a validated `Scene` with its initial state.
#[allow(clippy::too_many_arguments)]
fn step_config(scene: &Bound<'_, PyAny>, q0: Option<Vec<f64>>, fiber: Option<Vec<f64>>, fiber_offsets: Option<Vec<usize>>, tracers: Option<Vec<f64>>, closure: Option<&Bound<'_, PyBinghamClosure>>, r_h: Option<f64>, cache_dir: Option<String>, imposed_tangent: Option<[f64; 3]>) -> PyResult<StepConfig> {
    let (n, length): (usize, f64) = (field(scene, "domain", "n")?, field(scene, "domain", "length")?);
    let grid = Grid::new(n, length).map_err(crate::errors::to_pyerr)?;
    let kern = kernel(&field::<String>(scene, "domain", "kernel")?).map_err(crate::errors::to_pyerr)?;
    let domain = match field::<String>(scene, "domain", "kind")?.as_str() {
        "periodic" => DomainConfig::Periodic,
        "sphere" => DomainConfig::Sphere {
            options: DomainOptions {
                radius: field(scene, "domain", "radius")?,
                spacing_h: field(scene, "domain", "marker_spacing")?,
                inset_h: field(scene, "domain", "marker_inset")?,
                tikhonov: field(scene, "domain", "tikhonov")?,
                cache_dir: cache_dir.map(Into::into),
                markers: MarkerSet::parse(&field::<String>(scene, "domain", "markers")?).map_err(|e| PyValueError::new_err(format!("domain.{e}")))?,
            },
            nu: field(scene, "suspension", "nu")?,
        },
        other => return Err(PyValueError::new_err(format!("domain.kind = {other:?} is not allowed; expected \"periodic\" or \"sphere\""))),
    };
    let suspension = match (q0, closure) {
        (None, _) => None,
        (Some(_), None) => return Err(PyValueError::new_err("closure: a suspension (q0 given) needs the Bingham closure")),
        (Some(q0), Some(c)) => Some(SuspensionConfig {
            params: SuspensionParams { sigma_a: field(scene, "suspension", "sigma_a")?, d_t: field(scene, "suspension", "D_T")?, d_r: field(scene, "suspension", "D_R")?, beta: field(scene, "suspension", "beta")?, sigma_b: field(scene, "suspension", "sigma_b")?, zeta: field(scene, "suspension", "zeta")? },
            closure: Box::new(c.get().core.clone()),
            q0,
            imposed_tangent,
        }),
    };
    if imposed_tangent.is_some() && suspension.is_none() {
        return Err(PyValueError::new_err("imposed_tangent: it aligns a suspension, and this stepper has none (q0 is None)"));
    }
    let fiber = match fiber {
        None => None,
        Some(points) => {
            let tangent_field = match field::<String>(scene, "suspension", "tangent_field")?.as_str() {
                "vector" => TangentField::Vector,
                "tensor" => TangentField::Tensor,
                other => return Err(PyValueError::new_err(format!("suspension.tangent_field = {other:?} is not allowed; expected \"vector\" or \"tensor\""))),
            };
            let ds = field::<f64>(scene, "fiber", "ds_over_h")? * grid.h();
            let r_h = r_h.ok_or_else(|| PyValueError::new_err("r_h: a scene with a fiber needs its hydrodynamic radius (activefiber.ib.hydrodynamic_radius)"))?;
            let scheme = crate::fiber::fiber_scheme(&field::<String>(scene, "time", "fiber_scheme")?)?;
            let chains = fiber_offsets.map(Chains::from_offsets).transpose().map_err(crate::errors::to_pyerr)?;
            Some(FiberConfig { params: FiberParams { e: field(scene, "fiber", "E")?, k: field(scene, "fiber", "K")?, beta: 0.0, ds }, points, chains, tangent_field, r_h, scheme })
        }
    };
    Ok(StepConfig { grid, dt: field(scene, "time", "dt")?, kernel: kern, domain, suspension, fiber, tracers, adaptive: adaptive_config(scene)? })
}

/// The scene's time stepper. Build once; `run(k)` advances k steps without the GIL.
#[pyclass(name = "Stepper", module = "activefiber._engine", frozen)]
pub struct PyStepper {
    inner: Mutex<Stepper>,
    n: usize,
    info: Py<PyDict>,
}

#[pymethods]
impl PyStepper {
    /// Parameters: a validated `Scene`; the initial Q (`(6, n, n, n)`, or None without a
    /// suspension; outside a sphere it is replaced by the wall's anchoring), fiber points
    /// (`(N, 3)` or None; several fibers one after the other, fiber c at points
    /// `fiber_offsets[c] .. fiber_offsets[c + 1]`, one fiber when `fiber_offsets` is None), tracer points (`(T, 3)` or None), the closure (None without a
    /// suspension), the fiber's hydrodynamic radius `r_h`, the sphere factor cache folder, and
    /// `imposed_tangent`, a 3-vector τ whose uniform `T = ττ` aligns the suspension in place of
    /// a fiber's (the frozen space-filling fiber of the linear stability analysis' base state
    /// when |τ| = 1).
    #[new]
    #[pyo3(signature = (scene, q0=None, fiber=None, tracers=None, closure=None, *, r_h=None, cache_dir=None, imposed_tangent=None, fiber_offsets=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(py: Python<'_>, scene: &Bound<'_, PyAny>, q0: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>, closure: Option<&Bound<'_, PyBinghamClosure>>, r_h: Option<f64>, cache_dir: Option<String>, imposed_tangent: Option<[f64; 3]>, fiber_offsets: Option<Vec<usize>>) -> PyResult<Self> {
        let config = step_config(scene, flat(q0, "q0")?, flat(fiber, "fiber")?, fiber_offsets, flat(tracers, "tracers")?, closure, r_h, cache_dir, imposed_tangent)?;
        let n = config.grid.n();
        let radius = match &config.domain {
            DomainConfig::Sphere { options, .. } => Some(options.radius),
            DomainConfig::Periodic => None,
        };
        let (stepper, factors) = detached_interruptible(py, move || config.build())?;
        let info = PyDict::new(py);
        if let Some(r) = radius {
            info.set_item("radius", r)?;
        }
        for f in &factors {
            info.set_item(f.operator, crate::sphere::info_dict(py, &f.info)?)?;
        }
        Ok(PyStepper { inner: Mutex::new(stepper), n, info: info.unbind() })
    }

    /// Advance `steps` steps (GIL released). Raises NumericalError naming the step, time and
    /// field at the first non-finite value; the state is then that of the failed step.
    fn run(&self, py: Python<'_>, steps: u64) -> PyResult<()> {
        detached(py, || self.inner.lock().unwrap_or_else(|e| e.into_inner()).run(steps))
    }

    #[getter]
    fn step(&self) -> u64 {
        self.inner.lock().unwrap().step_index()
    }
    #[getter]
    fn time(&self) -> f64 {
        self.inner.lock().unwrap().time()
    }
    /// Formation details of the sphere's matrices (empty for a periodic scene).
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> Bound<'py, PyDict> {
        self.info.bind(py).clone()
    }

    /// Copy of Q, `(6, n, n, n)` (components xx, xy, xz, yy, yz, zz), or None.
    fn q<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray4<f64>>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        st.q().map(|q| Array4::from_shape_vec((6, n, n, n), q.to_vec()).expect("shape").into_pyarray(py))
    }
    /// Copy of the face velocity of the last step, `(3, n, n, n)`.
    fn velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray4<f64>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        Array4::from_shape_vec((3, n, n, n), st.velocity().to_vec()).expect("shape").into_pyarray(py)
    }
    /// Copy of the fiber points `(M+1, 3)`, or None.
    fn fiber<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let st = self.inner.lock().unwrap();
        st.fiber_points().map(|x| Array2::from_shape_vec((x.len() / 3, 3), x.to_vec()).expect("shape").into_pyarray(py))
    }
    /// Copy of the tracer points `(T, 3)`, or None.
    fn tracers<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray2<f64>>> {
        let st = self.inner.lock().unwrap();
        st.tracer_points().map(|x| Array2::from_shape_vec((x.len() / 3, 3), x.to_vec()).expect("shape").into_pyarray(py))
    }

    /// Restore an exact state (checkpoint); `carried` is `carried()` of the same moment.
    #[pyo3(signature = (step, time, q=None, fiber=None, tracers=None, carried=None))]
    fn set_state(&self, step: u64, time: f64, q: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>, carried: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let (q, f, t, c) = (flat(q, "q")?, flat(fiber, "fiber")?, flat(tracers, "tracers")?, flat(carried, "carried")?);
        let mut st = self.inner.lock().unwrap();
        st.set_state(step, time, q.as_deref(), f.as_deref(), t.as_deref(), c.as_deref()).map_err(crate::errors::to_pyerr)
    }

    /// The state the next step needs besides Q, fiber and tracers (the periodic active force
    /// spectra), as a flat float64 array; empty when the scene carries nothing.
    fn carried<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.lock().unwrap().carried_state().into_pyarray(py)
    }

    /// Cells whose centre is inside the sphere (`(n, n, n)` bool); None in a periodic box or
    /// without a suspension.
    fn inside<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray3<bool>>> {
        let n = self.n;
        let st = self.inner.lock().unwrap();
        st.inside().map(|m| Array3::from_shape_vec((n, n, n), m.to_vec()).expect("shape").into_pyarray(py))
    }

    /// Per-frame diagnostics: fiber energy parts and stretch of the current state, max |u| of
    /// the last step, closure projections, the constraint stress' Stokes solves (`flow_iterations`,
    /// only with σ_b ≠ 0), with an adaptive step the next substep's `dt`, the smallest
    /// accepted `dt_min`, and the accepted `substeps`, `rejected_steps` and `forced_steps` (accepted at the smallest step over a
    /// tolerance), and seconds per phase;
    /// counts and timings since the last call (reset).
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut st = self.inner.lock().unwrap();
        st.refresh().map_err(crate::errors::to_pyerr)?;
        let d = PyDict::new(py);
        if let Some(f) = st.fiber() {
            let e = f.energy();
            d.set_item("fiber_energy", e.total())?;
            d.set_item("fiber_bending", e.bending)?;
            d.set_item("fiber_stretching", e.stretching)?;
            d.set_item("fiber_alignment", e.alignment)?;
            let s = f.stretch().map_err(crate::errors::to_pyerr)?;
            d.set_item("stretch_max", s.max)?;
            d.set_item("stretch_mean", s.mean)?;
            d.set_item("stretch_min", s.min)?;
        }
        d.set_item("max_u", st.velocity().iter().fold(0.0f64, |a, b| a.max(b.abs())))?;
        d.set_item("closure_projections", st.take_projected())?;
        if let Some(n) = st.take_flow_iterations() {
            d.set_item("flow_iterations", n)?;
        }
        if let Some(a) = st.take_adaptive() {
            d.set_item("dt", a.dt)?;
            d.set_item("dt_min", if a.dt_min.is_finite() { a.dt_min } else { a.dt })?;
            d.set_item("substeps", a.accepted)?;
            d.set_item("rejected_steps", a.rejected)?;
            d.set_item("forced_steps", a.forced)?;
        }
        let t = PyDict::new(py);
        for (name, secs) in st.take_timings() {
            t.set_item(name, secs)?;
        }
        d.set_item("timings", t)?;
        Ok(d)
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyStepper>()?;
    Ok(())
}
