//! The scene's step assembled from its typed configuration: which solvers it forms, and a
//! periodic run resumed from a checkpoint that equals the uninterrupted one bit for bit.

mod common;

use activefiber_engine::{DomainConfig, EngineError, StepConfig, SuspensionConfig};
use activefiber_grid::Grid;
use activefiber_sphere::DomainOptions;
use common::{config, perturbed_q, N};

/// A sphere scene forms the Stokes factor only when something drives a flow: tracers in a
/// passive suspension get the Q factor alone and stay put; an active suspension adds the
/// Stokes factor and moves them.
#[test]
fn tracers_in_a_passive_sphere_get_no_stokes_factor_and_stay_put() {
    let grid = Grid::new(16, 4.0).unwrap();
    let x0 = vec![0.1, -0.2, 0.3, 0.5, 0.3, -0.4];
    let sphere = || DomainConfig::Sphere { options: DomainOptions { radius: 1.0, spacing_h: 1.75, inset_h: -0.45, tikhonov: 0.0, cache_dir: None, ..Default::default() }, nu: 0.1 };
    let mut moved = Vec::new();
    for sigma_a in [0.0, -1.0] {
        let cfg = StepConfig { domain: sphere(), ..config(grid, sigma_a, false, Some(x0.clone())) };
        assert_eq!(cfg.needs_flow(), sigma_a != 0.0);
        let (mut st, factors) = cfg.build().unwrap();
        let names: Vec<&str> = factors.iter().map(|f| f.operator).collect();
        assert_eq!(names, if sigma_a == 0.0 { vec!["helmholtz"] } else { vec!["stokes", "helmholtz"] });
        st.run(5).unwrap();
        let shift = st.tracer_points().unwrap().iter().zip(&x0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        moved.push(shift);
    }
    assert_eq!(moved[0], 0.0, "a passive suspension moves no tracer");
    assert!(moved[1] > 1e-9, "the active suspension moves the tracers ({})", moved[1]);
}

#[test]
fn a_periodic_run_resumed_with_its_carried_state_is_bitwise_the_uninterrupted_one() {
    for with_fiber in [false, true] {
        let grid = Grid::new(N, 2.0).unwrap();
        let (mut full, _) = config(grid, -1.0, with_fiber, None).build().unwrap();
        full.run(6).unwrap();
        let (mut first, _) = config(grid, -1.0, with_fiber, None).build().unwrap();
        first.run(3).unwrap();
        let (q, x, carried) = (first.q().unwrap().to_vec(), first.fiber_points().map(<[f64]>::to_vec), first.carried_state());
        assert_eq!(carried.len(), 1);
        assert_eq!(carried[0].0, "active_force_spectra");
        assert_eq!(carried[0].1.len(), 2 * 3 * N * N * (N / 2 + 1), "three complex spectra of n·n·(n/2 + 1) modes");
        let (mut resumed, _) = config(grid, -1.0, with_fiber, None).build().unwrap();
        resumed.set_state(3, first.time(), Some(&q), x.as_deref(), None, Some(&common::pieces(&carried))).unwrap();
        resumed.run(3).unwrap();
        assert_eq!(resumed.q().unwrap(), full.q().unwrap(), "Q differs after resuming (fiber: {with_fiber})");
        assert_eq!(resumed.fiber_points(), full.fiber_points());
        // the state changed meaningfully
        let q0 = perturbed_q(&grid, 0.05);
        assert!(full.q().unwrap().iter().zip(&q0).any(|(a, b)| (a - b).abs() > 1e-6));
    }
}

#[test]
fn an_imposed_tangent_with_a_fiber_is_refused_before_anything_is_built() {
    let grid = Grid::new(N, 2.0).unwrap();
    let mut cfg = config(grid, -1.0, true, None);
    cfg.suspension.as_mut().unwrap().imposed_tangent = Some([0.0, 0.0, 1.0]);
    assert!(matches!(cfg.build(), Err(EngineError::Conflict(_))));
    let bad_dt = StepConfig { dt: -1.0, ..config(grid, -1.0, false, None) };
    assert!(matches!(bad_dt.build(), Err(EngineError::Parameter { name: "dt", .. })));
    let short_q = StepConfig { suspension: Some(SuspensionConfig { q0: vec![0.0; 7], ..config(grid, -1.0, false, None).suspension.unwrap() }), ..config(grid, -1.0, false, None) };
    assert!(matches!(short_q.build(), Err(EngineError::Length { name: "Q", got: 7, .. })));
}

/// [`config`] with the constraint stress and steric alignment.
fn full_model(grid: Grid, with_fiber: bool) -> StepConfig {
    let mut cfg = config(grid, -1.0, with_fiber, None);
    let p = &mut cfg.suspension.as_mut().unwrap().params;
    (p.sigma_b, p.zeta) = (0.5, 0.5);
    cfg
}

/// A run of 6 steps equals 3 steps, a new stepper set to the carried state, and 3 more.
fn resumes_bitwise_from_the_carried_velocity(cfg: impl Fn() -> StepConfig) {
    let (mut full, _) = cfg().build().unwrap();
    full.run(6).unwrap();
    let (mut first, _) = cfg().build().unwrap();
    first.run(3).unwrap();
    let carried = first.carried_state();
    assert_eq!(carried, [("velocity", first.velocity().to_vec())], "the fixed point's start: the last face velocity");
    let (mut resumed, _) = cfg().build().unwrap();
    resumed.set_state(3, first.time(), first.q(), first.fiber_points(), None, Some(&common::pieces(&carried))).unwrap();
    resumed.run(3).unwrap();
    assert_eq!(resumed.q().unwrap(), full.q().unwrap());
    assert_eq!(resumed.fiber_points(), full.fiber_points());
    // the iterations are counted
    assert!(full.take_flow_iterations().is_some_and(|n| (6..=60).contains(&n)));
}

#[test]
fn a_run_with_the_constraint_stress_carries_its_velocity_and_resumes_bitwise() {
    let grid = Grid::new(N, 2.0).unwrap();
    resumes_bitwise_from_the_carried_velocity(|| full_model(grid, true));
    // a default scene reports no iterations
    let (mut dilute, _) = config(grid, -1.0, true, None).build().unwrap();
    dilute.run(1).unwrap();
    assert_eq!(dilute.take_flow_iterations(), None);
}

#[test]
fn the_full_model_in_a_sphere_carries_its_velocity_and_resumes_bitwise() {
    let grid = Grid::new(N, 4.0).unwrap();
    resumes_bitwise_from_the_carried_velocity(|| {
        let mut cfg = full_model(grid, false);
        cfg.domain = DomainConfig::Sphere { options: activefiber_sphere::DomainOptions { radius: 1.0, spacing_h: 1.75, inset_h: -0.45, tikhonov: 0.0, cache_dir: None, ..Default::default() }, nu: 0.1 };
        cfg
    });
}
