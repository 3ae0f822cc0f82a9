//! One step of Δt from the current state (docs/model.md §2.5):
//!
//! 1. fiber: Q at the segment midpoints, forces `F^n` spread to the faces, tangent field `T^n`;
//! 2. flow: `u^n` from `σ_a ∇·(χ Q^n) + S[F^n]` (periodic or with no slip; with σ_b, ζ the
//!    stresses of [`crate::constraint`], χ-masked alike), by the stepper's [`ForcePath`];
//! 3. fiber and tracers: `X^{n+1} = X^n + Δt S*[u^n](X^n)` (the fiber optionally linearly
//!    implicit in its own elastic force, [`crate::FiberScheme`]);
//! 4. Q: `(I - κΔ) Q^{n+1} (+ B Λ) = H^n` with the closure contracted once per point.

use super::{ForcePath, Stepper};
use crate::constraint::steric;
use crate::domain::Flow;
use crate::{q_rhs, EngineError, Phase, Suspension, SuspensionParams};
use activefiber_grid::{operators, Grid};
use rayon::prelude::*;

impl Stepper {
    /// One step of `dt` from the current state; `step` and `time` are the caller's to update.
    pub(super) fn advance(&mut self, dt: f64) -> Result<(), EngineError> {
        let grid = self.grid;
        let path = self.force_path;
        let timers = &mut self.timers;
        let beta = self.suspension.as_ref().map_or(0.0, |s| s.params.beta);
        // 0. The steric tensor of Q^n, for the stress and the Q step.
        if let Some(s) = self.suspension.as_mut().filter(|s| s.params.zeta != 0.0) {
            let Suspension { closure, q, a, w, .. } = s;
            self.projected += timers.time(Phase::Closure, || steric(&**closure, q, a, w)) as u64;
        }
        // 1-2. Forces and the flow.
        if let Some(flow) = self.flow.as_mut() {
            match self.suspension.as_mut() {
                // the active force is in the flow solver's spectra already
                _ if path == ForcePath::CarriedSpectra => {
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
            match (path, self.suspension.as_mut()) {
                (ForcePath::FixedPoint, Some(Suspension { constraint: Some(c), closure, q, solver, .. })) => {
                    let fp = timers.time(phase, || c.solve(&grid, &**closure, q, solver.inside(), flow, force, u))?;
                    self.flow_iterations += fp.iterations as u64;
                    self.projected += fp.projected as u64;
                }
                (ForcePath::CarriedSpectra, _) => {
                    let extra = self.fiber.is_some().then_some(force.as_slice());
                    timers.time(phase, || flow.solve_from_spectra(extra, u))?;
                }
                _ => timers.time(phase, || flow.solve(force, u))?,
            }
        }
        // 3. Lagrangian points move with the current velocity.
        if let Some(fiber) = self.fiber.as_mut() {
            timers.time(Phase::Spreading, || fiber.advance(&self.u, dt))?;
        }
        if let Some(tr) = self.tracers.as_mut() {
            timers.time(Phase::Spreading, || tr.locate().and_then(|_| tr.advance(&self.u, dt)))?;
        }
        // 4. The suspension (in a CarriedSpectra scene the Q solve also forms the next step's
        // active force spectra).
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
            let flow = self.flow.as_mut().filter(|_| path == ForcePath::CarriedSpectra);
            timers.time(phase, || solver.solve_forming_active_force(h, q, flow, params.sigma_a))?;
        }
        self.check_finite(dt)
    }

    /// The step's blow-up detection: a non-finite Q or u, or a fiber point far outside the box.
    fn check_finite(&self, dt: f64) -> Result<(), EngineError> {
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

/// The active force `σ_a ∇·Q` on the faces, in real space.
pub(super) fn active_force(grid: &Grid, q: &[f64], sigma_a: f64, force: &mut [f64]) {
    operators::tensor_divergence(grid, q, force);
    force.par_iter_mut().for_each(|v| *v *= sigma_a);
}

/// `σ_a Q − 2 σ_b ζ W`, the stress whose divergence is formed once per step.
fn active_plus_steric(q: &[f64], w: &[f64], p: &SuspensionParams, out: &mut [f64]) {
    let c = -2.0 * p.sigma_b * p.zeta;
    out.par_iter_mut().zip(q.par_iter().zip(w)).for_each(|(o, (qv, wv))| *o = p.sigma_a * qv + c * wv);
}

/// `χ Q`: Q inside the fluid region, zero outside.
fn mask(q: &[f64], inside: &[bool], out: &mut [f64]) {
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
