//! The fiber and tracers in the coupled step, periodic box.

mod common;

use common::IsotropicClosure;
use activefiber_engine::{Fiber, Flow, Mover, QSolver, Stepper, Suspension, SuspensionParams, TangentField};
use activefiber_fiber::FiberParams;
use activefiber_grid::{Grid, HelmholtzSolver, StokesSolver};
use activefiber_ib::kernel;


/// A bent planar fiber (an arc of a circle) of `m` segments of length `ds`.
fn arc(m: usize, ds: f64, radius: f64) -> Vec<f64> {
    (0..=m).flat_map(|i| {
        let th = i as f64 * ds / radius - 0.5 * m as f64 * ds / radius;
        [radius * th.sin(), radius * (1.0 - th.cos()) - 0.3, 0.1]
    }).collect()
}

#[test]
fn test_passive_fiber_in_passive_fluid_loses_energy_monotonically() {
    let grid = Grid::new(16, 2.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let ds = 0.5 * grid.h();
    let params = FiberParams { e: 1e-2, k: 1.0, beta: 0.0, ds };
    // slightly stretched as well as bent
    let x: Vec<f64> = arc(30, ds, 0.4).iter().map(|v| v * 1.02).collect();
    let fiber = Fiber::new(grid, k, params, x, TangentField::Vector, 1.4685 * grid.h()).unwrap();
    let flow = Some(Flow::Periodic(StokesSolver::new(grid)));
    let mut st = Stepper::new(grid, 0.01, None, flow, Some(fiber), None).unwrap();
    let mut energies = Vec::new();
    for _ in 0..200 {
        st.run(1).unwrap();
        energies.push(st.fiber().unwrap().energy().total());
    }
    for w in energies.windows(2) {
        assert!(w[1] <= w[0], "energy rose: {energies:?}");
    }
    assert!(energies[199] < 0.8 * energies[0], "energy barely relaxed: {} -> {}", energies[0], energies[199]);
}

#[test]
fn test_tracers_in_a_quiescent_suspension_do_not_move() {
    let grid = Grid::new(16, 2.0).unwrap();
    let size = grid.size();
    let mut q = vec![0.0; 6 * size];
    for c in [0, 3, 5] {
        q[c * size..(c + 1) * size].fill(1.0 / 3.0);
    }
    let params = SuspensionParams { sigma_a: -1.0, d_t: 1e-3, d_r: 1e-3, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
    let solver = QSolver::periodic(HelmholtzSolver::new(grid), 1e-3 * 0.05);
    let suspension = Suspension::new(&grid, params, Box::new(IsotropicClosure), solver, q).unwrap();
    let x0: Vec<f64> = (0..60).map(|i| ((i * 7919) % 997) as f64 / 997.0 * 2.0 - 1.0).collect();
    let tracers = Mover::new(grid, kernel("bkp6").unwrap(), x0.clone()).unwrap();
    let flow = Some(Flow::Periodic(StokesSolver::new(grid)));
    let mut st = Stepper::new(grid, 0.05, Some(suspension), flow, None, Some(tracers)).unwrap();
    st.run(20).unwrap();
    let moved = st.tracer_points().unwrap().iter().zip(&x0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved < 1e-14, "tracers moved by {moved}");
}

#[test]
fn test_one_step_moves_the_fiber_by_its_immersed_boundary_mobility_times_its_force() {
    // X¹ = X⁰ + Δt S*[L⁻¹ S[F(X⁰)]](X⁰), composed here from the fiber, ib and grid crates
    use activefiber_fiber::FiberMechanics;
    use activefiber_ib::{Placement, Spreader};
    let grid = Grid::new(16, 2.0).unwrap();
    let k = kernel("bkp6").unwrap();
    let ds = 0.5 * grid.h();
    let params = FiberParams { e: 1e-2, k: 1.0, beta: 0.0, ds };
    let x0: Vec<f64> = arc(30, ds, 0.4).iter().map(|v| v * 1.03).collect();
    let dt = 0.01;
    let fiber = Fiber::new(grid, k, params, x0.clone(), TangentField::Vector, 1.4685 * grid.h()).unwrap();
    let mut st = Stepper::new(grid, dt, None, Some(Flow::Periodic(StokesSolver::new(grid))), Some(fiber), None).unwrap();
    st.run(1).unwrap();
    let mut force = vec![0.0; x0.len()];
    FiberMechanics::new().forces(&x0, None, &params, &mut force).unwrap();
    let mut faces = Spreader::new(grid, k, Placement::Faces);
    faces.set_points(&x0).unwrap();
    let size = grid.size();
    let (mut f, mut u, mut v) = (vec![0.0; 3 * size], vec![0.0; 3 * size], vec![0.0; x0.len()]);
    faces.spread_add(&force, 3, None, &mut f).unwrap();
    StokesSolver::new(grid).solve(&f, &mut u, None).unwrap();
    faces.interpolate(&u, 3, &mut v).unwrap();
    let moved = v.iter().fold(0.0f64, |a, b| a.max((dt * b).abs()));
    assert!(moved > 1e-4, "the bent, stretched fiber should move: {moved}");
    for (i, x) in st.fiber_points().unwrap().iter().enumerate() {
        assert!((x - (x0[i] + dt * v[i])).abs() < 1e-12 * moved, "point coordinate {i}");
    }
}
