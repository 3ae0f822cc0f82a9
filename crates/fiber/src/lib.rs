//! The discrete fiber of activefiber: its energy, the exact forces (minus the gradient of the
//! discrete energy), unit tangents and stretch statistics, reproducible random initial
//! conformations inside the sphere and their relaxation, the linearly implicit step, and the
//! time-step limits of both schemes.
//!
//! Owns: everything that depends only on the fiber points `X_0 … X_M` (flat `[x0 y0 z0 x1 …]`
//! slices of `3(M+1)` doubles), the spacing `Δs`, the moduli and the alignment tensor at the
//! segment midpoints. Must not know about grids, kernels, spreading or the fluid (those live in
//! `grid`, `ib`, `engine`), nor about Python.
//!
//! # Discrete energy
//!
//! With `D_m = (X_{m+1} - X_m)/Δs` (segment m, m = 0 … M-1), `τ̂_m = D_m/|D_m|` and the second
//! differences `c_k = X_{k+1} - 2X_k + X_{k-1}`,
//!
//! ```text
//! ℰ_h = (E/(2Δs³)) Σ_{k=1}^{M-1} |c_k|²                       bending,  (X_ss)_k = c_k/Δs²
//!     + (K Δs/2)   Σ_{m=0}^{M-1} (|D_m| - 1)²                  stretching
//!     - (β Δs/2)   Σ_{m=0}^{M-1} Q_m : τ̂_m τ̂_m                 alignment, Q_m held fixed
//! ```
//!
//! **Ghost points (free ends `X_ss = X_sss = 0`).** The ends are extended linearly,
//! `X_{-1} = 2X_0 - X_1`, `X_{-2} = 3X_0 - 2X_1` and `X_{M+1} = 2X_M - X_{M-1}`,
//! `X_{M+2} = 3X_M - 2X_{M-1}` ([`ghost_points`]). Then the centred second difference vanishes at
//! the end point and at the first ghost (`c_0 = c_{-1} = c_M = c_{M+1} = 0`, so `X_ss = 0` and the
//! one-sided third difference `(c_0 - c_{-1})/Δs³ = X_sss = 0`), which is why the bending sum runs
//! over interior points only; the force is the five-point `-E Δs D⁴X` with these ghosts.
//!
//! # Forces
//!
//! `F_m = -∂ℰ_h/∂X_m` is a point force (a force, not a density; the line density is `F_m/Δs`,
//! which is what `S[F]` spreads with the quadrature weight already included). With the segment
//! "tension" `t_m = K(|D_m| - 1) τ̂_m - β (I - τ̂_m τ̂_m)·Q_m·τ̂_m / |D_m|`,
//!
//! ```text
//! F_m = t_m - t_{m-1} - (E/Δs³)(c_{m-1} - 2c_m + c_{m+1})       (t_{-1} = t_M = 0, c_0 = c_M = 0)
//! ```
//!
//! which is the paper's `∂_s[K(|X_s|-1)X̂_s] - β∂_s[(I - X̂_sX̂_s)·Q·X̂_s] - E X_ssss` (the `1/|D|`
//! is 1 at unit stretch). `Q_m` is given at the segment midpoints as `(M, 6)` symmetric components
//! in the order `xx, xy, xz, yy, yz, zz` (the grid's `SYM_COMPONENTS`).

mod chains;
mod error;
mod geometry;
mod implicit;
mod mechanics;
mod relax;
mod rng;
mod sbdf2;
mod stability;
mod walk;

pub use chains::Chains;
pub use error::FiberError;
pub use geometry::{ghost_points, second_differences, segment_midpoints, stretch_stats, tangents, StretchStats};
pub use implicit::{ImplicitStep, LocalMobility};
pub use mechanics::{Energy, FiberMechanics, FiberParams};
pub use relax::{min_nonneighbour_distance, RelaxOptions, RelaxReport, Relaxer};
pub use rng::SplitMix64;
pub use sbdf2::Sbdf2Step;
pub use stability::{euler_time_step_limit, time_step_limit, EulerLimit, FiberScheme, BKP6_BEND, BKP6_STRETCH, IMPLICIT_BEND, IMPLICIT_STRETCH, SBDF2_BEND, SBDF2_STRETCH};
pub use walk::{random_walk, random_walks, START_BALL};

/// Number of points handled by one rayon task. Fixed, so partitions (and every reduction) are
/// independent of the thread count; below one chunk the kernels run serially.
pub(crate) const CHUNK: usize = 4096;

/// Number of points `M + 1` of a flat point slice, checked.
pub(crate) fn n_points(x: &[f64]) -> Result<usize, FiberError> {
    if !x.len().is_multiple_of(3) {
        return Err(FiberError::PointsLayout { len: x.len() });
    }
    let n = x.len() / 3;
    if n < 3 {
        return Err(FiberError::TooFewPoints { n });
    }
    Ok(n)
}
