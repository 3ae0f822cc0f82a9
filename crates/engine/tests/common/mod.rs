//! Shared by the engine's integration tests.

use activefiber_engine::{Closure, FiberConfig, FiberScheme, StepConfig, SuspensionConfig, SuspensionParams, TangentField};
use activefiber_engine::DomainConfig;
use activefiber_fiber::FiberParams;
use activefiber_grid::Grid;
use activefiber_ib::kernel;

/// The isotropic fourth moment `(δδ+δδ+δδ)/15` for every Q: `S_iso:A = (tr A I + 2 A) / 15`.
/// Exact at Q = I/3, which is all the linearization about isotropy sees.
pub struct IsotropicClosure;

impl Closure for IsotropicClosure {
    fn contract(&self, _q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize {
        let size = a.len() / 6;
        for p in 0..size {
            let tr = a[p] + a[3 * size + p] + a[5 * size + p];
            for c in 0..6 {
                let diag = matches!(c, 0 | 3 | 5) as u8 as f64;
                out[c * size + p] = (diag * tr + 2.0 * a[c * size + p]) / 15.0;
            }
        }
        0
    }
}

/// Grid size of the small scenes of [`config`].
pub const N: usize = 16;

/// `I/3` plus a smooth deterministic traceless perturbation of amplitude `amp`.
#[allow(dead_code)]
pub fn perturbed_q(grid: &Grid, amp: f64) -> Vec<f64> {
    let size = grid.size();
    let mut q = vec![0.0; 6 * size];
    for p in 0..size {
        let (i, j, k) = (p / (N * N), (p / N) % N, p % N);
        let x = std::f64::consts::TAU * (i as f64 / N as f64);
        let y = std::f64::consts::TAU * (j as f64 / N as f64);
        let z = std::f64::consts::TAU * (k as f64 / N as f64);
        let (a, b) = (amp * (x + 2.0 * y).sin(), amp * (y - z).cos());
        q[p] = 1.0 / 3.0 + a;
        q[3 * size + p] = 1.0 / 3.0 - a + b;
        q[5 * size + p] = 1.0 / 3.0 - b;
        q[size + p] = 0.5 * a;
        q[4 * size + p] = 0.3 * b;
    }
    q
}

#[allow(dead_code)]
pub fn helix(ds: f64, m: usize) -> Vec<f64> {
    (0..=m).flat_map(|s| {
        let t = s as f64 * ds;
        [0.6 * (t / 0.6).cos(), 0.6 * (t / 0.6).sin(), 0.25 * t - 0.5]
    })
    .collect()
}

/// A small periodic scene: an active (`sigma_a`) suspension, optionally a helical fiber and
/// tracers, dt = 0.002.
#[allow(dead_code)]
pub fn config(grid: Grid, sigma_a: f64, with_fiber: bool, tracers: Option<Vec<f64>>) -> StepConfig {
    let ds = 0.5 * grid.h();
    StepConfig {
        grid,
        dt: 0.002,
        kernel: kernel("bkp6").unwrap(),
        domain: DomainConfig::Periodic,
        suspension: Some(SuspensionConfig { params: SuspensionParams { sigma_a, d_t: 5e-3, d_r: 1e-3, beta: 0.3, sigma_b: 0.0, zeta: 0.0 }, closure: Box::new(IsotropicClosure), q0: perturbed_q(&grid, 0.05), imposed_tangent: None }),
        fiber: with_fiber.then(|| FiberConfig { params: FiberParams { e: 1e-3, k: 1.0, beta: 0.0, ds }, points: helix(ds, 30), chains: None, tangent_field: TangentField::Vector, scheme: FiberScheme::Explicit }),
        tracers,
        adaptive: None,
    }
}


/// `Stepper::carried_state` as the borrowed pieces `Stepper::set_state` takes.
#[allow(dead_code)]
pub fn pieces<'a>(carried: &'a [(&'static str, Vec<f64>)]) -> Vec<(&'static str, &'a [f64])> {
    carried.iter().map(|(name, v)| (*name, v.as_slice())).collect()
}
