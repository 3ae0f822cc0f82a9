//! The adaptive step ([`activefiber_engine::AdaptiveConfig`]) on the small periodic scene of
//! `common::config` (active suspension, helical fiber, tracers): transparent when nothing is
//! rejected, exact when a step is undone, and resumed bitwise with the controller's state.

mod common;

use activefiber_engine::{AdaptiveConfig, Stepper, StepConfig};
use activefiber_grid::Grid;
use common::{config, N};

fn scene(dt: f64) -> StepConfig {
    let grid = Grid::new(N, 2.0).unwrap();
    StepConfig { dt, tracers: Some(vec![0.1, -0.2, 0.3, 0.5, 0.5, -0.4]), ..config(grid, -1.0, true, None) }
}

fn build(dt: f64, adaptive: Option<AdaptiveConfig>) -> Stepper {
    StepConfig { adaptive, ..scene(dt) }.build().unwrap().0
}

fn assert_same_state(a: &Stepper, b: &Stepper, what: &str) {
    assert_eq!(a.q().unwrap(), b.q().unwrap(), "Q differs: {what}");
    assert_eq!(a.fiber_points(), b.fiber_points(), "fiber differs: {what}");
    assert_eq!(a.tracer_points(), b.tracer_points(), "tracers differ: {what}");
}

const LOOSE: AdaptiveConfig = AdaptiveConfig { levels: 3, cfl: 1e9, max_dstretch: 1e9 };
const DT: f64 = 0.02;

/// The CFL tolerance that the first half step meets with ratio 0.7 (the full step: 1.4).
fn tight_cfl() -> AdaptiveConfig {
    let mut probe = build(DT / 2.0, None);
    probe.run(1).unwrap();
    let umax = probe.velocity().iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let h = 2.0 / N as f64;
    AdaptiveConfig { levels: 2, cfl: umax * (DT / 2.0) / h / 0.7, max_dstretch: 1e9 }
}

#[test]
fn with_nothing_rejected_the_adaptive_run_is_the_fixed_step_run() {
    let (mut fixed, mut adaptive) = (build(DT, None), build(DT, Some(LOOSE)));
    fixed.run(5).unwrap();
    adaptive.run(5).unwrap();
    assert_same_state(&fixed, &adaptive, "loose tolerances");
    assert_eq!((fixed.step_index(), fixed.time()), (adaptive.step_index(), adaptive.time()));
    let r = adaptive.take_adaptive().unwrap();
    assert_eq!((r.accepted, r.rejected, r.dt, r.dt_min), (5, 0, DT, DT));
    assert!(fixed.take_adaptive().is_none());
}

#[test]
fn a_rejected_step_is_undone_exactly_and_retried_at_half_the_step() {
    // The full step's CFL number is 1.4 of the tolerance: the first substep is rejected, and
    // the half steps (ratio about 0.7, too high to grow back) carry on. Undoing restores Q, the
    // fiber, the tracers and the carried force spectra exactly, so the run is bitwise the fixed
    // run of DT/2 with twice the steps.
    let mut adaptive = build(DT, Some(tight_cfl()));
    adaptive.run(4).unwrap();
    let mut half = build(DT / 2.0, None);
    half.run(8).unwrap();
    assert_same_state(&adaptive, &half, "after one rejection");
    let r = adaptive.take_adaptive().unwrap();
    assert_eq!((r.accepted, r.rejected, r.dt, r.dt_min), (8, 1, DT / 2.0, DT / 2.0));
    assert_eq!(adaptive.step_index(), 4);
    assert!((adaptive.time() - 4.0 * DT).abs() < 1e-15);
}

#[test]
fn a_resumed_adaptive_run_keeps_its_level_and_is_bitwise_the_uninterrupted_one() {
    let cfg = tight_cfl();
    let mut full = build(DT, Some(cfg));
    full.run(6).unwrap();
    let mut first = build(DT, Some(cfg));
    first.run(3).unwrap();
    let carried = first.carried_state();
    let names: Vec<&str> = carried.iter().map(|(name, _)| *name).collect();
    assert_eq!(names, ["active_force_spectra", "adaptive_step"]);
    assert_eq!(carried[0].1.len(), 2 * 3 * N * N * (N / 2 + 1), "three complex spectra of n·n·(n/2 + 1) modes");
    assert_eq!(carried[1].1.len(), 2, "level and calm count");
    assert_eq!(carried[1].1[0], 1.0, "the half step's level");
    let mut resumed = build(DT, Some(cfg));
    resumed.set_state(3, first.time(), first.q(), first.fiber_points(), first.tracer_points(), Some(&common::pieces(&carried))).unwrap();
    resumed.run(3).unwrap();
    assert_same_state(&full, &resumed, "resumed at step 3");
    // at the saved level, the resumed run rejects nothing (from level 0 it would reject once)
    assert_eq!(resumed.take_adaptive().unwrap().rejected, 0);
    // a carried state without the controller's piece, or with a piece this scene does not
    // carry, is refused, and the stepper is left as it was
    let mut bad = build(DT, Some(cfg));
    let before = bad.q().unwrap().to_vec();
    assert!(bad.set_state(3, 0.06, Some(&vec![0.5; before.len()]), None, None, Some(&common::pieces(&carried[..1]))).is_err());
    let mut extra = common::pieces(&carried);
    extra.push(("velocity", &before[..3]));
    assert!(bad.set_state(3, 0.06, None, None, None, Some(&extra)).is_err());
    assert_eq!((bad.step_index(), bad.q().unwrap()), (0, before.as_slice()));
}
