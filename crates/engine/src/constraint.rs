//! The particle stresses of the full Doi-type model (docs/model.md §1.3, §2.5): the constraint
//! stress `σ_b S_B(Q):E` and the steric (Maier–Saupe) tensor `W = Q·Q − S_B(Q):Q` that enters
//! both the Q equation (`4ζ W`) and the stress (`−2 σ_b ζ W`).
//!
//! The constraint stress depends on the velocity being solved for, so the flow is a fixed point
//! `u = L⁻¹[f + ∇·(σ_b S_B(Q):E(u))]` with `L` the Stokes operator. Its isotropic part
//! `S_iso:E = 2E/15` is a viscosity `σ_b/15`; the iteration is relaxed by `ω = 1/(1 + σ_b/15)`
//! so that this part does not slow it down (at `Q = I/3` the plain iteration contracts by
//! `σ_b/15` per solve, the relaxed one by `σ_b sin²(kh/2)/(15 + σ_b)`), and stops at a relative
//! change `|u_m − u_{m−1}| / |u_m| ≤ 1e-8` in at most 10 solves, as the authors' bulk solver.
//!
//! In the sphere `L` is the constrained (no-slip) solve, and the stresses act inside only, as the
//! active stress (`χ S_B(Q):E`, `χ W`; docs/model.md §2.7): the exterior stays inert. The relaxed
//! update keeps `u = 0` at the markers, being a combination of velocities that satisfy it. There
//! the added viscosity is `σ_b χ/15`, so the iteration's eigenvalues at isotropy are
//! `1 − ω(1 + λ σ_b/15)` with λ ∈ [0, 1] the share of a mode's dissipation inside the ball (0 for
//! the exterior flow, which `1/(1 + σ_b/15)` leaves to decay by only `1 − ω`): the relaxation that
//! minimizes the largest of them over λ ∈ [0, 1] is `ω = 2/(2 + σ_b/15)`, factor
//! `σ_b/(30 + σ_b)`, where `1/(1 + σ_b/15)` leaves the exterior flow a factor `σ_b/(15 + σ_b)`.

use crate::domain::Flow;
use crate::qrhs::sym_index;
use crate::{Closure, EngineError};
use activefiber_grid::{operators, Grid, SYM_COMPONENTS};
use rayon::prelude::*;

/// Relative change of u at which the fixed point is converged.
pub const FLOW_TOLERANCE: f64 = 1e-8;
/// Most Stokes solves of one step's fixed point.
pub const MAX_FLOW_ITERATIONS: usize = 10;

/// `W = Q·Q − S_B(Q):Q` at every centre (6-component structure of arrays). `a` is a work
/// buffer for the copy of Q the closure contracts with (it may project `q`, and then the
/// contraction is repeated with the projected Q). Returns the points projected.
pub fn steric(closure: &dyn Closure, q: &mut [f64], a: &mut [f64], w: &mut [f64]) -> usize {
    a.copy_from_slice(q);
    let projected = closure.contract(q, a, w);
    if projected > 0 {
        a.copy_from_slice(q);
        closure.contract(q, a, w);
    }
    let size = q.len() / 6;
    let q: &[f64] = q;
    w.par_chunks_mut(size).enumerate().for_each(|(c, wc)| {
        let (i, j) = SYM_COMPONENTS[c];
        let qik: [&[f64]; 3] = std::array::from_fn(|k| &q[sym_index(i, k) * size..][..size]);
        let qkj: [&[f64]; 3] = std::array::from_fn(|k| &q[sym_index(k, j) * size..][..size]);
        for p in 0..size {
            wc[p] = qik[0][p] * qkj[0][p] + qik[1][p] * qkj[1][p] + qik[2][p] * qkj[2][p] - wc[p];
        }
    });
    projected
}

/// The fixed point's work buffers (allocated only in a scene with `σ_b ≠ 0`).
pub struct ConstraintFlow {
    sigma_b: f64,
    grad_u: Vec<f64>,
    e: Vec<f64>,
    se: Vec<f64>,
    rhs: Vec<f64>,
    next: Vec<f64>,
    /// The last increment of u.
    delta: Vec<f64>,
    /// The relaxation ω.
    omega: f64,
}

/// What one step's fixed point did.
pub struct FixedPoint {
    pub iterations: usize,
    pub projected: usize,
}

impl ConstraintFlow {
    /// `inside`: χ at the centres (`None`: the periodic box, χ = 1).
    pub fn new(grid: &Grid, sigma_b: f64, inside: Option<&[bool]>) -> Self {
        let size = grid.size();
        let z3 = || vec![0.0; 3 * size];
        let s = sigma_b / 15.0;
        let omega = if inside.is_some() { 2.0 / (2.0 + s) } else { 1.0 / (1.0 + s) };
        ConstraintFlow { sigma_b, grad_u: vec![0.0; 9 * size], e: vec![0.0; 6 * size], se: vec![0.0; 6 * size], rhs: z3(), next: z3(), delta: z3(), omega }
    }

    /// Solve `−Δu + ∇p = f + ∇·(σ_b χ S_B(Q):E(u))` starting from the `u` given (the previous
    /// step's); `inside` is χ at the centres (`None`: 1 everywhere, the periodic box). Fails
    /// with [`EngineError::NotConverged`] (at step 0: the caller names the step).
    ///
    /// The map is affine in u (Q is fixed during the step), so after the first update
    /// `δ_1 = ω (L⁻¹[f + G u_0] − u_0)` (with `G v = ∇·(σ_b χ S_B(Q):E(v))`) the increments obey
    /// `δ_m = ω L⁻¹ G δ_{m−1} + (1 − ω) δ_{m−1}`, and that is what is iterated: `f` is solved
    /// once. Re-solving `f + G u` every time would carry the round-off of `f` into every
    /// increment, and where `f` is large against the flow it drives (the sphere's `∇·(χ Q)`,
    /// whose jump at the wall the pressure absorbs) that noise alone is a relative change far
    /// above the tolerance: a quiescent isotropic sphere never converged.
    pub fn solve(&mut self, grid: &Grid, closure: &dyn Closure, q: &mut [f64], inside: Option<&[bool]>, flow: &mut Flow, f: &[f64], u: &mut [f64]) -> Result<FixedPoint, EngineError> {
        let (sigma_b, omega) = (self.sigma_b, self.omega);
        let mut projected = 0;
        let mut change = f64::INFINITY;
        for m in 1..=MAX_FLOW_ITERATIONS {
            let first = m == 1;
            operators::velocity_gradient(grid, if first { u } else { &self.delta }, &mut self.grad_u);
            strain(&self.grad_u, &mut self.e);
            projected += closure.contract(q, &self.e, &mut self.se);
            if let Some(inside) = inside {
                zero_outside(&mut self.se, inside);
            }
            operators::tensor_divergence(grid, &self.se, &mut self.rhs);
            if first {
                self.rhs.par_iter_mut().zip(f).for_each(|(r, fv)| *r = fv + sigma_b * *r);
            } else {
                self.rhs.par_iter_mut().for_each(|r| *r *= sigma_b);
            }
            flow.solve(&self.rhs, &mut self.next)?;
            // first: δ = ω (next − u); then δ = ω next + (1 − ω) δ
            let (diff, norm) = self
                .delta
                .par_iter_mut()
                .zip(self.next.par_iter())
                .zip(u.par_iter_mut())
                .map(|((d, &nv), uv)| {
                    *d = if first { omega * (nv - *uv) } else { omega * nv + (1.0 - omega) * *d };
                    *uv += *d;
                    (*d * *d, *uv * *uv)
                })
                .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
            change = if norm > 0.0 { (diff / norm).sqrt() } else { 0.0 };
            if change <= FLOW_TOLERANCE {
                return Ok(FixedPoint { iterations: m, projected });
            }
        }
        Err(EngineError::NotConverged { step: 0, iterations: MAX_FLOW_ITERATIONS, change })
    }
}

/// `E = (G + Gᵀ)/2` from the 9-component velocity gradient.
pub(crate) fn strain(g: &[f64], e: &mut [f64]) {
    let size = g.len() / 9;
    e.par_chunks_mut(size).enumerate().for_each(|(c, ec)| {
        let (i, j) = SYM_COMPONENTS[c];
        let (gij, gji) = (&g[(3 * i + j) * size..][..size], &g[(3 * j + i) * size..][..size]);
        for p in 0..size {
            ec[p] = 0.5 * (gij[p] + gji[p]);
        }
    });
}

/// Zero a centre field (any number of components) outside the fluid region.
fn zero_outside(field: &mut [f64], inside: &[bool]) {
    field.par_chunks_mut(inside.len()).for_each(|c| {
        for (v, &fluid) in c.iter_mut().zip(inside) {
            if !fluid {
                *v = 0.0;
            }
        }
    });
}
