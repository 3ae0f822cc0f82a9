//! Immersed-boundary layer of activefiber: regularized delta kernels and the spreading and
//! interpolation operators between Lagrangian points and the periodic MAC grid.
//!
//! Owns: the 1-D kernels φ (a [`Kernel`] trait, one file per kernel, a registry by name),
//! per-point weights, and the operators
//!
//! * spreading  `S[Φ](x) = Σ_m Φ_m δ_h(x - X_m)` (Φ_m already carries its quadrature weight),
//! * interpolation `S*[u](X) = Σ_x u(x) δ_h(x - X) h³`,
//!
//! with `δ_h(x) = h⁻³ φ(x/h) φ(y/h) φ(z/h)`, so that `<S F, u>_grid h³ = <F, S* u>` exactly
//! (the same weights are used both ways). [`Spreader`] holds the weights of one point set and is
//! rebuilt with [`Spreader::set_points`] when the points move; [`spread`] and [`interpolate`] are
//! one-shot conveniences on top.
//!
//! Must not touch: the Stokes/Helmholtz solvers and grid operators (crate `grid`), fiber
//! mechanics, closures, or Python.

mod error;
pub mod kernels;
mod spreader;

pub use error::IbError;
pub use kernels::{kernel, Kernel, DEFAULT_KERNEL, KERNELS, MAX_WIDTH};
pub use spreader::{interpolate, spread, Placement, Spreader};
