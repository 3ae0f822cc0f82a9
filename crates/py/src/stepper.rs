//! `Stepper`: the engine's time step for one scene, built from a plain configuration mapping
//! that `activefiber.simulation` derives from a validated `Scene`.

use crate::arrays::f64_array;
use crate::call::detached;
use crate::closure::PyBinghamClosure;
use crate::errors::{Kind, ToPyErr};
use activefiber_engine::{EngineError, Fiber, Flow, Mover, QSolver, SphereData, Stepper, Suspension, SuspensionParams, TangentField};
use activefiber_fiber::FiberParams;
use activefiber_grid::{Grid, HelmholtzSolver, StokesSolver};
use activefiber_ib::kernel;
use activefiber_sphere::{factor_key, mobility_factor, scene_markers, ConstrainedHelmholtz, ConstrainedStokes, DomainOptions, FactorCache, FactorInfo, Operator, SphereError};
use ndarray::{Array2, Array4};
use numpy::{IntoPyArray, PyArray2, PyArray4};
use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Mutex;

impl ToPyErr for EngineError {
    fn kind(&self) -> Kind {
        match self {
            EngineError::Blowup { .. } => Kind::Numerical,
            EngineError::Invalid(_) => Kind::InvalidInput,
        }
    }
    fn message(&self) -> String {
        self.to_string()
    }
}

/// Errors while building: sphere factors or engine parts.
enum BuildError {
    Sphere(SphereError),
    Engine(EngineError),
}

impl ToPyErr for BuildError {
    fn kind(&self) -> Kind {
        match self {
            BuildError::Sphere(e) => e.kind(),
            BuildError::Engine(e) => e.kind(),
        }
    }
    fn message(&self) -> String {
        match self {
            BuildError::Sphere(e) => e.message(),
            BuildError::Engine(e) => e.message(),
        }
    }
}

fn get<'py, T: FromPyObjectOwned<'py>>(cfg: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    let v = cfg.get_item(key)?.ok_or_else(|| PyKeyError::new_err(format!("stepper configuration lacks {key:?}")))?;
    v.extract::<T>().map_err(|_| PyValueError::new_err(format!("stepper configuration {key:?}: {v} has the wrong type")))
}

use pyo3::conversion::FromPyObjectOwned;

/// The scene's time stepper. Build once; `run(k)` advances k steps without the GIL.
#[pyclass(name = "Stepper", module = "activefiber._engine", frozen)]
pub struct PyStepper {
    inner: Mutex<Stepper>,
    n: usize,
    info: Py<PyDict>,
}

#[pymethods]
impl PyStepper {
    /// Parameters: the periodic grid `(n, length)`, a configuration mapping (keys below), the
    /// initial Q (`(6, n, n, n)`, or None without a suspension), fiber points (`(M+1, 3)` or
    /// None), tracer points (`(T, 3)` or None) and the closure (None without a suspension).
    ///
    /// Keys: dt, domain ("periodic" | "sphere"), kernel, and for a sphere radius,
    /// marker_spacing and marker_inset (in units of h), tikhonov, cache_dir (str or None), nu; for a
    /// suspension sigma_a, D_T, D_R, beta, tangent_field ("vector" | "tensor"); for a fiber
    /// E, K, ds, r_h. Optional without a fiber: imposed_tangent, a 3-vector τ whose uniform
    /// `T = ττ` aligns the suspension in place of a fiber's (the frozen space-filling fiber of
    /// the linear stability analysis' base state when |τ| = 1).
    #[new]
    #[pyo3(signature = (n, length, config, q0=None, fiber=None, tracers=None, closure=None))]
    fn new(py: Python<'_>, n: usize, length: f64, config: &Bound<'_, PyDict>, q0: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>, closure: Option<&Bound<'_, PyBinghamClosure>>) -> PyResult<Self> {
        let grid = Grid::new(n, length).map_err(crate::errors::to_pyerr)?;
        let dt: f64 = get(config, "dt")?;
        let domain: String = get(config, "domain")?;
        let kernel_name: String = get(config, "kernel")?;
        let kern = kernel(&kernel_name).map_err(crate::errors::to_pyerr)?;
        let sphere = match domain.as_str() {
            "periodic" => None,
            "sphere" => Some(DomainOptions {
                radius: get(config, "radius")?,
                spacing_h: get(config, "marker_spacing")?,
                inset_h: get(config, "marker_inset")?,
                tikhonov: get(config, "tikhonov")?,
                cache_dir: get::<Option<String>>(config, "cache_dir")?.map(Into::into),
            }),
            other => return Err(PyValueError::new_err(format!("domain = {other:?} is not allowed; expected \"periodic\" or \"sphere\""))),
        };
        let vec_of = |a: Option<&Bound<'_, PyAny>>, name: &str| -> PyResult<Option<Vec<f64>>> {
            match a {
                None => Ok(None),
                Some(a) if a.is_none() => Ok(None),
                Some(a) => Ok(Some(f64_array(a, name)?.as_slice().expect("checked contiguous").to_vec())),
            }
        };
        let q0 = vec_of(q0, "q0")?;
        let fiber_x = vec_of(fiber, "fiber")?;
        let tracer_x = vec_of(tracers, "tracers")?;
        let suspension_cfg = match (&q0, closure) {
            (Some(_), Some(c)) => {
                let params = SuspensionParams { sigma_a: get(config, "sigma_a")?, d_t: get(config, "D_T")?, d_r: get(config, "D_R")?, beta: get(config, "beta")? };
                let nu: f64 = if sphere.is_some() { get(config, "nu")? } else { 0.0 };
                Some((params, nu, c.get().core.clone()))
            }
            (Some(_), None) => return Err(PyValueError::new_err("closure: a suspension (q0 given) needs the Bingham closure")),
            _ => None,
        };
        let tangent_field = match fiber_x.is_some() && suspension_cfg.is_some() {
            true => match get::<String>(config, "tangent_field")?.as_str() {
                "vector" => TangentField::Vector,
                "tensor" => TangentField::Tensor,
                other => return Err(PyValueError::new_err(format!("tangent_field = {other:?} is not allowed; expected \"vector\" or \"tensor\""))),
            },
            false => TangentField::Vector,
        };
        let fiber_cfg = match &fiber_x {
            Some(_) => Some((FiberParams { e: get(config, "E")?, k: get(config, "K")?, beta: suspension_cfg.as_ref().map_or(0.0, |s| s.0.beta), ds: get(config, "ds")? }, get::<f64>(config, "r_h")?)),
            None => None,
        };
        let imposed_tangent: Option<[f64; 3]> = match config.get_item("imposed_tangent")? {
            Some(v) if !v.is_none() => Some(v.extract().map_err(|_| PyValueError::new_err(format!("stepper configuration \"imposed_tangent\": {v} is not allowed; expected three numbers")))?),
            _ => None,
        };
        if imposed_tangent.is_some() && suspension_cfg.is_none() {
            return Err(PyValueError::new_err("stepper configuration \"imposed_tangent\": it aligns a suspension, and this stepper has none (q0 is None)"));
        }
        let info = PyDict::new(py);
        let radius = sphere.as_ref().map(|s| s.radius);
        let (stepper, factors) = detached(py, move || -> Result<(Stepper, Vec<(&'static str, FactorInfo)>), BuildError> {
            let mut factors = Vec::new();
            let needs_flow = fiber_x.is_some() || suspension_cfg.as_ref().is_some_and(|s| s.0.sigma_a != 0.0) || tracer_x.is_some();
            let markers = match &sphere {
                Some(s) => Some(scene_markers(&grid, kern, s).map_err(BuildError::Sphere)?),
                None => None,
            };
            let cache = sphere.as_ref().and_then(|s| s.cache_dir.as_ref()).map(FactorCache::new);
            let flow = match (needs_flow, &sphere, &markers) {
                (false, _, _) => None,
                (true, None, _) => Some(Flow::Periodic(StokesSolver::new(grid))),
                (true, Some(s), Some(m)) => {
                    let key = cache.as_ref().map(|c| (c, factor_key(&grid, kern, m, Operator::Stokes, s.tikhonov)));
                    let (factor, fi) = mobility_factor(grid, kern, m, Operator::Stokes, s.tikhonov, key).map_err(BuildError::Sphere)?;
                    factors.push(("stokes", fi));
                    Some(Flow::Sphere(Box::new(ConstrainedStokes::new(grid, kern, m, factor).map_err(BuildError::Sphere)?)))
                }
                _ => unreachable!(),
            };
            let suspension = match (suspension_cfg, q0) {
                (Some((params, nu, closure)), Some(q)) => {
                    let kappa = params.d_t * dt;
                    let solver = match (&sphere, &markers) {
                        (None, _) => QSolver::Periodic { solver: HelmholtzSolver::new(grid), kappa },
                        (Some(s), Some(m)) => {
                            let key = cache.as_ref().map(|c| (c, factor_key(&grid, kern, m, Operator::Helmholtz { kappa }, s.tikhonov)));
                            let (factor, fi) = mobility_factor(grid, kern, m, Operator::Helmholtz { kappa }, s.tikhonov, key).map_err(BuildError::Sphere)?;
                            factors.push(("helmholtz", fi));
                            let data = SphereData::new(&grid, s.radius, nu, &m.normals);
                            QSolver::Sphere { solver: Box::new(ConstrainedHelmholtz::new(grid, kern, m, kappa, factor).map_err(BuildError::Sphere)?), data }
                        }
                        _ => unreachable!(),
                    };
                    let mut suspension = Suspension::new(&grid, params, Box::new(closure), solver, q).map_err(BuildError::Engine)?;
                    if let Some(tau) = imposed_tangent {
                        suspension.impose_tangent(tau).map_err(BuildError::Engine)?;
                    }
                    Some(suspension)
                }
                _ => None,
            };
            let fiber = match (fiber_cfg, fiber_x) {
                (Some((params, r_h)), Some(x)) => Some(Fiber::new(grid, kern, params, x, tangent_field, r_h).map_err(BuildError::Engine)?),
                _ => None,
            };
            let tracers = match tracer_x {
                Some(x) => Some(Mover::new(grid, kern, x).map_err(BuildError::Engine)?),
                None => None,
            };
            let stepper = Stepper::new(grid, dt, suspension, flow, fiber, tracers).map_err(BuildError::Engine)?;
            Ok((stepper, factors))
        })?;
        if let Some(r) = radius {
            info.set_item("radius", r)?;
        }
        for (name, fi) in &factors {
            info.set_item(*name, crate::sphere::info_dict(py, fi)?)?;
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

    /// Restore an exact state (checkpoint).
    #[pyo3(signature = (step, time, q=None, fiber=None, tracers=None))]
    fn set_state(&self, step: u64, time: f64, q: Option<&Bound<'_, PyAny>>, fiber: Option<&Bound<'_, PyAny>>, tracers: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let q = q.map(|a| f64_array(a, "q")).transpose()?;
        let f = fiber.map(|a| f64_array(a, "fiber")).transpose()?;
        let t = tracers.map(|a| f64_array(a, "tracers")).transpose()?;
        let mut st = self.inner.lock().unwrap();
        st.set_state(step, time, q.as_ref().map(|a| a.as_slice().unwrap()), f.as_ref().map(|a| a.as_slice().unwrap()), t.as_ref().map(|a| a.as_slice().unwrap()))
            .map_err(crate::errors::to_pyerr)
    }

    /// Per-frame diagnostics: fiber energy parts and stretch of the current state, max |u| of
    /// the last step, closure projections and seconds per phase since the last call (reset).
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
