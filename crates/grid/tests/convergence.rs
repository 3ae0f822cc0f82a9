//! Second-order convergence of the solvers and operators on smooth periodic manufactured
//! solutions, plus the exact discrete properties (divergence, gradient forces, κ = 0).

use activefiber_grid::{operators, Grid, HelmholtzSolver, NodeKind, StokesSolver};
use std::f64::consts::PI;

type F3 = fn(f64, f64, f64) -> f64;

fn sample(grid: &Grid, kind: NodeKind, f: impl Fn(f64, f64, f64) -> f64) -> Vec<f64> {
    let n = grid.n();
    let mut out = Vec::with_capacity(grid.size());
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                out.push(f(grid.coord(kind, 0, i), grid.coord(kind, 1, j), grid.coord(kind, 2, k)));
            }
        }
    }
    out
}

fn max_err(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Observed orders between successive grids; assert each lies in [1.9, 2.1].
fn assert_second_order(label: &str, errors: &[(usize, f64)]) {
    for w in errors.windows(2) {
        let order = (w[0].1 / w[1].1).ln() / ((w[1].0 as f64) / (w[0].0 as f64)).ln();
        assert!((1.9..=2.1).contains(&order), "{label}: order {order:.3} between n={} and n={} (errors {:?})", w[0].0, w[1].0, errors);
    }
}

const SIZES: [usize; 3] = [24, 48, 96];
const L: f64 = 2.0 * PI;

// A divergence-free velocity and a pressure, with the force f = -Δu + ∇q.
fn ux(x: f64, y: f64, z: f64) -> f64 { x.cos() * y.sin() + (2.0 * z).sin() }
fn uy(x: f64, y: f64, z: f64) -> f64 { -x.sin() * y.cos() + z.cos() }
fn uz(x: f64, y: f64, _z: f64) -> f64 { (x + y).sin() }
fn qq(x: f64, y: f64, z: f64) -> f64 { x.sin() * (2.0 * y).cos() * z.sin() }
fn fx(x: f64, y: f64, z: f64) -> f64 { 2.0 * x.cos() * y.sin() + 4.0 * (2.0 * z).sin() + x.cos() * (2.0 * y).cos() * z.sin() }
fn fy(x: f64, y: f64, z: f64) -> f64 { -2.0 * x.sin() * y.cos() + z.cos() - 2.0 * x.sin() * (2.0 * y).sin() * z.sin() }
fn fz(x: f64, y: f64, z: f64) -> f64 { 2.0 * (x + y).sin() + x.sin() * (2.0 * y).cos() * z.cos() }

fn faces(grid: &Grid, comps: [F3; 3]) -> Vec<f64> {
    let mut v = Vec::new();
    for (d, f) in comps.iter().enumerate() {
        v.extend(sample(grid, NodeKind::Face(d), f));
    }
    v
}

#[test]
fn test_stokes_second_order_convergence_and_zero_divergence() {
    let mut errs_u = Vec::new();
    let mut errs_q = Vec::new();
    for n in SIZES {
        let grid = Grid::new(n, L).unwrap();
        let f = faces(&grid, [fx, fy, fz]);
        let exact_u = faces(&grid, [ux, uy, uz]);
        let exact_q = sample(&grid, NodeKind::Center, qq);
        let mut u = vec![0.0; 3 * grid.size()];
        let mut q = vec![0.0; grid.size()];
        StokesSolver::new(grid).solve(&f, &mut u, Some(&mut q)).unwrap();
        errs_u.push((n, max_err(&u, &exact_u)));
        errs_q.push((n, max_err(&q, &exact_q)));
        let mut div = vec![0.0; grid.size()];
        operators::divergence(&grid, &u, &mut div);
        let umax = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let divmax = div.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(divmax < 1e-12 * umax * n as f64, "discrete divergence {divmax} at n = {n}");
    }
    assert_second_order("stokes velocity", &errs_u);
    assert_second_order("stokes pressure", &errs_q);
}

#[test]
fn test_stokes_of_gradient_force_is_zero_and_mean_force_dropped() {
    let grid = Grid::new(16, 1.3).unwrap();
    let p = sample(&grid, NodeKind::Center, |x, y, z| (x * 3.0).sin() * (4.0 * y + z).cos() + x * 0.0);
    let mut f = vec![0.0; 3 * grid.size()];
    operators::gradient(&grid, &p, &mut f);
    // a uniform force is the mean mode: dropped by the periodic convention
    for v in f.iter_mut().take(grid.size()) {
        *v += 5.0;
    }
    let mut u = vec![1.0; 3 * grid.size()];
    let mut q = vec![0.0; grid.size()];
    StokesSolver::new(grid).solve(&f, &mut u, Some(&mut q)).unwrap();
    let umax = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(umax < 1e-12, "velocity of a gradient force: {umax}");
    let pmean = p.iter().sum::<f64>() / p.len() as f64;
    let perr = q.iter().zip(&p).map(|(a, b)| (a - (b - pmean)).abs()).fold(0.0, f64::max);
    assert!(perr < 1e-11, "pressure of a gradient force: {perr}");
}

fn phi(x: f64, y: f64, z: f64) -> f64 { (x.sin() + y.cos()).exp() * z.sin() }
fn lap_phi(x: f64, y: f64, z: f64) -> f64 {
    let (a, b, c) = (x.sin().exp(), y.cos().exp(), z.sin());
    let a2 = (x.cos().powi(2) - x.sin()) * a;
    let b2 = (y.sin().powi(2) - y.cos()) * b;
    a2 * b * c + a * b2 * c - a * b * c
}

#[test]
fn test_helmholtz_second_order_convergence_many_fields() {
    let kappa = 0.3;
    let mut errs = Vec::new();
    for n in SIZES {
        let grid = Grid::new(n, L).unwrap();
        let one = sample(&grid, NodeKind::Center, |x, y, z| phi(x, y, z) - kappa * lap_phi(x, y, z));
        let exact = sample(&grid, NodeKind::Center, phi);
        // two stacked fields: φ and 2φ
        let mut g = one.clone();
        g.extend(one.iter().map(|v| 2.0 * v));
        let mut out = vec![0.0; g.len()];
        HelmholtzSolver::new(grid).solve(&g, kappa, &mut out).unwrap();
        let s = grid.size();
        let e2: Vec<f64> = exact.iter().map(|v| 2.0 * v).collect();
        errs.push((n, max_err(&out[..s], &exact).max(0.5 * max_err(&out[s..], &e2))));
    }
    assert_second_order("helmholtz", &errs);
}

#[test]
fn test_helmholtz_kappa_zero_is_identity_and_negative_kappa_refused() {
    let grid = Grid::new(8, 1.0).unwrap();
    let g: Vec<f64> = (0..grid.size()).map(|i| ((i * 37) % 11) as f64 - 4.0).collect();
    let mut out = vec![0.0; g.len()];
    let mut solver = HelmholtzSolver::new(grid);
    solver.solve(&g, 0.0, &mut out).unwrap();
    assert!(max_err(&g, &out) < 1e-13);
    assert!(solver.solve(&g, -1.0, &mut out).is_err());
}

#[test]
fn test_helmholtz_inverts_the_discrete_operator_exactly() {
    let grid = Grid::new(16, 2.0).unwrap();
    let g: Vec<f64> = (0..grid.size()).map(|i| (i as f64 * 0.37).sin()).collect();
    let kappa = 0.05;
    let mut phi = vec![0.0; g.len()];
    HelmholtzSolver::new(grid).solve(&g, kappa, &mut phi).unwrap();
    let mut lap = vec![0.0; g.len()];
    operators::laplacian(&grid, &phi, &mut lap);
    let resid: Vec<f64> = phi.iter().zip(&lap).map(|(p, l)| p - kappa * l).collect();
    assert!(max_err(&resid, &g) < 1e-11);
}

// Operators on manufactured fields.
fn s1(x: f64, y: f64, z: f64) -> f64 { (x + 2.0 * y).sin() * z.cos() }
fn s2(x: f64, y: f64, z: f64) -> f64 { (x.cos() + y.sin() * z.sin()).exp() }
fn s3(x: f64, y: f64, z: f64) -> f64 { (2.0 * x - z).cos() + y.sin() }

#[test]
fn test_operators_second_order() {
    let mut e_grad = Vec::new();
    let mut e_div = Vec::new();
    let mut e_vg = Vec::new();
    let mut e_tdiv = Vec::new();
    let mut e_adv = Vec::new();
    let comps: [F3; 3] = [s1, s2, s3];
    let h = 1e-5;
    let partial = |f: F3, d: usize, x: f64, y: f64, z: f64| {
        let mut p = [x, y, z];
        let mut m = [x, y, z];
        p[d] += h;
        m[d] -= h;
        (f(p[0], p[1], p[2]) - f(m[0], m[1], m[2])) / (2.0 * h)
    };
    for n in SIZES {
        let grid = Grid::new(n, L).unwrap();
        let size = grid.size();
        // gradient of s2 onto faces
        let p = sample(&grid, NodeKind::Center, s2);
        let mut g = vec![0.0; 3 * size];
        operators::gradient(&grid, &p, &mut g);
        let mut exact = Vec::new();
        for d in 0..3 {
            exact.extend(sample(&grid, NodeKind::Face(d), |x, y, z| partial(s2, d, x, y, z)));
        }
        e_grad.push((n, max_err(&g, &exact)));
        // divergence of a face field
        let u = faces(&grid, comps);
        let mut div = vec![0.0; size];
        operators::divergence(&grid, &u, &mut div);
        let exact = sample(&grid, NodeKind::Center, |x, y, z| (0..3).map(|d| partial(comps[d], d, x, y, z)).sum());
        e_div.push((n, max_err(&div, &exact)));
        // velocity gradient at centres
        let mut vg = vec![0.0; 9 * size];
        operators::velocity_gradient(&grid, &u, &mut vg);
        let mut exact = Vec::new();
        for a in 0..3 {
            for b in 0..3 {
                exact.extend(sample(&grid, NodeKind::Center, |x, y, z| partial(comps[a], b, x, y, z)));
            }
        }
        e_vg.push((n, max_err(&vg, &exact)));
        // tensor divergence: Q_ab = s_{(a+b)%3} * (1 + a) for a symmetric field
        let qf = |a: usize, b: usize, x: f64, y: f64, z: f64| comps[(a + b) % 3](x, y, z) * (1.0 + (a * b) as f64);
        let mut q = Vec::new();
        for &(a, b) in activefiber_grid::SYM_COMPONENTS.iter() {
            q.extend(sample(&grid, NodeKind::Center, |x, y, z| qf(a, b, x, y, z)));
        }
        let mut td = vec![0.0; 3 * size];
        operators::tensor_divergence(&grid, &q, &mut td);
        let mut exact = Vec::new();
        for a in 0..3 {
            exact.extend(sample(&grid, NodeKind::Face(a), |x, y, z| {
                (0..3)
                    .map(|b| {
                        let mut pp = [x, y, z];
                        let mut mm = [x, y, z];
                        pp[b] += h;
                        mm[b] -= h;
                        (qf(a, b, pp[0], pp[1], pp[2]) - qf(a, b, mm[0], mm[1], mm[2])) / (2.0 * h)
                    })
                    .sum()
            }));
        }
        e_tdiv.push((n, max_err(&td, &exact)));
        // advection of two centre fields
        let mut phi2 = sample(&grid, NodeKind::Center, s1);
        phi2.extend(sample(&grid, NodeKind::Center, s3));
        let mut adv = vec![0.0; 2 * size];
        operators::advection(&grid, &u, &phi2, &mut adv);
        let mut exact = Vec::new();
        for f in [s1 as F3, s3 as F3] {
            exact.extend(sample(&grid, NodeKind::Center, |x, y, z| {
                (0..3).map(|d| comps[d](x, y, z) * partial(f, d, x, y, z)).sum()
            }));
        }
        e_adv.push((n, max_err(&adv, &exact)));
    }
    assert_second_order("gradient", &e_grad);
    assert_second_order("divergence", &e_div);
    assert_second_order("velocity gradient", &e_vg);
    assert_second_order("tensor divergence", &e_tdiv);
    assert_second_order("advection", &e_adv);
}

#[test]
fn test_results_do_not_depend_on_thread_count() {
    let grid = Grid::new(16, 1.0).unwrap();
    let f: Vec<f64> = (0..3 * grid.size()).map(|i| ((i * 7919) % 1009) as f64 / 1009.0 - 0.5).collect();
    let solve = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut u = vec![0.0; 3 * grid.size()];
            StokesSolver::new(grid).solve(&f, &mut u, None).unwrap();
            u
        })
    };
    assert_eq!(solve(1), solve(2));
}
