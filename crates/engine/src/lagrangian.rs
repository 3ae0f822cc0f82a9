//! Lagrangian components: the fibers (forces spread to the grid, tangents to the suspension,
//! moved by the interpolated velocity) and passive tracers (moved only).
//!
//! A scene's fibers are one [`Fiber`]: their points are stored one after the other and spread
//! and interpolated together, and [`Chains`] keeps each fiber's mechanics (forces, tangents,
//! the implicit step) to its own points, so the fibers interact only through the fluid.

use crate::EngineError;
use activefiber_fiber::{Chains, Energy, FiberMechanics, FiberParams, FiberScheme, ImplicitStep, LocalMobility, Sbdf2Step, StretchStats};
use activefiber_grid::{Grid, NodeKind};
use activefiber_ib::{Kernel, Placement, Spreader};

/// How the fiber's tangents enter the suspension (docs/model.md §1.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TangentField {
    /// The paper's `τ = π r_h² S[τ̂ Δs]`, then `ττ`.
    Vector,
    /// Head-tail symmetric `T = π r_h² S[τ̂τ̂ Δs]`.
    Tensor,
}

/// Points moved with `dX/dt = S*[u](X)` (forward Euler).
pub struct Mover {
    pub x: Vec<f64>,
    faces: Spreader,
    velocity: Vec<f64>,
}

impl Mover {
    pub fn new(grid: Grid, kernel: &'static dyn Kernel, x: Vec<f64>) -> Result<Self, EngineError> {
        let mut faces = Spreader::new(grid, kernel, Placement::Faces);
        faces.set_points(&x)?;
        let velocity = vec![0.0; x.len()];
        Ok(Mover { x, faces, velocity })
    }
    /// Recompute the kernel weights at the current positions.
    pub fn locate(&mut self) -> Result<(), EngineError> {
        Ok(self.faces.set_points(&self.x)?)
    }
    /// `X += dt S*[u](X)` with the weights of the last [`Mover::locate`].
    pub fn advance(&mut self, u: &[f64], dt: f64) -> Result<(), EngineError> {
        self.update_with(u, |x, v| {
            for (x, v) in x.iter_mut().zip(v) {
                *x += dt * v;
            }
            Ok(())
        })
    }
    /// Interpolate `u` at the points (weights of the last [`Mover::locate`]) and let `update`
    /// move the points from their velocities.
    pub fn update_with(&mut self, u: &[f64], update: impl FnOnce(&mut [f64], &[f64]) -> Result<(), EngineError>) -> Result<(), EngineError> {
        self.faces.interpolate(u, 3, &mut self.velocity)?;
        update(&mut self.x, &self.velocity)
    }
    pub fn spreader(&self) -> &Spreader {
        &self.faces
    }
}

/// The step of a scheme that solves with the local mobility model.
enum LocalStep {
    Implicit(ImplicitStep),
    Sbdf2(Sbdf2Step),
}

/// The elastic fibers and their buffers.
pub struct Fiber {
    pub params: FiberParams,
    pub mover: Mover,
    /// Where each fiber's points start in `mover.x`.
    chains: Chains,
    mech: FiberMechanics,
    forces: Vec<f64>,
    mids: Vec<f64>,
    tau: Vec<f64>,
    q_mid: Vec<f64>,
    centres: Spreader,
    tangent_field: TangentField,
    /// `π r_h²`: cross-section of the fiber that turns spread tangents into a field.
    tau_scale: f64,
    values: Vec<f64>,
    last_energy: Energy,
    /// The implicit step's mobility model and buffers (and the SBDF2 history); `None` for
    /// forward Euler.
    implicit: Option<(LocalMobility, LocalStep)>,
}

impl Fiber {
    pub fn new(grid: Grid, kernel: &'static dyn Kernel, params: FiberParams, x: Vec<f64>, tangent_field: TangentField, r_h: f64) -> Result<Self, EngineError> {
        params.validate()?;
        let chains = Chains::single(x.len() / 3)?;
        let m = chains.segments();
        let comps = match tangent_field {
            TangentField::Vector => 3,
            TangentField::Tensor => 6,
        };
        Ok(Fiber {
            params,
            mover: Mover::new(grid, kernel, x)?,
            chains,
            mech: FiberMechanics::new(),
            forces: vec![0.0; 3 * (m + 1)],
            mids: vec![0.0; 3 * m],
            tau: vec![0.0; 3 * m],
            q_mid: vec![0.0; 6 * m],
            centres: Spreader::new(grid, kernel, Placement::Nodes(NodeKind::Center)),
            tangent_field,
            tau_scale: std::f64::consts::PI * r_h * r_h,
            values: vec![0.0; comps * m],
            last_energy: Energy::default(),
            implicit: None,
        })
    }

    /// Treat the points as several fibers, one after the other as `chains` says (a new fiber
    /// is one fiber of all its points).
    pub fn set_chains(&mut self, chains: Chains) -> Result<(), EngineError> {
        chains.check(&self.mover.x)?;
        let (m, comps) = (chains.segments(), self.values.len() / self.chains.segments());
        self.mids.resize(3 * m, 0.0);
        self.tau.resize(3 * m, 0.0);
        self.q_mid.resize(6 * m, 0.0);
        self.values.resize(comps * m, 0.0);
        self.chains = chains;
        Ok(())
    }

    pub fn chains(&self) -> &Chains {
        &self.chains
    }

    /// Advance with the linearly implicit step and this local mobility from now on.
    pub fn use_implicit(&mut self, mobility: LocalMobility) -> Result<(), EngineError> {
        self.use_scheme(FiberScheme::Implicit, Some(mobility))
    }

    /// Advance by `scheme` from now on; the schemes but forward Euler need the local mobility.
    pub fn use_scheme(&mut self, scheme: FiberScheme, mobility: Option<LocalMobility>) -> Result<(), EngineError> {
        let step = match scheme {
            FiberScheme::Explicit => None,
            FiberScheme::Implicit => Some(LocalStep::Implicit(ImplicitStep::new())),
            FiberScheme::Sbdf2 => Some(LocalStep::Sbdf2(Sbdf2Step::new())),
        };
        self.implicit = match (step, mobility) {
            (None, _) => None,
            (Some(step), Some(mobility)) => {
                mobility.validate()?;
                Some((mobility, step))
            }
            (Some(_), None) => return Err(EngineError::Conflict("an implicit fiber scheme needs the local mobility model")),
        };
        Ok(())
    }

    pub fn scheme(&self) -> FiberScheme {
        match &self.implicit {
            None => FiberScheme::Explicit,
            Some((_, LocalStep::Implicit(_))) => FiberScheme::Implicit,
            Some((_, LocalStep::Sbdf2(_))) => FiberScheme::Sbdf2,
        }
    }

    /// Length of the scheme's carried history ([`Fiber::history_into`]): `6N + 1` for SBDF2,
    /// 0 for the one-step schemes.
    pub fn history_len(&self) -> usize {
        match &self.implicit {
            Some((_, LocalStep::Sbdf2(_))) => 2 * self.mover.x.len() + 1,
            _ => 0,
        }
    }

    /// Append the scheme's history to `out`: SBDF2's last increment, last velocity and last
    /// step, all zero before its first step ([`Fiber::history_len`] values in every case).
    pub fn history_into(&self, out: &mut Vec<f64>) {
        if let Some((_, LocalStep::Sbdf2(s))) = &self.implicit {
            let h = s.history();
            if h.is_empty() {
                out.extend(std::iter::repeat_n(0.0, self.history_len()));
            } else {
                out.extend_from_slice(h);
            }
        }
    }

    /// Restore a history of [`Fiber::history_into`]; `None` (or a zero step) clears it, so
    /// the next step starts the history with the first-order step.
    pub fn set_history(&mut self, history: Option<&[f64]>) -> Result<(), EngineError> {
        let points = self.mover.x.len() / 3;
        if let Some((_, LocalStep::Sbdf2(s))) = self.implicit.as_mut() {
            match history {
                Some(h) if h.last().is_some_and(|&dt| dt != 0.0) => s.set_history(h, points)?,
                _ => s.set_history(&[], points)?,
            }
        }
        Ok(())
    }

    /// Step 3 of the time step: move the points (located by the last [`Fiber::evaluate`]) with
    /// the velocity `u`, by the fiber's scheme.
    pub fn advance(&mut self, u: &[f64], dt: f64) -> Result<(), EngineError> {
        let (params, chains) = (self.params, &self.chains);
        match self.implicit.as_mut() {
            None => self.mover.advance(u, dt),
            Some((mobility, LocalStep::Implicit(step))) => {
                let mobility = *mobility;
                self.mover.update_with(u, |x, v| Ok(chains.advance_implicit(step, x, v, &params, &mobility, dt)?))
            }
            Some((mobility, LocalStep::Sbdf2(step))) => {
                let mobility = *mobility;
                self.mover.update_with(u, |x, v| Ok(step.advance(chains, x, v, &params, &mobility, dt)?))
            }
        }
    }

    /// Locate the points, interpolate Q at the segment midpoints and compute the forces `F^n`
    /// and the energy of the current state (kept for [`Fiber::energy`]).
    pub fn evaluate(&mut self, q: Option<&[f64]>) -> Result<(), EngineError> {
        self.mover.locate()?;
        self.chains.midpoints(&self.mover.x, &mut self.mids)?;
        self.centres.set_points(&self.mids)?;
        let q_mid = match q {
            Some(q) if self.params.beta != 0.0 => {
                self.centres.interpolate(q, 6, &mut self.q_mid)?;
                Some(self.q_mid.as_slice())
            }
            _ => None,
        };
        self.last_energy = self.chains.forces(&mut self.mech, &self.mover.x, q_mid, &self.params, &mut self.forces)?;
        Ok(())
    }

    /// Step 1 of the time step (docs/model.md §2.5): [`Fiber::evaluate`], then spread the
    /// forces into `force` (added).
    pub fn forces(&mut self, q: Option<&[f64]>, force: &mut [f64]) -> Result<(), EngineError> {
        self.evaluate(q)?;
        Ok(self.mover.spreader().spread_add(&self.forces, 3, None, force)?)
    }

    /// The tangent tensor `T` at centres (`6 n³`) from the fiber at the located positions.
    pub fn tangent_tensor(&mut self, t_field: &mut [f64], work: &mut [f64]) -> Result<(), EngineError> {
        self.chains.tangents(&self.mover.x, &mut self.tau)?;
        let w = self.tau_scale * self.params.ds;
        let m = self.tau.len() / 3;
        match self.tangent_field {
            TangentField::Vector => {
                for (v, t) in self.values.iter_mut().zip(&self.tau) {
                    *v = w * t;
                }
                self.centres.spread(&self.values, 3, None, work)?;
                let size = t_field.len() / 6;
                for (c, &(i, j)) in activefiber_grid::SYM_COMPONENTS.iter().enumerate() {
                    for p in 0..size {
                        t_field[c * size + p] = work[i * size + p] * work[j * size + p];
                    }
                }
            }
            TangentField::Tensor => {
                for s in 0..m {
                    let t = &self.tau[3 * s..3 * s + 3];
                    for (c, &(i, j)) in activefiber_grid::SYM_COMPONENTS.iter().enumerate() {
                        self.values[6 * s + c] = w * t[i] * t[j];
                    }
                }
                self.centres.spread(&self.values, 6, None, t_field)?;
            }
        }
        Ok(())
    }

    /// Energy of the last force evaluation (bending, stretching, alignment).
    pub fn energy(&self) -> Energy {
        self.last_energy
    }

    pub fn stretch(&self) -> Result<StretchStats, EngineError> {
        Ok(self.chains.stretch_stats(&self.mover.x, self.params.ds)?)
    }
}
