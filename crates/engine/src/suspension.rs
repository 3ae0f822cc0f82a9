//! The active suspension's state in the step: Q, the closure, the Q solver and the work buffers
//! of the pointwise passes, allocated once when the stepper is composed.

use crate::constraint::ConstraintFlow;
use crate::domain::QSolver;
use crate::{EngineError, SuspensionParams};
use activefiber_grid::{Grid, SYM_COMPONENTS};

/// `out = S_B(Q):A` at every point of 6-component structure-of-arrays fields. A Q outside the
/// feasible set (a negative eigenvalue, trace off 1) is replaced in `q` by its projection, which
/// the contraction used; returns how many points were projected.
pub trait Closure: Send + Sync {
    fn contract(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize;
}

/// The suspension's fields and work buffers (all allocated once).
pub struct Suspension {
    pub params: SuspensionParams,
    pub(crate) closure: Box<dyn Closure>,
    pub(crate) solver: QSolver,
    pub q: Vec<f64>,
    pub(crate) masked: Vec<f64>,
    pub(crate) grad_u: Vec<f64>,
    pub(crate) adv: Vec<f64>,
    pub(crate) a: Vec<f64>,
    pub(crate) sa: Vec<f64>,
    pub(crate) h: Vec<f64>,
    /// The tangent tensor `T` at centres: formed from the fiber each step, or imposed.
    pub(crate) t: Vec<f64>,
    /// `T` is held fixed ([`Suspension::impose_tangent`]) instead of formed from a fiber.
    pub(crate) t_imposed: bool,
    pub(crate) work: Vec<f64>,
    /// The steric tensor `W = Q·Q − S:Q` of the current step (empty when ζ = 0).
    pub(crate) w: Vec<f64>,
    /// The active plus steric stress `σ_a Q − 2 σ_b ζ W` (empty unless σ_b ζ ≠ 0).
    pub(crate) stress: Vec<f64>,
    /// The constraint stress' fixed point (only when σ_b ≠ 0).
    pub(crate) constraint: Option<ConstraintFlow>,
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

    /// Cells whose centre is inside the fluid, or `None` in a periodic box.
    pub fn inside(&self) -> Option<&[bool]> {
        self.solver.inside()
    }
}
