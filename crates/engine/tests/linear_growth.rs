//! End to end in a periodic box: an isotropic suspension perturbed by a shear mode grows (or
//! decays) at the linear rate `-σ_a/5 - 6 D_R - D_T k²` (docs/model.md, correction 4;
//! docs/stability.md §3).
//!
//! The closure here is the isotropic fourth moment `(δδ+δδ+δδ)/15`: the linearization about
//! Q = I/3 only sees `S_B(I/3)` because `S_B(Q):E` is already first order in E, so the linear
//! rate is exactly that of the Bingham closure.
//!
//! On the MAC grid the active coupling of the mode cos(kx) carries the factor cos²(kh/2)
//! (centred differences in the tensor divergence and the velocity gradient over the 7-point
//! Laplacian), and forward Euler with the implicit diffusion multiplies the mode per step by
//! `(1 + dt a) / (1 + dt D_T k_h²)` with `a = -σ_a cos²(kh/2)/5 - 6 D_R`: the tests check the
//! stepper against that exactly, and against the continuum rate within the stated errors.
//!
//! With the constraint stress `σ_b S:E` (docs/model.md §1.3) the isotropic part `2E/15` of
//! `S:E` adds `σ_b/15` to the viscosity, on the grid `σ_b cos²(kh/2)/15` (the same centred
//! differences), so `a = -σ_a c²/(5 (1 + σ_b c²/15)) - 6 D_R` with `c = cos(kh/2)`, and the
//! threshold moves from `1/30` to `1/(30 (1 + σ_b/15))` (1/32 at σ_b = 1).

mod common;

use common::IsotropicClosure;
use activefiber_engine::{Flow, QSolver, Stepper, Suspension, SuspensionParams};
use activefiber_grid::{Grid, HelmholtzSolver, NodeKind, StokesSolver};


struct Rates {
    measured: f64,
    /// exact rate of the discrete scheme
    discrete: f64,
    /// continuum rate -σ_a/5 - 6 D_R - D_T k_h²
    continuum: f64,
}

/// Measured growth rate of the cos(x) shear mode of Q_xy over `steps` steps.
fn measured_rate(n: usize, sigma_a: f64, d_r: f64, d_t: f64, dt: f64, steps: u64) -> Rates {
    measured_rate_with(n, sigma_a, 0.0, d_r, d_t, dt, steps)
}

/// [`measured_rate`] with the constraint stress `σ_b`.
fn measured_rate_with(n: usize, sigma_a: f64, sigma_b: f64, d_r: f64, d_t: f64, dt: f64, steps: u64) -> Rates {
    let grid = Grid::new(n, 2.0 * std::f64::consts::PI).unwrap();
    let size = grid.size();
    let eps = 1e-6;
    let mut q = vec![0.0; 6 * size];
    let mut basis = vec![0.0; size];
    for i in 0..n {
        let x = grid.coord(NodeKind::Center, 0, i);
        for j in 0..n {
            for k in 0..n {
                let p = grid.idx(i, j, k);
                q[p] = 1.0 / 3.0;
                q[3 * size + p] = 1.0 / 3.0;
                q[5 * size + p] = 1.0 / 3.0;
                q[size + p] = eps * x.cos();
                basis[p] = x.cos();
            }
        }
    }
    let amp = |q: &[f64]| q[size..2 * size].iter().zip(&basis).map(|(a, b)| a * b).sum::<f64>();
    let a0 = amp(&q);
    let params = SuspensionParams { sigma_a, d_t, d_r, beta: 0.0, sigma_b, zeta: 0.0 };
    let solver = QSolver::periodic(HelmholtzSolver::new(grid), d_t * dt);
    let suspension = Suspension::new(&grid, params, Box::new(IsotropicClosure), solver, q).unwrap();
    let flow = Some(Flow::Periodic(StokesSolver::new(grid)));
    let mut st = Stepper::new(grid, dt, Some(suspension), flow, None, None).unwrap();
    st.run(steps).unwrap();
    let measured = (amp(st.q().unwrap()) / a0).ln() / st.time();
    let h = grid.h();
    let k2 = 4.0 * (h / 2.0).sin().powi(2) / (h * h);
    let c2 = (h / 2.0).cos().powi(2);
    let a = -sigma_a / 5.0 * c2 / (1.0 + sigma_b * c2 / 15.0) - 6.0 * d_r;
    let discrete = ((1.0 + dt * a) / (1.0 + dt * d_t * k2)).ln() / dt;
    Rates { measured, discrete, continuum: -sigma_a / 5.0 / (1.0 + sigma_b / 15.0) - 6.0 * d_r - d_t * k2 }
}

#[test]
fn test_extensile_suspension_grows_at_the_linear_rate() {
    let r = measured_rate(32, -1.0, 1e-3, 5e-3, 0.02, 200);
    assert!(r.continuum > 0.18);
    assert!((r.measured - r.discrete).abs() < 1e-6 * r.discrete, "measured {} vs discrete {}", r.measured, r.discrete);
    assert!((r.measured - r.continuum).abs() < 0.02 * r.continuum, "measured {} vs continuum {}", r.measured, r.continuum);
}

#[test]
fn test_contractile_suspension_decays_at_the_linear_rate() {
    let r = measured_rate(32, 1.0, 1e-3, 5e-3, 0.02, 200);
    assert!(r.measured < 0.0);
    assert!((r.measured - r.discrete).abs() < 1e-6 * r.discrete.abs(), "measured {} vs discrete {}", r.measured, r.discrete);
    assert!((r.measured - r.continuum).abs() < 0.02 * r.continuum.abs(), "measured {} vs continuum {}", r.measured, r.continuum);
}

#[test]
fn test_growth_rate_error_is_first_order_in_dt() {
    // The continuous-time rate of the semi-discrete system, approached at first order in dt.
    let t = 4.0;
    let n = 16;
    let h = 2.0 * std::f64::consts::PI / n as f64;
    let exact = 0.2 * (h / 2.0).cos().powi(2) - 6e-3;
    let errs: Vec<f64> = [0.08, 0.04, 0.02]
        .iter()
        .map(|&dt| (measured_rate(n, -1.0, 1e-3, 0.0, dt, (t / dt).round() as u64).measured - exact).abs())
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((0.9..1.1).contains(&order), "observed order {order} ({errs:?})");
    }
}

#[test]
fn test_constraint_stress_slows_the_growth_at_the_linear_rate() {
    let dilute = measured_rate(16, -1.0, 1e-3, 5e-3, 0.02, 100).measured;
    for sigma_b in [0.5, 1.0, 2.0] {
        let r = measured_rate_with(16, -1.0, sigma_b, 1e-3, 5e-3, 0.02, 100);
        assert!(r.measured > 0.0 && r.measured < dilute, "σ_b = {sigma_b}: {} vs dilute {dilute}", r.measured);
        assert!((r.measured - r.discrete).abs() < 1e-6 * r.discrete, "σ_b = {sigma_b}: measured {} vs discrete {}", r.measured, r.discrete);
        assert!((r.measured - r.continuum).abs() < 0.05 * r.continuum, "σ_b = {sigma_b}: measured {} vs continuum {}", r.measured, r.continuum);
    }
}

#[test]
fn test_constraint_stress_moves_the_isotropic_threshold() {
    // D_R 3% either side of 1/32 (σ_b = 1); the upper one is below 1/30, where σ_b = 0 grows
    let (below, above) = (0.97 / 32.0, 1.03 / 32.0);
    assert!(measured_rate_with(32, -1.0, 1.0, below, 0.0, 0.05, 40).measured > 0.0);
    assert!(measured_rate_with(32, -1.0, 1.0, above, 0.0, 0.05, 40).measured < 0.0);
    assert!(measured_rate_with(32, -1.0, 0.0, above, 0.0, 0.05, 40).measured > 0.0);
}

#[test]
fn test_contractile_suspension_with_constraint_stress_decays() {
    for sigma_b in [0.5, 2.0] {
        let r = measured_rate_with(16, 1.0, sigma_b, 1e-3, 5e-3, 0.02, 100);
        assert!(r.measured < 0.0 && (r.measured - r.discrete).abs() < 1e-6 * r.discrete.abs(), "σ_b = {sigma_b}: {} vs {}", r.measured, r.discrete);
    }
}
