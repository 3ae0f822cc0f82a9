//! The typed description of a scene's step and the one constructor that assembles it: markers,
//! sphere factors (through the cache), the flow and Q solvers, the fiber, the tracers and the
//! initial state.
//!
//! [`StepConfig::needs_flow`] is the one rule for which solvers a scene forms: a flow solver
//! only when something drives a flow (a fiber or an active suspension), a Q solver only with a
//! suspension, the sphere's matrices only for the operators the scene solves. Tracers in a
//! fluid nothing drives stay where they are and cost no solve.

use crate::domain::{Flow, QSolver, SphereData};
use crate::lagrangian::{Fiber, Mover, TangentField};
use crate::{AdaptiveConfig, Closure, EngineError, Stepper, Suspension, SuspensionParams};
use activefiber_fiber::{Chains, FiberParams, FiberScheme};
use activefiber_grid::{Grid, HelmholtzSolver, StokesSolver};
use activefiber_ib::Kernel;
use activefiber_sphere::{DomainOptions, FactorInfo, SphereDomain};

/// Where the fluid lives.
pub enum DomainConfig {
    /// The periodic box of the grid.
    Periodic,
    /// A no-slip sphere centred in the box, with its markers and solver options, and the
    /// anchoring strength `ν` of Q at the wall (`docs/model.md` §1.6).
    Sphere { options: DomainOptions, nu: f64 },
}

/// The active suspension: parameters, closure, initial Q (`6 n³`, structure of arrays).
pub struct SuspensionConfig {
    pub params: SuspensionParams,
    pub closure: Box<dyn Closure>,
    pub q0: Vec<f64>,
    /// Hold `T = ττ` fixed instead of forming it from a fiber (a scene without a fiber).
    pub imposed_tangent: Option<[f64; 3]>,
}

/// The elastic fibers: parameters (`beta` is taken from the suspension), initial points
/// (`3 N`), where each fiber starts (`None`: one fiber), how the tangents enter the
/// suspension, and the time scheme. Their hydrodynamic radius is the kernel's
/// ([`crate::hydrodynamic_radius`]), the one the scene's fiber length was computed with.
pub struct FiberConfig {
    pub params: FiberParams,
    pub points: Vec<f64>,
    pub chains: Option<Chains>,
    pub tangent_field: TangentField,
    pub scheme: FiberScheme,
}

/// Everything the step of one scene needs.
pub struct StepConfig {
    pub grid: Grid,
    pub dt: f64,
    pub kernel: &'static dyn Kernel,
    pub domain: DomainConfig,
    pub suspension: Option<SuspensionConfig>,
    pub fiber: Option<FiberConfig>,
    /// Passive tracer points (`3 T`).
    pub tracers: Option<Vec<f64>>,
    /// Step adaptively with `dt` the largest step ([`crate::adaptive`]); `None`: fixed `dt`.
    pub adaptive: Option<AdaptiveConfig>,
}

/// Names of the sphere's Q factors in [`BuiltFactor::operator`], one per level of the step
/// ladder (level 0 is the fixed step's).
const HELMHOLTZ_LEVELS: [&str; crate::MAX_LEVELS] = ["helmholtz", "helmholtz_dt/2", "helmholtz_dt/4", "helmholtz_dt/8", "helmholtz_dt/16", "helmholtz_dt/32", "helmholtz_dt/64", "helmholtz_dt/128"];

/// A sphere factor the build formed or loaded: which operator, and how.
pub struct BuiltFactor {
    pub operator: &'static str,
    pub info: FactorInfo,
}

impl StepConfig {
    /// Whether anything drives a flow: a fiber or a suspension's stress.
    pub fn needs_flow(&self) -> bool {
        self.fiber.is_some() || self.suspension.as_ref().is_some_and(|s| s.params.drives_flow())
    }

    /// Assemble the stepper. Long for a sphere scene whose factors are not cached (the dense
    /// mobility matrices are formed and factored here); returns the factors' details.
    pub fn build(self) -> Result<(Stepper, Vec<BuiltFactor>), EngineError> {
        let needs_flow = self.needs_flow();
        let StepConfig { grid, dt, kernel, domain, suspension, fiber, tracers, adaptive } = self;
        // the checks Stepper::new repeats, here before any matrix is formed
        crate::stepper::check_dt(dt)?;
        if let Some(a) = &adaptive {
            a.validate()?;
        }
        let levels = adaptive.map_or(1, |a| a.levels);
        if fiber.is_some() && suspension.as_ref().is_some_and(|s| s.imposed_tangent.is_some()) {
            return Err(EngineError::Conflict("an imposed tangent field replaces the fiber's: a scene has one or the other"));
        }
        let mut factors = Vec::new();
        let sphere = match domain {
            DomainConfig::Periodic => None,
            DomainConfig::Sphere { options, nu } => {
                let sphere = SphereDomain::new(grid, kernel, options)?;
                // every factor the scene will hold, checked together before the first is formed
                sphere.check_memory_for(needs_flow, if suspension.is_some() { levels } else { 0 })?;
                Some((sphere, nu))
            }
        };
        let flow = match (&sphere, needs_flow) {
            (_, false) => None,
            (None, true) => Some(Flow::Periodic(StokesSolver::new(grid))),
            (Some((sphere, _)), true) => {
                let (solver, info) = sphere.stokes_solver()?;
                factors.push(BuiltFactor { operator: "stokes", info });
                Some(Flow::Sphere(Box::new(solver)))
            }
        };
        let beta = suspension.as_ref().map_or(0.0, |s| s.params.beta);
        let suspension = match suspension {
            None => None,
            Some(SuspensionConfig { params, closure, mut q0, imposed_tangent }) => {
                if q0.len() != 6 * grid.size() {
                    return Err(EngineError::Length { name: "Q", got: q0.len(), expected: 6 * grid.size(), what: "6 components of n³ centres" });
                }
                let kappa = |level: usize| params.d_t * adaptive.map_or(dt, |a| a.dt(dt, level));
                let solver = match &sphere {
                    None => QSolver::periodic(HelmholtzSolver::new(grid), kappa(0)),
                    Some((sphere, nu)) => {
                        let mut solvers = Vec::with_capacity(levels);
                        for (level, name) in HELMHOLTZ_LEVELS.iter().enumerate().take(levels) {
                            let (solver, info) = sphere.helmholtz_solver(kappa(level))?;
                            factors.push(BuiltFactor { operator: name, info });
                            solvers.push(solver);
                        }
                        let data = SphereData::new(&grid, sphere.options().radius, *nu, &sphere.markers().normals);
                        data.anchor_exterior(&mut q0);
                        QSolver::sphere(solvers, data)
                    }
                };
                let mut s = Suspension::new(&grid, params, closure, solver, q0)?;
                if let Some(tau) = imposed_tangent {
                    s.impose_tangent(tau)?;
                }
                Some(s)
            }
        };
        let fiber = match fiber {
            None => None,
            Some(FiberConfig { mut params, points, chains, tangent_field, scheme }) => {
                params.beta = beta;
                let r_h = crate::hydrodynamic_radius(kernel)? * grid.h();
                let mut fiber = Fiber::new(grid, kernel, params, points, tangent_field, r_h)?;
                if let Some(chains) = chains {
                    fiber.set_chains(chains)?;
                }
                if scheme.is_implicit() {
                    fiber.use_scheme(scheme, Some(crate::local_mobility(kernel, grid.h())?))?;
                }
                Some(fiber)
            }
        };
        let tracers = tracers.map(|x| Mover::new(grid, kernel, x)).transpose()?;
        let mut stepper = Stepper::new(grid, dt, suspension, flow, fiber, tracers)?;
        if let Some(a) = adaptive {
            stepper.use_adaptive(a)?;
        }
        Ok((stepper, factors))
    }
}
