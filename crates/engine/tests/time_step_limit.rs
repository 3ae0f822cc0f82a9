//! The fiber's explicit time-step limit (`activefiber_fiber::euler_time_step_limit`, which scenes
//! are validated against) in the real coupled step: a passive fiber in a periodic Stokes fluid
//! (n = 16, bkp6), `X ← X + Δt S*[L⁻¹ S[F(X)]](X)`, run at a fraction of the limit.
//!
//! Expectations, independent of the limit's constants: the step is forward Euler on the gradient
//! flow `dX/dt = -M ∇E(X)` with the symmetric positive semi-definite mobility `M = S* L⁻¹ S`, so
//! below its linear-stability threshold every step lowers the energy and the fiber relaxes; past
//! it the stiffest mode is amplified every step, grows exponentially until the coordinates
//! overflow, and the engine stops with `EngineError::Blowup` naming the field.
//!
//! The stretching threshold depends on how densely the fiber packs: strands within a kernel
//! width of each other move together, which raises the mobility of the stiffest mode. Measured
//! (one-off scan of this file's scenes, Δs = h/2, K = 1, E = 1e-4; not a committed table):
//! - a coil of radius 2h with turns h/2 apart: stable (energy falling at every step) over 1000
//!   steps at 0.8× and 300 at 1.2× the limit; blow-up at step 174 at 2×, 28 at 3×, 26 at 4×
//!   (Δs = h: 69, 32, 39). A coil of radius 3h blows up at 1.2× (step 294), one of radius 1.5h
//!   with turns h/4 apart already at 1.0× (step 91); all are stable at 0.8×. With the limit's
//!   constant changed to 100 or to 15, the coil test below fails;
//! - an open arc (no strands nearby): stable up to 3×, blow-up at step 246 at 5×, 27 at 8×.
//!
//! So the limit's stretching constant (50, measured in the paper's sphere scene at n = 48–64,
//! where the long fiber packs densely) is what a dense coil needs, and about 3× conservative for
//! an isolated fiber. Bending-limited (open arc, K = 1e-2, E = 1e-2): stable at 0.8× and 2×,
//! blow-up at step 18 at 4× and 14 at 8×.

use activefiber_engine::{local_mobility, EngineError, Fiber, FiberScheme, Flow, Stepper, TangentField};
use activefiber_fiber::{euler_time_step_limit, stretch_stats, FiberParams};
use activefiber_grid::{Grid, StokesSolver};
use activefiber_ib::kernel;

/// Pseudo-random perturbation of 1e-6 h on every coordinate, so that every mode, the unstable
/// ones included, starts from a known amplitude rather than from round-off.
fn perturb(x: Vec<f64>, h: f64) -> Vec<f64> {
    let mut seed = 1u64;
    x.into_iter()
        .map(|v| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            v + 1e-6 * h * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
        })
        .collect()
}

/// A bent planar fiber (an arc of radius 0.4) of `m` segments of length `ds`, stretched by 2%.
fn arc(m: usize, ds: f64, h: f64) -> Vec<f64> {
    let radius = 0.4;
    let x = (0..=m).flat_map(|i| {
        let th = (i as f64 - 0.5 * m as f64) * ds / radius;
        [1.02 * radius * th.sin(), 1.02 * (radius * (1.0 - th.cos()) - 0.3), 0.102]
    });
    perturb(x.collect(), h)
}

/// A coil of radius 2h whose turns are h/2 apart (the strands of neighbouring turns well inside
/// one kernel width), `m` segments of length `ds`, stretched by 2%.
fn coil(m: usize, ds: f64, h: f64) -> Vec<f64> {
    use std::f64::consts::TAU;
    let (radius, pitch) = (2.0 * h, 0.5 * h);
    let turn = ((TAU * radius).powi(2) + pitch * pitch).sqrt();
    let x = (0..=m).flat_map(|i| {
        let th = TAU * (i as f64 - 0.5 * m as f64) * ds / turn;
        [1.02 * radius * th.cos(), 1.02 * radius * th.sin(), 1.02 * pitch * th / TAU]
    });
    perturb(x.collect(), h)
}

struct Outcome {
    /// `Some((step, field, message))` if the run stopped with a blow-up.
    blowup: Option<(u64, &'static str, String)>,
    /// `max |stretch|` (`|X_s| - 1`): largest over the steps that completed, initial and last.
    max_stretch: f64,
    initial_stretch: f64,
    final_stretch: f64,
    /// Steps whose energy exceeded the previous step's, and the first and last energies.
    energy_rises: usize,
    energies: (f64, f64),
}

/// Run the fiber-only periodic scene (n = 16, box 2, h = 1/8) with the fiber `shape(m, ds, h)`
/// at `fraction` of the Euler limit for at most `steps` steps.
fn run(shape: fn(usize, f64, f64) -> Vec<f64>, fraction: f64, k: f64, e: f64, ds_over_h: f64, segments: usize, steps: u64) -> Outcome {
    run_scheme(FiberScheme::Explicit, shape, fraction, k, e, ds_over_h, segments, steps).0
}

/// The fiber-only periodic stepper with `shape` at `fraction` of the Euler limit, by `scheme`.
fn stepper(scheme: FiberScheme, shape: fn(usize, f64, f64) -> Vec<f64>, fraction: f64, k: f64, e: f64, ds_over_h: f64, segments: usize) -> (Stepper, f64) {
    let grid = Grid::new(16, 2.0).unwrap();
    let h = grid.h();
    let params = FiberParams { e, k, beta: 0.0, ds: ds_over_h * h };
    let x = shape(segments, params.ds, h);
    let st0 = stretch_stats(&x, params.ds).unwrap();
    let initial_stretch = st0.max.abs().max(st0.min.abs());
    let bkp6 = kernel("bkp6").unwrap();
    let mut fiber = Fiber::new(grid, bkp6, params, x, TangentField::Vector, 1.4685 * h).unwrap();
    if scheme.is_implicit() {
        fiber.use_scheme(scheme, Some(local_mobility(bkp6, h).unwrap())).unwrap();
    }
    let dt = fraction * euler_time_step_limit(h, k, e).dt();
    (Stepper::new(grid, dt, None, Some(Flow::Periodic(StokesSolver::new(grid))), Some(fiber), None).unwrap(), initial_stretch)
}

/// [`run`] by `scheme`; also returns the final fiber points.
#[allow(clippy::too_many_arguments)]
fn run_scheme(scheme: FiberScheme, shape: fn(usize, f64, f64) -> Vec<f64>, fraction: f64, k: f64, e: f64, ds_over_h: f64, segments: usize, steps: u64) -> (Outcome, Vec<f64>) {
    let (mut st, initial_stretch) = stepper(scheme, shape, fraction, k, e, ds_over_h, segments);
    let mut out = Outcome { blowup: None, max_stretch: 0.0, initial_stretch, final_stretch: initial_stretch, energy_rises: 0, energies: (f64::NAN, f64::NAN) };
    let mut previous = f64::INFINITY;
    for _ in 0..steps {
        match st.run(1) {
            Ok(()) => {}
            Err(err @ EngineError::Blowup { .. }) => {
                let EngineError::Blowup { step, field, .. } = err else { unreachable!() };
                out.blowup = Some((step, field, err.to_string()));
                return (out, Vec::new());
            }
            Err(err) => panic!("unexpected error: {err}"),
        }
        let fiber = st.fiber().unwrap();
        let energy = fiber.energy().total();
        out.energy_rises += (energy > previous) as usize;
        previous = energy;
        if out.energies.0.is_nan() {
            out.energies.0 = energy;
        }
        out.energies.1 = energy;
        let s = fiber.stretch().unwrap();
        out.final_stretch = s.max.abs().max(s.min.abs());
        out.max_stretch = out.max_stretch.max(out.final_stretch);
    }
    (out, st.fiber_points().unwrap().to_vec())
}

/// Below the limit: 300 steps complete, the energy falls at every step, the stretch stays bounded.
fn assert_stable(name: &str, o: &Outcome, stretch_bound: f64) {
    eprintln!("{name}, 0.8x: energy {:.4e} -> {:.4e} ({} rises), |stretch| {:.2e} initially, max {:.2e}, final {:.2e}", o.energies.0, o.energies.1, o.energy_rises, o.initial_stretch, o.max_stretch, o.final_stretch);
    if let Some((step, field, msg)) = &o.blowup {
        panic!("{name}: blew up at step {step} ({field}): {msg}");
    }
    assert_eq!(o.energy_rises, 0, "{name}: the energy rose in {} steps", o.energy_rises);
    assert!(o.energies.1 < o.energies.0, "{name}: the energy did not fall: {:?}", o.energies);
    assert!(o.max_stretch <= stretch_bound, "{name}: max |stretch| {} > {stretch_bound}", o.max_stretch);
}

/// Well past the limit: the engine reports the blow-up, naming the field, within 300 steps,
/// after the stretch has grown past 1 (a segment twice its rest length).
fn assert_blows_up(name: &str, fraction: f64, o: &Outcome) {
    let Some((step, field, msg)) = &o.blowup else {
        panic!("{name}: no blow-up in 300 steps (max |stretch| {:.3e})", o.max_stretch);
    };
    eprintln!("{name}, {fraction}x: max |stretch| {:.2e} before: {msg}", o.max_stretch);
    assert!(*field == "fiber" || *field == "u", "{name}: field {field}");
    assert!(msg.contains(&format!("the {field} field became non-finite or unbounded at step {step}")) && msg.contains("blew up"), "{name}: {msg}");
    assert!(o.max_stretch > 1.0, "{name}: stretch before the blow-up only {:.3e}", o.max_stretch);
}

#[test]
fn stretching_limited_dense_coil_is_stable_at_0_8_of_the_limit_and_blows_up_at_3_times_it() {
    let (k, e) = (1.0, 1e-4);
    let lim = euler_time_step_limit(2.0 / 16.0, k, e);
    assert!(lim.stretching < lim.bending, "the scene must be stretching-limited");
    for (ds_over_h, segments) in [(0.5, 100), (1.0, 50)] {
        let name = format!("stretching-limited coil, ds = {ds_over_h} h");
        let stable = run(coil, 0.8, k, e, ds_over_h, segments, 300);
        // Bounded by its initial value (the 2% stretch, less the chord's shortening on the
        // curved coil); relaxes by more than a factor 2 (measured: 0.0174 -> 0.0030 for ds = h/2,
        // 0.0094 -> 0.0029 for ds = h; the curved coil's bending forces keep a residual stretch).
        assert_stable(&name, &stable, stable.initial_stretch);
        assert!(stable.final_stretch < 0.5 * stable.initial_stretch, "{name}: the stretch did not relax: {} -> {}", stable.initial_stretch, stable.final_stretch);
        // Measured: the fiber field blows up at step 28 (ds = h/2) and 32 (ds = h).
        assert_blows_up(&name, 3.0, &run(coil, 3.0, k, e, ds_over_h, segments, 300));
    }
}

#[test]
fn bending_limited_fiber_is_stable_at_0_8_of_the_limit_and_blows_up_at_8_times_it() {
    let (k, e) = (1e-2, 1e-2);
    let lim = euler_time_step_limit(2.0 / 16.0, k, e);
    assert!(lim.bending < lim.stretching, "the scene must be bending-limited");
    let name = "bending-limited arc, ds = h/2";
    let stable = run(arc, 0.8, k, e, 0.5, 30, 300);
    // With K this small the fiber shortens while it straightens (measured: stretch down to
    // -0.57, then back to -0.38 by step 300); bounded by 1 (no segment collapses or doubles).
    assert_stable(name, &stable, 1.0);
    // Measured: the fiber field blows up at step 14.
    assert_blows_up(name, 8.0, &run(arc, 8.0, k, e, 0.5, 30, 300));
}

#[test]
fn a_fiber_far_outside_every_scale_of_the_scene_is_reported_as_a_blow_up() {
    // A fiber blowing up can grow to ~1e18 while staying finite; the kernel then holds it in one
    // cell and it moves rigidly, so the non-finite check alone would let the run go on.
    let grid = Grid::new(16, 2.0).unwrap();
    let h = grid.h();
    let params = FiberParams { e: 1e-2, k: 1e-2, beta: 0.0, ds: 0.5 * h };
    let x = arc(30, params.ds, h);
    let fiber = Fiber::new(grid, kernel("bkp6").unwrap(), params, x.clone(), TangentField::Vector, 1.4685 * h).unwrap();
    let mut st = Stepper::new(grid, 1e-4, None, Some(Flow::Periodic(StokesSolver::new(grid))), Some(fiber), None).unwrap();
    let far: Vec<f64> = x.iter().map(|v| v * 1e12).collect();
    st.set_state(0, 0.0, None, Some(&far), None, None).unwrap();
    let err = st.run(1).expect_err("a fiber 1e12 box sides away has blown up");
    assert!(matches!(err, EngineError::Blowup { step: 1, field: "fiber", .. }), "{err}");
}

/// The implicit scheme (docs/fiber.md, "Time schemes") on the scenes that blow up explicitly at
/// 3× (dense coil, stretching) and 8× (arc, bending) the limit: at 10× and 30× every step
/// completes and the stretch relaxes. Measured: the coil's stretch falls from 0.0174 to 0.0028
/// (10×) and 0.0047 (30×) at ds = h/2, from 0.0094 to 0.0026 and 0.0018 at ds = h.
#[test]
fn implicit_scheme_is_stable_at_ten_and_thirty_times_the_explicit_limit() {
    assert_local_scheme_is_stable(FiberScheme::Implicit, &[10.0, 30.0]);
}

/// The SBDF2 scheme on the same scenes, at 3× (where forward Euler blows up) and 5× the limit.
/// Its stability is narrower than the first-order step's (true over local mobility below 4/3
/// instead of 2, `activefiber_fiber::Sbdf2Step`), and the dense coil is where the true mobility
/// exceeds the line's most. Measured: at 8× (ds = h/2) the coil's stretch grows from 0.017 to
/// 0.087 within 300 steps (no blow-up), at 10× to 0.091; 3× and 5× relax it to 0.0033 and
/// 0.0037. So `SBDF2_STRETCH` is 4× the explicit constant.
#[test]
fn sbdf2_scheme_is_stable_at_three_and_five_times_the_explicit_limit() {
    assert_local_scheme_is_stable(FiberScheme::Sbdf2, &[3.0, 5.0]);
}

fn assert_local_scheme_is_stable(scheme: FiberScheme, fractions: &[f64]) {
    for &fraction in fractions {
        for (ds_over_h, segments) in [(0.5, 100), (1.0, 50)] {
            let name = format!("{scheme:?} coil, ds = {ds_over_h} h, {fraction}x");
            let (o, _) = run_scheme(scheme, coil, fraction, 1.0, 1e-4, ds_over_h, segments, 300);
            eprintln!("{name}: |stretch| {:.2e} -> {:.2e} (max {:.2e}), energy {:.3e} -> {:.3e}", o.initial_stretch, o.final_stretch, o.max_stretch, o.energies.0, o.energies.1);
            assert!(o.blowup.is_none(), "{name}: {:?}", o.blowup);
            assert!(o.max_stretch <= o.initial_stretch, "{name}: stretch grew to {}", o.max_stretch);
            assert!(o.final_stretch < 0.5 * o.initial_stretch, "{name}: the stretch did not relax");
            assert!(o.energies.1 < o.energies.0, "{name}: the energy did not fall: {:?}", o.energies);
        }
        let name = format!("{scheme:?} bending-limited arc, {fraction}x");
        let (o, _) = run_scheme(scheme, arc, fraction, 1e-2, 1e-2, 0.5, 30, 300);
        assert!(o.blowup.is_none(), "{name}: {:?}", o.blowup);
        assert!(o.max_stretch <= 1.0 && o.energies.1 < o.energies.0, "{name}: stretch {}, energies {:?}", o.max_stretch, o.energies);
    }
}

/// The implicit scheme is consistent and first order: over a fixed time, its distance to a
/// fine explicit reference halves when dt halves (ratio in [1.6, 2.5]).
#[test]
fn implicit_scheme_converges_at_first_order_to_the_explicit_reference() {
    let (k, e, ds_over_h, segments) = (1.0, 1e-4, 0.5, 100);
    // 0.8 of the limit for 40 steps: the time span of every run below
    let steps_at = |fraction: f64| (40.0 * 0.8 / fraction).round() as u64;
    let (_, reference) = run_scheme(FiberScheme::Explicit, coil, 0.05, k, e, ds_over_h, segments, steps_at(0.05));
    let error = |scheme, fraction| {
        let (o, x) = run_scheme(scheme, coil, fraction, k, e, ds_over_h, segments, steps_at(fraction));
        assert!(o.blowup.is_none());
        x.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
    };
    let (coarse, fine) = (error(FiberScheme::Implicit, 0.8), error(FiberScheme::Implicit, 0.4));
    let ratio = coarse / fine;
    // Measured: 4.07e-3 and 2.03e-3 (ratio 2.01); forward Euler at the same dt is 5.3e-5 and
    // 1.9e-5: the implicit step trades the transient of the stiff stretching modes (here the
    // whole motion: a 2% stretch relaxing) for stability, which is what the work-precision
    // study in benchmarks/ weighs on the paper's scene.
    eprintln!("implicit: max |X - X_ref| = {coarse:.3e} at 0.8x, {fine:.3e} at 0.4x");
    assert!((1.6..2.5).contains(&ratio), "error ratio {ratio} for dt halved");
}

/// The SBDF2 scheme is second order: over a fixed time, its distance to the explicit reference
/// (Richardson-extrapolated from 0.05 and 0.025 of the limit, so second-order accurate) falls
/// with dt = 0.5, 0.25, 0.125 and 0.0625 of the limit with log-log slopes between successive dt
/// that rise towards 2, the last in [1.8, 2.2] (measured: 1.66, 1.80, 1.89; the stiff
/// stretching transient of the coil is not yet resolved at the larger dt), and at 0.5× it is
/// below a quarter of the first-order scheme's error (measured: 3.7e-4).
#[test]
fn sbdf2_scheme_converges_at_second_order_to_the_explicit_reference() {
    let (k, e, ds_over_h, segments) = (1.0, 1e-4, 0.5, 100);
    let span = 32.0; // in units of the explicit limit: 40 steps of 0.8
    let points = |scheme, fraction: f64| {
        let (o, x) = run_scheme(scheme, coil, fraction, k, e, ds_over_h, segments, (span / fraction).round() as u64);
        assert!(o.blowup.is_none(), "{scheme:?} at {fraction}x: {:?}", o.blowup);
        x
    };
    let (coarse, fine) = (points(FiberScheme::Explicit, 0.05), points(FiberScheme::Explicit, 0.025));
    let reference: Vec<f64> = fine.iter().zip(&coarse).map(|(f, c)| 2.0 * f - c).collect();
    let error = |scheme, fraction| points(scheme, fraction).iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let fractions = [0.5, 0.25, 0.125, 0.0625];
    let errors: Vec<f64> = fractions.iter().map(|&f| error(FiberScheme::Sbdf2, f)).collect();
    let reference_error = fine.iter().zip(&reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    eprintln!("sbdf2: max |X - X_ref| {errors:?} at {fractions:?}x (explicit at 0.025x: {reference_error:.3e})");
    let (lx, ly): (Vec<f64>, Vec<f64>) = fractions.iter().zip(&errors).map(|(f, e)| (f.ln(), e.ln())).unzip();
    let slopes: Vec<f64> = ly.windows(2).zip(lx.windows(2)).map(|(y, x)| (y[0] - y[1]) / (x[0] - x[1])).collect();
    eprintln!("local slopes {slopes:?}");
    assert!(slopes.windows(2).all(|s| s[1] > s[0]), "slopes {slopes:?} do not rise towards the order");
    assert!((1.8..2.2).contains(&slopes[2]), "log-log slope {} at the finest dt (errors {errors:?})", slopes[2]);
    let implicit = error(FiberScheme::Implicit, 0.5);
    eprintln!("implicit at 0.5x: {implicit:.3e}");
    assert!(errors[0] < 0.25 * implicit, "sbdf2 {} against implicit {implicit} at 0.5x", errors[0]);
}

/// The adaptive step (`activefiber_engine::AdaptiveConfig`) on the dense coil that blows up at
/// 3× the limit: with a ladder down to 3/4 of it, the stretch control rejects the growing
/// steps and 300 steps of 3× complete with the stretch bounded by its initial value; with a
/// one-level ladder the steps over the tolerance are accepted, counted, and the coil blows up.
#[test]
fn the_adaptive_step_holds_the_coil_at_three_times_the_limit_that_blows_it_up() {
    use activefiber_engine::AdaptiveConfig;
    let (k, e, ds_over_h, segments) = (1.0, 1e-4, 0.5, 100);
    // above the first step's relaxation of the coil's 2% stretch (0.016 at 3/4 of the limit)
    let cfg = AdaptiveConfig { levels: 3, cfl: 0.5, max_dstretch: 0.02 };
    let (mut st, initial) = stepper(FiberScheme::Explicit, coil, 3.0, k, e, ds_over_h, segments);
    st.use_adaptive(cfg).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..300 {
        st.run(1).unwrap();
        let s = st.fiber().unwrap().stretch().unwrap();
        worst = worst.max(s.max.abs().max(s.min.abs()));
    }
    let report = st.take_adaptive().unwrap();
    eprintln!("adaptive coil at 3x: {} substeps, {} rejected, smallest dt {:.3e}, |stretch| {initial:.3e} -> max {worst:.3e}", report.accepted, report.rejected, report.dt_min);
    assert!(worst <= initial, "stretch grew to {worst} (initially {initial})");
    assert!(report.rejected > 0 && report.accepted >= 300 && report.forced == 0, "{report:?}");
    assert!((st.time() - 300.0 * st.dt()).abs() < 1e-9 * st.time(), "t = {} after 300 steps of {}", st.time(), st.dt());

    let (mut one_level, _) = stepper(FiberScheme::Explicit, coil, 3.0, k, e, ds_over_h, segments);
    one_level.use_adaptive(AdaptiveConfig { levels: 1, ..cfg }).unwrap();
    let mut forced = 0;
    let err = loop {
        match one_level.run(1) {
            Ok(()) => forced += one_level.take_adaptive().unwrap().forced,
            Err(e) => break e,
        }
    };
    assert!(matches!(err, EngineError::Blowup { field: "fiber", .. }), "{err}");
    assert!(forced > 0, "the steps over the tolerance before the blow-up are counted");
}

/// SBDF2's history is state: a stepper restored at step 5 from the points and the carried state
/// continues bitwise as the uninterrupted one; restored without the carried state it restarts
/// with the first-order step and differs.
#[test]
fn sbdf2_resumes_bitwise_from_its_carried_history() {
    let (k, e, ds_over_h, segments) = (1.0, 1e-4, 0.5, 100);
    let (mut full, _) = stepper(FiberScheme::Sbdf2, coil, 2.0, k, e, ds_over_h, segments);
    full.run(5).unwrap();
    let (x5, carried) = (full.fiber_points().unwrap().to_vec(), full.carried_state());
    assert_eq!(carried.len(), 1);
    assert_eq!((carried[0].0, carried[0].1.len()), ("fiber_history", 6 * (segments + 1) + 1), "increment, velocity and step of the history");
    full.run(5).unwrap();
    let resumed = |carried: Option<&[(&str, &[f64])]>| {
        let (mut st, _) = stepper(FiberScheme::Sbdf2, coil, 2.0, k, e, ds_over_h, segments);
        st.set_state(5, 5.0 * st.dt(), None, Some(&x5), None, carried).unwrap();
        st.run(5).unwrap();
        st.fiber_points().unwrap().to_vec()
    };
    let pieces: Vec<(&str, &[f64])> = carried.iter().map(|(name, v)| (*name, v.as_slice())).collect();
    assert_eq!(resumed(Some(&pieces)), full.fiber_points().unwrap());
    assert_ne!(resumed(None), full.fiber_points().unwrap());
}
