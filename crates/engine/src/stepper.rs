//! The stepper: the scene's components, their buffers, and the order of one step
//! (docs/model.md §2.5):
//!
//! 1. fiber: Q at the segment midpoints, forces `F^n` spread to the faces, tangent field `T^n`;
//! 2. flow: `u^n` from `σ_a ∇·(χ Q^n) + S[F^n]` (periodic or with no slip; with σ_b, ζ the
//!    stresses of [`crate::constraint`], χ-masked alike);
//! 3. fiber and tracers: `X^{n+1} = X^n + Δt S*[u^n](X^n)` (the fiber optionally linearly
//!    implicit in its own elastic force, [`crate::FiberScheme`]);
//! 4. Q: `(I - κΔ) Q^{n+1} (+ B Λ) = H^n` with the closure contracted once per point.
//!
//! In a periodic box the Q solve of step 4 also forms the spectra of the next step's active
//! force `σ_a ∇·Q^{n+1}` from the Q spectra it computes (`docs/performance.md`), so step 2
//! transforms only the fiber force, if any. Those spectra are state: the step after a
//! checkpoint needs them, so [`Stepper::carried_state`] hands them to the checkpoint and
//! [`Stepper::set_state`] takes them back, and a resumed run is bitwise equal to an
//! uninterrupted one. A stepper built from an initial Q forms them from Q directly.
//!
//! With the constraint stress (`σ_b ≠ 0`) the flow depends on u: step 2 is the fixed point of
//! [`crate::constraint`], started from the previous step's u, and the force is formed from Q
//! each step (no spectra are carried). With `ζ ≠ 0` the steric tensor `W` is formed from `Q^n`
//! once per step, before the flow, for the stress and the Q right side. A scene with
//! `σ_b = ζ = 0` runs none of this.

use crate::adaptive::{AdaptiveConfig, Controller, Controls};
use crate::constraint::{steric, ConstraintFlow};
use crate::domain::{Flow, QSolver};
use crate::lagrangian::{Fiber, Mover};
use crate::{q_rhs, EngineError, Phase, PhaseTimers, SuspensionParams};
use activefiber_grid::{operators, Grid, SYM_COMPONENTS};
use rayon::prelude::*;

/// `out = S_B(Q):A` at every point of 6-component structure-of-arrays fields. A Q outside the
/// feasible set (a negative eigenvalue, trace off 1) is replaced in `q` by its projection, which
/// the contraction used; returns how many points were projected.
pub trait Closure: Send + Sync {
    fn contract(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize;
}

/// The suspension's fields and work buffers (all allocated once).
pub struct Suspension {
    pub params: SuspensionParams,
    closure: Box<dyn Closure>,
    solver: QSolver,
    pub q: Vec<f64>,
    masked: Vec<f64>,
    grad_u: Vec<f64>,
    adv: Vec<f64>,
    a: Vec<f64>,
    sa: Vec<f64>,
    h: Vec<f64>,
    /// The tangent tensor `T` at centres: formed from the fiber each step, or imposed.
    t: Vec<f64>,
    /// `T` is held fixed ([`Suspension::impose_tangent`]) instead of formed from a fiber.
    t_imposed: bool,
    work: Vec<f64>,
    /// The steric tensor `W = Q·Q − S:Q` of the current step (empty when ζ = 0).
    w: Vec<f64>,
    /// The active plus steric stress `σ_a Q − 2 σ_b ζ W` (empty unless σ_b ζ ≠ 0).
    stress: Vec<f64>,
    /// The constraint stress' fixed point (only when σ_b ≠ 0).
    constraint: Option<ConstraintFlow>,
}

impl Suspension {
    pub fn new(grid: &Grid, params: SuspensionParams, closure: Box<dyn Closure>, solver: QSolver, q: Vec<f64>) -> Result<Self, EngineError> {
        let size = grid.size();
        if q.len() != 6 * size {
            return Err(EngineError::Length { name: "Q", got: q.len(), expected: 6 * size, what: "6 components of n³ centres" });
        }
        for (name, value) in [("sigma_b", params.sigma_b), ("zeta", params.zeta)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(EngineError::Parameter { name, value: value.to_string(), allowed: "a finite number >= 0" });
            }
        }
        let z6 = || vec![0.0; 6 * size];
        let w = if params.zeta != 0.0 { z6() } else { Vec::new() };
        let stress = if params.sigma_b * params.zeta != 0.0 { z6() } else { Vec::new() };
        let constraint = (params.sigma_b != 0.0).then(|| ConstraintFlow::new(grid, params.sigma_b, solver.inside()));
        Ok(Suspension { params, closure, solver, q, masked: z6(), grad_u: vec![0.0; 9 * size], adv: z6(), a: z6(), sa: z6(), h: z6(), t: z6(), t_imposed: false, work: vec![0.0; 3 * size], w, stress, constraint })
    }

    /// Hold the tangent tensor fixed at the uniform `T = ττ` instead of forming it from a
    /// fiber: with `|τ| = 1` this is the space-filling fiber along τ, frozen, of the linear
    /// stability analysis' base state (`activefiber.stability`); a smaller `|τ|²` is the area
    /// fraction of a lattice of such fibers. Only for a stepper without a fiber.
    pub fn impose_tangent(&mut self, tau: [f64; 3]) -> Result<(), EngineError> {
        if !tau.iter().all(|v| v.is_finite()) {
            return Err(EngineError::Parameter { name: "imposed_tangent", value: format!("{tau:?}"), allowed: "three finite numbers" });
        }
        let size = self.t.len() / 6;
        for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
            self.t[c * size..(c + 1) * size].fill(tau[i] * tau[j]);
        }
        self.t_imposed = true;
        Ok(())
    }
}

/// One scene's time stepper, built from the components the scene uses.
pub struct Stepper {
    grid: Grid,
    dt: f64,
    step: u64,
    time: f64,
    suspension: Option<Suspension>,
    flow: Option<Flow>,
    fiber: Option<Fiber>,
    tracers: Option<Mover>,
    force: Vec<f64>,
    u: Vec<f64>,
    timers: PhaseTimers,
    projected: u64,
    /// The flow solver holds the spectra of `σ_a ∇·Q` for the current Q (formed by the last
    /// periodic Q solve); anything else that changes Q clears this.
    active_force_formed: bool,
    /// Stokes solves of the constraint stress' fixed point since the last take.
    flow_iterations: u64,
    /// The adaptive step's controller (`None`: every step is `dt`).
    adaptive: Option<Controller>,
}

/// What the adaptive step did since the last [`Stepper::take_adaptive`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveReport {
    /// The Δt the next substep will try.
    pub dt: f64,
    /// The smallest Δt of an accepted substep (`inf` when none was taken).
    pub dt_min: f64,
    pub accepted: u64,
    pub rejected: u64,
    /// Substeps accepted at the smallest step although a control exceeded its tolerance.
    pub forced: u64,
}

impl Stepper {
    /// Compose a stepper. `flow` may be `None` only when nothing drives a flow.
    pub fn new(grid: Grid, dt: f64, suspension: Option<Suspension>, flow: Option<Flow>, fiber: Option<Fiber>, tracers: Option<Mover>) -> Result<Self, EngineError> {
        check_dt(dt)?;
        let drives = fiber.is_some() || suspension.as_ref().is_some_and(|s| s.params.drives_flow());
        if drives && flow.is_none() {
            return Err(EngineError::Conflict("a scene with a fiber or an active suspension needs a flow solver"));
        }
        if fiber.is_some() && suspension.as_ref().is_some_and(|s| s.t_imposed) {
            return Err(EngineError::Conflict("an imposed tangent field replaces the fiber's: a scene has one or the other"));
        }
        let size = grid.size();
        let mut st = Stepper { grid, dt, step: 0, time: 0.0, suspension, flow, fiber, tracers, force: vec![0.0; 3 * size], u: vec![0.0; 3 * size], timers: PhaseTimers::default(), projected: 0, active_force_formed: false, flow_iterations: 0, adaptive: None };
        st.form_active_force()?;
        st.refresh()?;
        Ok(st)
    }

    /// Step adaptively from now on ([`crate::adaptive`]): `dt` becomes the largest step Δt_max
    /// of the ladder. The sphere's Q solver must hold one solver per level.
    pub fn use_adaptive(&mut self, cfg: AdaptiveConfig) -> Result<(), EngineError> {
        let ctl = Controller::new(cfg, self.dt)?;
        if let Some(s) = self.suspension.as_mut() {
            let ladder: Vec<f64> = (0..cfg.levels).map(|l| s.params.d_t * cfg.dt(self.dt, l)).collect();
            s.solver.use_ladder(&ladder)?;
        }
        self.adaptive = Some(ctl);
        Ok(())
    }

    /// What the adaptive step did since the last call, and reset; `None` for a fixed step.
    pub fn take_adaptive(&mut self) -> Option<AdaptiveReport> {
        self.adaptive.as_mut().map(|c| {
            let report = AdaptiveReport { dt: c.dt(), dt_min: c.dt_min_used, accepted: c.accepted, rejected: c.rejected, forced: c.forced };
            (c.accepted, c.rejected, c.forced, c.dt_min_used) = (0, 0, 0, f64::INFINITY);
            report
        })
    }

    /// Recompute what diagnostics report about the current state (the fiber's energy).
    pub fn refresh(&mut self) -> Result<(), EngineError> {
        if let Some(f) = self.fiber.as_mut() {
            let q = self.suspension.as_ref().map(|s| s.q.as_slice());
            f.evaluate(q).map_err(|e| self.at_step(e, self.step))?;
        }
        Ok(())
    }

    /// A fiber segment collapsing is the fiber blowing up: report it as such, at `step`; a flow
    /// fixed point that did not converge is reported at `step`.
    fn at_step(&self, e: EngineError, step: u64) -> EngineError {
        match e {
            EngineError::Fiber(f) if f.is_numerical() => EngineError::Blowup { step, time: step as f64 * self.dt, field: "fiber" },
            EngineError::NotConverged { iterations, change, .. } => EngineError::NotConverged { step, iterations, change },
            other => other,
        }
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
    /// The time step; with an adaptive step the largest, Δt_max, of which `step` counts.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    pub fn suspension(&self) -> Option<&Suspension> {
        self.suspension.as_ref()
    }
    pub fn q(&self) -> Option<&[f64]> {
        self.suspension.as_ref().map(|s| s.q.as_slice())
    }
    pub fn fiber(&self) -> Option<&Fiber> {
        self.fiber.as_ref()
    }
    pub fn fiber_points(&self) -> Option<&[f64]> {
        self.fiber.as_ref().map(|f| f.mover.x.as_slice())
    }
    pub fn tracer_points(&self) -> Option<&[f64]> {
        self.tracers.as_ref().map(|t| t.x.as_slice())
    }
    /// Cells whose centre is inside the fluid, or `None` in a periodic box.
    pub fn inside(&self) -> Option<&[bool]> {
        self.suspension.as_ref().and_then(|s| s.solver.inside())
    }
    /// The face velocity of the last step (3 n³).
    pub fn velocity(&self) -> &[f64] {
        &self.u
    }
    /// Closure projections since the last call, and reset.
    pub fn take_projected(&mut self) -> u64 {
        std::mem::take(&mut self.projected)
    }
    /// Stokes solves of the constraint stress' fixed point since the last call, and reset;
    /// `None` in a scene without the constraint stress (σ_b = 0).
    pub fn take_flow_iterations(&mut self) -> Option<u64> {
        let used = self.suspension.as_ref().is_some_and(|s| s.constraint.is_some());
        let n = std::mem::take(&mut self.flow_iterations);
        used.then_some(n)
    }
    pub fn take_timings(&mut self) -> Vec<(&'static str, f64)> {
        self.timers.take()
    }

    /// Whether the step carries the active force spectra from one step to the next (a periodic
    /// box with an active suspension whose stress does not depend on u or on W, i.e. σ_b = 0).
    fn carries_active_force(&self) -> bool {
        matches!(self.flow, Some(Flow::Periodic(_))) && self.suspension.as_ref().is_some_and(|s| s.params.sigma_a != 0.0 && s.params.sigma_b == 0.0 && s.solver.inside().is_none())
    }

    /// Whether the next step starts the constraint stress' fixed point from the last u (so u
    /// is state).
    fn carries_velocity(&self) -> bool {
        self.flow.is_some() && self.suspension.as_ref().is_some_and(|s| s.constraint.is_some())
    }

    /// Length of [`Stepper::carried_state`]: 0 when the scene carries nothing.
    pub fn carried_len(&self) -> usize {
        self.physics_carried_len() + if self.adaptive.is_some() { 2 } else { 0 }
    }

    fn physics_carried_len(&self) -> usize {
        let flow = match (&self.flow, self.carries_active_force()) {
            (Some(Flow::Periodic(s)), true) => 2 * s.force_spectra().iter().map(Vec::len).sum::<usize>(),
            _ if self.carries_velocity() => self.u.len(),
            _ => 0,
        };
        flow + self.fiber.as_ref().map_or(0, Fiber::history_len)
    }

    /// The state the next step needs besides Q, the fiber and the tracers: the active force
    /// spectra, as `(re, im)` pairs of the three components in turn, or with the constraint
    /// stress the last face velocity (the fixed point's start); then the fiber scheme's history
    /// ([`Fiber::history_into`], SBDF2 only); then, with an adaptive step,
    /// the controller's level and calm count. Empty when the scene carries nothing.
    pub fn carried_state(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.carried_len());
        self.physics_carried_into(&mut out);
        if let Some(c) = &self.adaptive {
            out.extend(c.state());
        }
        out
    }

    /// The carried state of the physics (not the controller's) into `out`, replacing its
    /// values (no allocation once `out` has the capacity).
    fn physics_carried_into(&self, out: &mut Vec<f64>) {
        out.clear();
        match (&self.flow, self.carries_active_force()) {
            (Some(Flow::Periodic(s)), true) => out.extend(s.force_spectra().iter().flat_map(|c| c.iter().flat_map(|z| [z.re, z.im]))),
            _ if self.carries_velocity() => out.extend_from_slice(&self.u),
            _ => {}
        }
        if let Some(f) = &self.fiber {
            f.history_into(out);
        }
    }

    /// Restore the physics' carried state from `c` ([`Stepper::physics_carried_into`] of the
    /// same moment), or form it from Q when `None`.
    fn restore_physics_carried(&mut self, c: Option<&[f64]>) -> Result<(), EngineError> {
        let history_len = self.fiber.as_ref().map_or(0, Fiber::history_len);
        let (c, history) = match c.map(|c| c.split_at(c.len().saturating_sub(history_len))) {
            Some((c, h)) => (Some(c), Some(h)),
            None => (None, None),
        };
        if let Some(f) = self.fiber.as_mut() {
            f.set_history(history)?;
        }
        match c {
            Some(c) if !c.is_empty() && self.carries_velocity() => self.u.copy_from_slice(c),
            Some(c) if !c.is_empty() => {
                let Some(Flow::Periodic(stokes)) = self.flow.as_mut() else { unreachable!("carried values exist only with a periodic flow") };
                let mut values = c.chunks_exact(2);
                for comp in stokes.force_spectra_mut() {
                    for (z, v) in comp.iter_mut().zip(&mut values) {
                        *z = activefiber_grid::Complex::new(v[0], v[1]);
                    }
                }
                self.active_force_formed = true;
            }
            _ => self.form_active_force()?,
        }
        Ok(())
    }

    /// Form the active force spectra from the current Q, in a scene that carries them.
    fn form_active_force(&mut self) -> Result<(), EngineError> {
        self.active_force_formed = false;
        if !self.carries_active_force() {
            return Ok(());
        }
        let (Some(s), Some(Flow::Periodic(stokes))) = (self.suspension.as_ref(), self.flow.as_mut()) else { return Ok(()) };
        active_force(&self.grid, &s.q, s.params.sigma_a, &mut self.force);
        stokes.transform_force(&self.force)?;
        self.active_force_formed = true;
        Ok(())
    }

    /// Restore an exact state (from a checkpoint): arrays must match the scene's sizes.
    /// `carried` is [`Stepper::carried_state`] of the same moment; without it (a checkpoint of
    /// an older version) the carried state is formed from Q, equal to round-off.
    pub fn set_state(&mut self, step: u64, time: f64, q: Option<&[f64]>, fiber: Option<&[f64]>, tracers: Option<&[f64]>, carried: Option<&[f64]>) -> Result<(), EngineError> {
        fn copy(name: &'static str, dst: &mut [f64], src: &[f64]) -> Result<(), EngineError> {
            if dst.len() != src.len() {
                return Err(EngineError::Length { name, got: src.len(), expected: dst.len(), what: "the size of this scene's state" });
            }
            dst.copy_from_slice(src);
            Ok(())
        }
        if let (Some(s), Some(q)) = (self.suspension.as_mut(), q) {
            copy("Q", &mut s.q, q)?;
        }
        if let (Some(f), Some(x)) = (self.fiber.as_mut(), fiber) {
            copy("fiber", &mut f.mover.x, x)?;
        }
        if let (Some(t), Some(x)) = (self.tracers.as_mut(), tracers) {
            copy("tracers", &mut t.x, x)?;
        }
        self.step = step;
        self.time = time;
        let expected = self.carried_len();
        let physics = match carried {
            Some(c) if c.len() != expected => {
                return Err(EngineError::Length { name: "carried", got: c.len(), expected, what: "the carried state of this scene (active force spectra or velocity, the fiber scheme's history, then the adaptive step's level)" });
            }
            Some(c) => {
                let (physics, control) = c.split_at(self.physics_carried_len());
                if let Some(ctl) = self.adaptive.as_mut() {
                    ctl.set_state(control)?;
                }
                Some(physics)
            }
            None => {
                if let Some(ctl) = self.adaptive.as_mut() {
                    (ctl.level, ctl.calm) = (0, 0);
                }
                None
            }
        };
        self.restore_physics_carried(physics)?;
        self.refresh()
    }

    /// Advance `steps` steps (of Δt_max with an adaptive step); stops at the first non-finite
    /// field, naming it.
    pub fn run(&mut self, steps: u64) -> Result<(), EngineError> {
        for _ in 0..steps {
            let next = self.step + 1;
            match self.adaptive.take() {
                None => self.advance(self.dt).map_err(|e| self.at_step(e, next))?,
                Some(mut ctl) => {
                    let done = self.advance_adaptive(&mut ctl);
                    self.adaptive = Some(ctl);
                    done.map_err(|e| self.at_step(e, next))?;
                }
            }
            self.step = next;
            self.time = next as f64 * self.dt;
        }
        Ok(())
    }

    /// One step of Δt_max as substeps of the ladder, each accepted or undone and retried one
    /// level down ([`crate::adaptive`]).
    fn advance_adaptive(&mut self, ctl: &mut Controller) -> Result<(), EngineError> {
        let (total, tick_dt) = (ctl.cfg.ticks(0), ctl.cfg.dt(self.dt, ctl.cfg.levels - 1));
        let t0 = self.time;
        let mut tick = 0;
        while tick < total {
            let dt = ctl.dt();
            if let Some(s) = self.suspension.as_mut() {
                s.solver.set_level(ctl.level);
            }
            self.snapshot(ctl);
            let trial = self.advance(dt);
            let controls = match &trial {
                Ok(()) => self.controls(ctl, dt)?,
                Err(e) if e.is_numerical() => Controls { cfl: f64::INFINITY, dstretch: f64::INFINITY },
                Err(_) => return trial,
            };
            let accept = controls.ratio(&ctl.cfg) <= 1.0 || !ctl.can_reject();
            if accept {
                // at the smallest step a failed control is accepted (and counted), a failed
                // step is not: the run stops at its non-finite field
                trial?;
                tick += ctl.cfg.ticks(ctl.level);
                self.time = t0 + tick as f64 * tick_dt;
                ctl.accept(&controls, tick);
                continue;
            }
            ctl.reject();
            self.restore(ctl)?;
        }
        Ok(())
    }

    /// Copy the state a substep changes into the controller's buffers.
    fn snapshot(&self, ctl: &mut Controller) {
        if let Some(s) = &self.suspension {
            ctl.q.resize(s.q.len(), 0.0);
            parallel_copy(&mut ctl.q, &s.q);
        }
        if let Some(f) = &self.fiber {
            ctl.x.clone_from(&f.mover.x);
        }
        if let Some(t) = &self.tracers {
            ctl.tracers.clone_from(&t.x);
        }
        self.physics_carried_into(&mut ctl.carried);
    }

    /// Undo a substep: the state of the last [`Stepper::snapshot`].
    fn restore(&mut self, ctl: &Controller) -> Result<(), EngineError> {
        if let Some(s) = self.suspension.as_mut() {
            parallel_copy(&mut s.q, &ctl.q);
        }
        if let Some(f) = self.fiber.as_mut() {
            f.mover.x.copy_from_slice(&ctl.x);
        }
        if let Some(t) = self.tracers.as_mut() {
            t.x.copy_from_slice(&ctl.tracers);
        }
        self.restore_physics_carried(Some(&ctl.carried))
    }

    /// The adaptive controls of the substep of `dt` just taken from the snapshot's state.
    fn controls(&self, ctl: &Controller, dt: f64) -> Result<Controls, EngineError> {
        let mut c = Controls::default();
        if self.suspension.is_some() {
            let umax = self.u.par_chunks(1 << 14).map(|c| c.iter().fold(0.0f64, |a, v| a.max(v.abs()))).reduce(|| 0.0, f64::max);
            c.cfl = umax * dt / self.grid.h();
        }
        if let Some(f) = &self.fiber {
            c.dstretch = f.chains().max_stretch_change(&ctl.x, &f.mover.x, f.params.ds)?;
        }
        Ok(c)
    }

    /// One step of `dt` from the current state; `step` and `time` are the caller's to update.
    fn advance(&mut self, dt: f64) -> Result<(), EngineError> {
        let grid = self.grid;
        let carries = self.carries_active_force();
        let timers = &mut self.timers;
        let beta = self.suspension.as_ref().map_or(0.0, |s| s.params.beta);
        // 0. The steric tensor of Q^n, for the stress and the Q step.
        if let Some(s) = self.suspension.as_mut().filter(|s| s.params.zeta != 0.0) {
            let Suspension { closure, q, a, w, .. } = s;
            self.projected += timers.time(Phase::Closure, || steric(&**closure, q, a, w)) as u64;
        }
        // 1-2. Forces and the flow.
        let formed = std::mem::take(&mut self.active_force_formed);
        if let Some(flow) = self.flow.as_mut() {
            match self.suspension.as_mut() {
                _ if formed => {
                    if self.fiber.is_some() {
                        self.force.fill(0.0);
                    }
                }
                Some(s) if s.params.drives_flow() => timers.time(Phase::Pointwise, || {
                    let mut src: &[f64] = &s.q;
                    if !s.stress.is_empty() {
                        active_plus_steric(&s.q, &s.w, &s.params, &mut s.stress);
                        src = &s.stress;
                    }
                    // the sphere's exterior is inert: the stress acts inside only (§2.7)
                    if let Some(inside) = s.solver.inside() {
                        mask(src, inside, &mut s.masked);
                        src = &s.masked;
                    }
                    let sigma = if s.stress.is_empty() { s.params.sigma_a } else { 1.0 };
                    active_force(&grid, src, sigma, &mut self.force);
                }),
                _ => self.force.fill(0.0),
            }
            if let Some(fiber) = self.fiber.as_mut() {
                let q = self.suspension.as_ref().map(|s| s.q.as_slice());
                timers.time(Phase::Fiber, || fiber.forces(q, &mut self.force))?;
                if let Some(s) = self.suspension.as_mut().filter(|_| beta != 0.0) {
                    timers.time(Phase::Spreading, || fiber.tangent_tensor(&mut s.t, &mut s.work))?;
                }
            }
            let phase = if matches!(flow, Flow::Sphere(_)) { Phase::Constrained } else { Phase::Transforms };
            let (force, u) = (&self.force, &mut self.u);
            let constraint = match self.suspension.as_mut() {
                Some(Suspension { constraint: Some(c), closure, q, solver, .. }) => Some((c, &**closure, q, solver.inside())),
                _ => None,
            };
            if let Some((c, closure, q, inside)) = constraint {
                let fp = timers.time(phase, || c.solve(&grid, closure, q, inside, flow, force, u))?;
                self.flow_iterations += fp.iterations as u64;
                self.projected += fp.projected as u64;
            } else if formed {
                let extra = self.fiber.is_some().then_some(force.as_slice());
                timers.time(phase, || flow.solve_from_spectra(extra, u))?;
            } else {
                timers.time(phase, || flow.solve(force, u))?;
            }
        }
        // 3. Lagrangian points move with the current velocity.
        if let Some(fiber) = self.fiber.as_mut() {
            timers.time(Phase::Spreading, || fiber.advance(&self.u, dt))?;
        }
        if let Some(tr) = self.tracers.as_mut() {
            timers.time(Phase::Spreading, || tr.locate().and_then(|_| tr.advance(&self.u, dt)))?;
        }
        // 4. The suspension.
        if let Some(s) = self.suspension.as_mut() {
            let u = &self.u;
            let with_t = beta != 0.0 && (self.fiber.is_some() || s.t_imposed);
            timers.time(Phase::Pointwise, || {
                operators::velocity_gradient(&grid, u, &mut s.grad_u);
                operators::advection(&grid, u, &s.q, &mut s.adv);
                strain_plus_alignment(&s.grad_u, if with_t { Some((beta, &s.t)) } else { None }, &mut s.a);
            });
            let projected = timers.time(Phase::Closure, || s.closure.contract(&mut s.q, &s.a, &mut s.sa));
            self.projected += projected as u64;
            timers.time(Phase::Pointwise, || {
                let w = (s.params.zeta != 0.0).then_some(s.w.as_slice());
                q_rhs(&s.params, dt, &s.q, &s.grad_u, &s.adv, &s.sa, if with_t { Some(&s.t) } else { None }, w, &mut s.h);
                s.solver.prepare_rhs(&mut s.h);
            });
            let phase = if s.solver.inside().is_some() { Phase::Constrained } else { Phase::Transforms };
            let Suspension { solver, h, q, params, .. } = s;
            let flow = self.flow.as_mut().filter(|_| carries);
            self.active_force_formed = timers.time(phase, || solver.solve_forming_active_force(h, q, flow, params.sigma_a))?;
        }
        let (step, time) = (self.step + 1, self.time + dt);
        if let Some(s) = &self.suspension {
            if !all_finite(&s.q) {
                return Err(EngineError::Blowup { step, time, field: "Q" });
            }
        }
        if !all_finite(&self.u) {
            return Err(EngineError::Blowup { step, time, field: "u" });
        }
        if let Some(f) = &self.fiber {
            // a fiber blowing up can stay finite while it leaves every scale of the scene (seen
            // at 1e18: the kernel then puts all points in one cell and the run goes on rigidly)
            let far = FAR_BOXES * self.grid.length();
            if !f.mover.x.par_chunks(1 << 14).all(|c| c.iter().all(|x| x.abs() < far)) {
                return Err(EngineError::Blowup { step, time, field: "fiber" });
            }
        }
        Ok(())
    }
}

/// A fiber point this many box sides from the centre has blown up (no flow of a stable scene
/// carries it there; far below where the kernel loses its sub-cell position, 2⁵² cells).
const FAR_BOXES: f64 = 1e6;

/// `dst = src` in chunks over the threads (Q is 6 n³ values: 12.6 MB at n = 64).
fn parallel_copy(dst: &mut [f64], src: &[f64]) {
    dst.par_chunks_mut(1 << 15).zip(src.par_chunks(1 << 15)).for_each(|(d, s)| d.copy_from_slice(s));
}

/// The time step must be positive and finite.
pub(crate) fn check_dt(dt: f64) -> Result<(), EngineError> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(EngineError::Parameter { name: "dt", value: dt.to_string(), allowed: "a positive finite time step" })
    }
}

/// The active force `σ_a ∇·Q` on the faces, in real space.
fn active_force(grid: &Grid, q: &[f64], sigma_a: f64, force: &mut [f64]) {
    operators::tensor_divergence(grid, q, force);
    force.par_iter_mut().for_each(|v| *v *= sigma_a);
}

/// `σ_a Q − 2 σ_b ζ W`, the stress whose divergence is formed once per step.
fn active_plus_steric(q: &[f64], w: &[f64], p: &SuspensionParams, out: &mut [f64]) {
    let c = -2.0 * p.sigma_b * p.zeta;
    out.par_iter_mut().zip(q.par_iter().zip(w)).for_each(|(o, (qv, wv))| *o = p.sigma_a * qv + c * wv);
}

/// `χ Q`: Q inside the fluid region, zero outside.
pub(crate) fn mask(q: &[f64], inside: &[bool], out: &mut [f64]) {
    let size = inside.len();
    out.par_chunks_mut(size).zip(q.par_chunks(size)).for_each(|(o, qc)| {
        for p in 0..size {
            o[p] = if inside[p] { qc[p] } else { 0.0 };
        }
    });
}

/// `A = E + β T` with `E = (G + Gᵀ)/2` from the 9-component velocity gradient.
fn strain_plus_alignment(g: &[f64], t: Option<(f64, &[f64])>, a: &mut [f64]) {
    crate::constraint::strain(g, a);
    if let Some((beta, t)) = t {
        a.par_iter_mut().zip(t).for_each(|(v, tv)| *v += beta * tv);
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.par_chunks(1 << 14).all(|c| c.iter().all(|x| x.is_finite()))
}
