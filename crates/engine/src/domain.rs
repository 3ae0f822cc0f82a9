//! Where the fluid lives: the periodic box, or the sphere with no slip and anchored Q.
//!
//! The sphere's exterior is kept inert (docs/model.md §2.7): no active stress outside (the active
//! stress is computed from `χ Q` with χ the indicator of the ball), and the explicit Q right
//! side outside is replaced by the boundary value extended radially, `Q_b(x/|x|)`, so Q outside
//! relaxes to the anchoring and the field is continuous across the wall.

use crate::EngineError;
use activefiber_grid::{Grid, HelmholtzSolver, NodeKind, StokesSolver, SYM_COMPONENTS};
use activefiber_sphere::{ConstrainedHelmholtz, ConstrainedStokes};
use rayon::prelude::*;

/// `Q_b = ν nn + ((1 - ν)/2)(I - nn)` (docs/model.md, correction 1: trace 1) in the 6-component order.
pub fn anchoring(nu: f64, n: [f64; 3]) -> [f64; 6] {
    std::array::from_fn(|c| {
        let (i, j) = SYM_COMPONENTS[c];
        let nn = n[i] * n[j];
        let delta = if i == j { 1.0 } else { 0.0 };
        nu * nn + 0.5 * (1.0 - nu) * (delta - nn)
    })
}

/// The sphere's data the step needs besides the solvers.
pub struct SphereData {
    /// Cell centres inside the ball (by flat index).
    pub inside: Vec<bool>,
    /// Q_b at the markers, `Nb × 6` point-major.
    pub boundary_q: Vec<f64>,
    /// Radially extended Q_b at every centre, `6 n³` (used outside only).
    pub exterior_q: Vec<f64>,
}

impl SphereData {
    pub fn new(grid: &Grid, radius: f64, nu: f64, marker_normals: &[f64]) -> Self {
        let n = grid.n();
        let size = grid.size();
        let mut inside = vec![false; size];
        let mut exterior_q = vec![0.0; 6 * size];
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let x = [grid.coord(NodeKind::Center, 0, i), grid.coord(NodeKind::Center, 1, j), grid.coord(NodeKind::Center, 2, k)];
                    let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                    let p = grid.idx(i, j, k);
                    inside[p] = r < radius;
                    let nrm = if r > 0.0 { [x[0] / r, x[1] / r, x[2] / r] } else { [0.0, 0.0, 1.0] };
                    let qb = anchoring(nu, nrm);
                    for c in 0..6 {
                        exterior_q[c * size + p] = qb[c];
                    }
                }
            }
        }
        let boundary_q = marker_normals.chunks(3).flat_map(|nm| anchoring(nu, [nm[0], nm[1], nm[2]])).collect();
        SphereData { inside, boundary_q, exterior_q }
    }

    /// Set Q outside the ball to the extended anchoring (the exterior's state at all times).
    pub fn anchor_exterior(&self, h: &mut [f64]) {
        let size = self.inside.len();
        h.par_chunks_mut(size).enumerate().for_each(|(c, hc)| {
            let ext = &self.exterior_q[c * size..(c + 1) * size];
            for p in 0..size {
                if !self.inside[p] {
                    hc[p] = ext[p];
                }
            }
        });
    }
}

/// The flow solve.
pub enum Flow {
    Periodic(StokesSolver),
    Sphere(Box<ConstrainedStokes>),
}

impl Flow {
    /// Periodic only: finish the flow from the active force spectra formed by
    /// [`QSolver::solve_forming_active_force`], plus the face force `extra` if given.
    pub fn solve_from_spectra(&mut self, extra: Option<&[f64]>, u: &mut [f64]) -> Result<(), EngineError> {
        let Flow::Periodic(s) = self else {
            return Err(EngineError::Conflict("the active force spectra exist only in a periodic box"));
        };
        match extra {
            Some(f) => s.solve_adding(f, u),
            None => s.solve_spectral(u, None),
        }
        .map_err(EngineError::from)
    }

    pub fn solve(&mut self, f: &[f64], u: &mut [f64]) -> Result<(), EngineError> {
        match self {
            Flow::Periodic(s) => s.solve(f, u, None).map_err(EngineError::from),
            Flow::Sphere(s) => {
                s.solve(f, u);
                Ok(())
            }
        }
    }
}

/// The implicit Q solve `(I - κΔ) Q = H` (with anchoring on the sphere), κ = D_T Δt.
///
/// With an adaptive step ([`crate::AdaptiveConfig`]) Δt takes the values Δt_max / 2^level, so
/// the sphere holds one constrained solver (one factor) per level and [`QSolver::set_level`]
/// picks one; in the periodic box κ is just a number.
pub enum QSolver {
    Periodic { solver: HelmholtzSolver, kappa: f64, kappas: Vec<f64> },
    Sphere { solvers: Vec<ConstrainedHelmholtz>, active: usize, data: SphereData },
}

impl QSolver {
    /// A periodic solver of one κ.
    pub fn periodic(solver: HelmholtzSolver, kappa: f64) -> Self {
        QSolver::Periodic { solver, kappa, kappas: vec![kappa] }
    }

    /// A sphere solver with one constrained solver per level of the step ladder (one for a
    /// fixed step), starting at level 0.
    pub fn sphere(solvers: Vec<ConstrainedHelmholtz>, data: SphereData) -> Self {
        assert!(!solvers.is_empty(), "a sphere Q solver needs at least one level");
        QSolver::Sphere { solvers, active: 0, data }
    }

    /// Take the ladder's κ of each level (level 0 first): the periodic solver stores them; the
    /// sphere's solvers must have been formed with exactly these (to relative round-off).
    pub fn use_ladder(&mut self, ladder: &[f64]) -> Result<(), EngineError> {
        match self {
            QSolver::Periodic { kappa, kappas, .. } => {
                *kappas = ladder.to_vec();
                *kappa = ladder[0];
            }
            QSolver::Sphere { solvers, active, .. } => {
                let formed: Vec<f64> = solvers.iter().map(|s| s.kappa()).collect();
                let same = formed.len() == ladder.len() && formed.iter().zip(ladder).all(|(a, b)| (a - b).abs() <= 1e-12 * b.abs());
                if !same {
                    return Err(EngineError::Conflict("the sphere's Q solvers were formed for other time steps than the adaptive ladder's (form one per level, kappa = D_T dt_max / 2^level)"));
                }
                *active = 0;
            }
        }
        Ok(())
    }

    /// Use the κ of ladder level `level` from now on.
    pub fn set_level(&mut self, level: usize) {
        match self {
            QSolver::Periodic { kappa, kappas, .. } => *kappa = kappas[level],
            QSolver::Sphere { active, .. } => *active = level,
        }
    }

    /// Replace the exterior right side by the extended anchoring (sphere only).
    pub fn prepare_rhs(&self, h: &mut [f64]) {
        if let QSolver::Sphere { data, .. } = self {
            data.anchor_exterior(h);
        }
    }

    pub fn solve(&mut self, h: &[f64], q: &mut [f64]) -> Result<(), EngineError> {
        match self {
            QSolver::Periodic { solver, kappa, .. } => solver.solve(h, *kappa, q).map_err(EngineError::from),
            QSolver::Sphere { solvers, active, data } => {
                solvers[*active].solve(h, &data.boundary_q, q);
                Ok(())
            }
        }
    }

    /// [`QSolver::solve`]; in a periodic box with a periodic flow and `sigma_a ≠ 0` it also
    /// writes the spectra of the next step's active force `σ_a ∇·Q` into the flow solver, from
    /// the Q spectra the solve computes anyway (saving that step three forward transforms and
    /// the real-space divergence). Returns whether the spectra were formed.
    pub fn solve_forming_active_force(&mut self, h: &[f64], q: &mut [f64], flow: Option<&mut Flow>, sigma_a: f64) -> Result<bool, EngineError> {
        match (self, flow) {
            (QSolver::Periodic { solver, kappa, .. }, Some(Flow::Periodic(stokes))) if sigma_a != 0.0 => {
                stokes.clear_force_spectra();
                // the visited spectra are divided by n³; the Stokes solver wants them unnormalized
                let factor = sigma_a * solver.grid().size() as f64;
                solver
                    .solve_visiting(h, *kappa, q, |c, spec| {
                        stokes.add_tensor_divergence(c, spec, factor).expect("the Stokes and Helmholtz solvers share one grid")
                    })
                    .map_err(EngineError::from)?;
                Ok(true)
            }
            (this, _) => this.solve(h, q).map(|_| false),
        }
    }

    /// Indicator of the fluid region at centres (`None`: everywhere).
    pub fn inside(&self) -> Option<&[bool]> {
        match self {
            QSolver::Sphere { data, .. } => Some(&data.inside),
            QSolver::Periodic { .. } => None,
        }
    }
}
