//! The stepper: state, buffers and the order of operations of one step.

use crate::{q_rhs, EngineError, Phase, PhaseTimers, SuspensionParams};
use activefiber_grid::{operators, Grid, HelmholtzSolver, StokesSolver, SYM_COMPONENTS};
use rayon::prelude::*;

/// `out = S_B(Q):A` at every point of 6-component structure-of-arrays fields; returns how many
/// points had an infeasible Q that was projected to the feasible set.
pub trait Closure: Send + Sync {
    fn contract(&self, q: &[f64], a: &[f64], out: &mut [f64]) -> usize;
}

/// The flow solve `u = L⁻¹ f` (periodic, or constrained by no slip on the sphere).
pub trait FlowSolve: Send {
    fn solve(&mut self, f: &[f64], u: &mut [f64]) -> Result<(), EngineError>;
}

/// The implicit Q solve `(I - κΔ) Q = H` for the 6 components (periodic, or with anchoring).
pub trait QSolve: Send {
    fn solve(&mut self, h: &[f64], q: &mut [f64]) -> Result<(), EngineError>;
}

impl FlowSolve for StokesSolver {
    fn solve(&mut self, f: &[f64], u: &mut [f64]) -> Result<(), EngineError> {
        StokesSolver::solve(self, f, u, None).map_err(|e| EngineError::Invalid(e.to_string()))
    }
}

/// The periodic Q solve: one screened Poisson solve per component.
pub struct PeriodicQSolve {
    pub solver: HelmholtzSolver,
    pub kappa: f64,
}

impl QSolve for PeriodicQSolve {
    fn solve(&mut self, h: &[f64], q: &mut [f64]) -> Result<(), EngineError> {
        self.solver.solve(h, self.kappa, q).map_err(|e| EngineError::Invalid(e.to_string()))
    }
}

/// The suspension's fields and work buffers (all allocated once).
struct Suspension {
    params: SuspensionParams,
    closure: Box<dyn Closure>,
    solve: Box<dyn QSolve>,
    q: Vec<f64>,
    grad_u: Vec<f64>,
    adv: Vec<f64>,
    a: Vec<f64>,
    sa: Vec<f64>,
    h: Vec<f64>,
}

/// One scene's time stepper.
pub struct Stepper {
    grid: Grid,
    dt: f64,
    step: u64,
    time: f64,
    suspension: Option<Suspension>,
    flow: Option<Box<dyn FlowSolve>>,
    force: Vec<f64>,
    u: Vec<f64>,
    timers: PhaseTimers,
    projected: u64,
}

impl Stepper {
    /// A stepper for the active suspension alone in a periodic box.
    pub fn periodic_suspension(grid: Grid, dt: f64, params: SuspensionParams, closure: Box<dyn Closure>, q0: Vec<f64>) -> Result<Self, EngineError> {
        let flow: Option<Box<dyn FlowSolve>> = if params.sigma_a != 0.0 { Some(Box::new(StokesSolver::new(grid))) } else { None };
        let solve = Box::new(PeriodicQSolve { solver: HelmholtzSolver::new(grid), kappa: params.d_t * dt });
        Self::new(grid, dt, Some((params, closure, solve as Box<dyn QSolve>, q0)), flow)
    }

    /// Compose a stepper from its parts; `suspension` is `(params, closure, Q solve, Q⁰)`.
    pub fn new(grid: Grid, dt: f64, suspension: Option<(SuspensionParams, Box<dyn Closure>, Box<dyn QSolve>, Vec<f64>)>, flow: Option<Box<dyn FlowSolve>>) -> Result<Self, EngineError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(EngineError::Invalid(format!("dt = {dt} is not allowed: the time step must be positive")));
        }
        let size = grid.size();
        let suspension = match suspension {
            Some((params, closure, solve, q)) => {
                if q.len() != 6 * size {
                    return Err(EngineError::Invalid(format!("Q: {} values given, expected 6 n³ = {}", q.len(), 6 * size)));
                }
                Some(Suspension {
                    params,
                    closure,
                    solve,
                    q,
                    grad_u: vec![0.0; 9 * size],
                    adv: vec![0.0; 6 * size],
                    a: vec![0.0; 6 * size],
                    sa: vec![0.0; 6 * size],
                    h: vec![0.0; 6 * size],
                })
            }
            None => None,
        };
        Ok(Stepper { grid, dt, step: 0, time: 0.0, suspension, force: vec![0.0; 3 * size], u: vec![0.0; 3 * size], flow, timers: PhaseTimers::default(), projected: 0 })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn step_index(&self) -> u64 {
        self.step
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// The suspension's Q (6 n³), if the scene has one.
    pub fn q(&self) -> Option<&[f64]> {
        self.suspension.as_ref().map(|s| s.q.as_slice())
    }
    /// The face velocity of the last step (3 n³).
    pub fn velocity(&self) -> &[f64] {
        &self.u
    }
    /// Closure projections since the last call, and reset.
    pub fn take_projected(&mut self) -> u64 {
        std::mem::take(&mut self.projected)
    }
    pub fn take_timings(&mut self) -> Vec<(&'static str, f64)> {
        self.timers.take()
    }

    /// Restore an exact state (from a checkpoint).
    pub fn set_state(&mut self, step: u64, time: f64, q: Option<&[f64]>) -> Result<(), EngineError> {
        if let (Some(s), Some(q)) = (self.suspension.as_mut(), q) {
            if q.len() != s.q.len() {
                return Err(EngineError::Invalid(format!("Q: {} values given, expected {}", q.len(), s.q.len())));
            }
            s.q.copy_from_slice(q);
        }
        self.step = step;
        self.time = time;
        Ok(())
    }

    /// Advance `steps` steps; stops at the first non-finite field with the state of that step.
    pub fn run(&mut self, steps: u64) -> Result<(), EngineError> {
        for _ in 0..steps {
            self.advance()?;
        }
        Ok(())
    }

    fn advance(&mut self) -> Result<(), EngineError> {
        let grid = self.grid;
        let timers = &mut self.timers;
        // 1-2. Forces and the flow.
        if let Some(flow) = self.flow.as_mut() {
            match self.suspension.as_ref() {
                Some(s) if s.params.sigma_a != 0.0 => {
                    timers.time(Phase::Pointwise, || {
                        operators::tensor_divergence(&grid, &s.q, &mut self.force);
                        let sa = s.params.sigma_a;
                        self.force.par_iter_mut().for_each(|v| *v *= sa);
                    });
                }
                _ => self.force.fill(0.0),
            }
            let (force, u) = (&self.force, &mut self.u);
            timers.time(Phase::Transforms, || flow.solve(force, u))?;
        }
        // 4. The suspension.
        if let Some(s) = self.suspension.as_mut() {
            let u = &self.u;
            timers.time(Phase::Pointwise, || {
                operators::velocity_gradient(&grid, u, &mut s.grad_u);
                operators::advection(&grid, u, &s.q, &mut s.adv);
                strain_rate(&s.grad_u, &mut s.a);
            });
            let projected = timers.time(Phase::Closure, || s.closure.contract(&s.q, &s.a, &mut s.sa));
            self.projected += projected as u64;
            timers.time(Phase::Pointwise, || q_rhs(&s.params, self.dt, &s.q, &s.grad_u, &s.adv, &s.sa, None, &mut s.h));
            timers.time(Phase::Transforms, || s.solve.solve(&s.h, &mut s.q))?;
        }
        self.step += 1;
        self.time = self.step as f64 * self.dt;
        if let Some(s) = &self.suspension {
            if !all_finite(&s.q) {
                return Err(EngineError::Blowup { step: self.step, time: self.time, field: "Q" });
            }
        }
        if !all_finite(&self.u) {
            return Err(EngineError::Blowup { step: self.step, time: self.time, field: "u" });
        }
        Ok(())
    }
}

/// `E = (G + Gᵀ)/2` in the 6-component layout from the 9-component velocity gradient.
fn strain_rate(g: &[f64], e: &mut [f64]) {
    let size = g.len() / 9;
    e.par_chunks_mut(size).enumerate().for_each(|(c, ec)| {
        let (i, j) = SYM_COMPONENTS[c];
        let (gij, gji) = (&g[(3 * i + j) * size..][..size], &g[(3 * j + i) * size..][..size]);
        for p in 0..size {
            ec[p] = 0.5 * (gij[p] + gji[p]);
        }
    });
}

fn all_finite(v: &[f64]) -> bool {
    v.par_chunks(1 << 14).all(|c| c.iter().all(|x| x.is_finite()))
}
