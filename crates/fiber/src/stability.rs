//! Time-step limits of a fiber advected by the IB velocity (docs/model.md §2.9), for forward
//! Euler and for the linearly implicit step ([`crate::ImplicitStep`]).
//!
//! The fiber moves with `∂X/∂t = S*[u]`, `u` the Stokes response to `S[F]`, so its stiffest modes
//! relax at rates set by the regularized mobility, of order `K/h²` (stretching) and `E/h⁴`
//! (bending). The constants are the reported linear-stability limits of forward Euler with the
//! 6-point kernel (`bkp6`), nearly independent of `Δs` between `h/2` and `h`:
//! `Δt < 50 h²/K` (measured, see `BKP6_STRETCH`; 140 is published) and `Δt < 70 h⁴/E`.
//! `crates/engine/tests/time_step_limit.rs` runs the coupled step at 0.8× and past the limit.

/// Time-step limits in simulation time units; a modulus of zero gives `f64::INFINITY`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerLimit {
    pub stretching: f64,
    pub bending: f64,
}

impl EulerLimit {
    /// The binding limit, `min(stretching, bending)`.
    pub fn dt(&self) -> f64 {
        self.stretching.min(self.bending)
    }
}

/// Stretching constant of the 6-point kernel limit `Δt < C_K h²/K`.
/// Measured in the coupled step (the paper's sphere scene, Δs = h/2, bkp6), the threshold in
/// units of h²/K falls with n: stable at 82 and unstable at 102 at n = 40, stable at 45 and
/// unstable at 72 at n = 48, stable at 53 and unstable at 71 at n = 64 (the fiber blows up
/// within 30 steps; benchmarks/results/fiber_dt.md). The published 140 holds for a free-space
/// mobility, not for this scheme, so the limit used is 50 (docs/model.md §2.9).
pub const BKP6_STRETCH: f64 = 50.0;
/// Bending constant of the 6-point kernel limit `Δt < C_E h⁴/E`.
pub const BKP6_BEND: f64 = 70.0;

/// The 6-point-kernel forward-Euler limits for grid spacing `h` and moduli `K`, `E`.
pub fn euler_time_step_limit(h: f64, k: f64, e: f64) -> EulerLimit {
    time_step_limit(h, k, e, FiberScheme::Explicit)
}

/// How the fiber's points advance in time (docs/fiber.md, "Time schemes").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FiberScheme {
    /// Forward Euler, `Xⁿ⁺¹ = Xⁿ + Δt S*[uⁿ]`.
    Explicit,
    /// The linearly implicit step in the fiber's own elastic force ([`crate::ImplicitStep`]).
    Implicit,
    /// Its second-order form: SBDF2 on the same local operator, the rest extrapolated
    /// ([`crate::Sbdf2Step`]).
    Sbdf2,
}

impl FiberScheme {
    /// Whether the scheme solves with the local mobility model (every scheme but forward Euler).
    pub fn is_implicit(self) -> bool {
        self != FiberScheme::Explicit
    }
}

/// Stretching constant of the implicit step's limit `Δt < C h²/K` (6-point kernel), 8× the
/// explicit one. Measured in the paper's sphere scene (benchmarks/results/fiber_dt.md): stable
/// at 600 and unstable at 1000 at n = 48 (β = 0.2 and 0), stable at 500 and unstable at 800 at
/// n = 64 (blow-up within 10 steps); 400 keeps a margin of 1.25 at n = 64. What fails there is
/// not the fiber's own stiffness (a local mobility 4× or 8× larger changes nothing) but Q: its
/// explicit step in the strong flow gradients that the fiber's residual elastic forces make
/// next to it (Q leaves its feasible set first, then the fiber follows).
pub const IMPLICIT_STRETCH: f64 = 400.0;
/// Bending constant of the implicit step's limit `Δt < C h⁴/E`: 30× the explicit one, where the
/// bending-limited arc of `crates/engine/tests/time_step_limit.rs` is tested stable (the
/// bending energy is quadratic, so the step treats it exactly; no larger factor was searched).
pub const IMPLICIT_BEND: f64 = 30.0 * BKP6_BEND;

/// Stretching constant of the SBDF2 step's limit `Δt < C h²/K`, 4× the explicit one. Its linear
/// stability is narrower than the first-order step's (true over local mobility below 4/3 instead
/// of 2, `crate::Sbdf2Step`): the dense coil of `crates/engine/tests/time_step_limit.rs` relaxes
/// at 3× and 5× the explicit limit and its stretch grows at 8× and 10× (the first-order step
/// holds it at 30×). Not yet measured in the paper's sphere scene.
pub const SBDF2_STRETCH: f64 = 4.0 * BKP6_STRETCH;
/// Bending constant of the SBDF2 step's limit `Δt < C h⁴/E`: the implicit step's (the bending
/// energy is quadratic, so both treat it through the same exact Hessian).
pub const SBDF2_BEND: f64 = IMPLICIT_BEND;

/// The 6-point-kernel limits of `scheme` for grid spacing `h` and moduli `K`, `E`.
pub fn time_step_limit(h: f64, k: f64, e: f64, scheme: FiberScheme) -> EulerLimit {
    let (c_k, c_e) = match scheme {
        FiberScheme::Explicit => (BKP6_STRETCH, BKP6_BEND),
        FiberScheme::Implicit => (IMPLICIT_STRETCH, IMPLICIT_BEND),
        FiberScheme::Sbdf2 => (SBDF2_STRETCH, SBDF2_BEND),
    };
    let lim = |c: f64, modulus: f64| if modulus > 0.0 { c / modulus } else { f64::INFINITY };
    EulerLimit { stretching: lim(c_k * h * h, k), bending: lim(c_e * h.powi(4), e) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The limits follow the mobility's scaling, whatever the constants: stretching relaxes at a
    /// rate K/h², bending at E/h⁴, so halving h quarters the one and divides the other by 16,
    /// and doubling a modulus halves its limit; an absent modulus sets no limit; the scheme
    /// binds at the smaller of the two.
    #[test]
    fn limits_scale_as_h_squared_over_k_and_h_to_the_fourth_over_e() {
        for scheme in [FiberScheme::Explicit, FiberScheme::Implicit] {
            let (h, k, e) = (0.0375, 10.0, 1e-4);
            let a = time_step_limit(h, k, e, scheme);
            let finer = time_step_limit(h / 2.0, k, e, scheme);
            let stiffer = time_step_limit(h, 2.0 * k, 2.0 * e, scheme);
            assert!((a.stretching / finer.stretching - 4.0).abs() < 1e-12);
            assert!((a.bending / finer.bending - 16.0).abs() < 1e-12);
            assert!((a.stretching / stiffer.stretching - 2.0).abs() < 1e-12 && (a.bending / stiffer.bending - 2.0).abs() < 1e-12);
            assert_eq!(a.dt(), a.stretching.min(a.bending));
            let floppy = time_step_limit(h, 0.0, 0.0, scheme);
            assert!(floppy.stretching.is_infinite() && floppy.dt().is_infinite());
        }
        // the implicit step lifts both limits
        let (ex, im) = (time_step_limit(0.05, 1.0, 1e-3, FiberScheme::Explicit), time_step_limit(0.05, 1.0, 1e-3, FiberScheme::Implicit));
        assert!(im.stretching > ex.stretching && im.bending > ex.bending);
    }
}
