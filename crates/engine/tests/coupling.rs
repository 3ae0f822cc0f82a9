//! The fiber–suspension coupling against independent answers:
//!
//! - the tangent field `τ = π r_h² S[τ̂ Δs]` of a straight fiber crossing the periodic box carries
//!   exactly `π r_h²` through every plane across it (the kernel's sum over integer shifts is 1),
//!   and a lattice of parallel fibers at spacing 2h gives the uniform field `π r_h²/(2h)² ẑ`
//!   (the kernel's even and odd sums are 1/2 each);
//! - with a uniform imposed `T = ẑẑ`, no flow and no translational diffusion, Q relaxes to the
//!   second moment of the equilibrium `ψ ∝ exp(ξ (p·ẑ)²)`, `ξ = β/(2 D_R)`, of the orientation
//!   Smoluchowski equation with the alignment torque. That ψ is a Bingham distribution, so with
//!   an exact closure the steady state is exact; the closure here is the exact uniaxial Bingham
//!   fourth moment from 1-D quadrature, independent of the closure crate's table.

use activefiber_engine::{Closure, Fiber, QSolver, Stepper, Suspension, SuspensionParams, TangentField};
use activefiber_fiber::FiberParams;
use activefiber_grid::{Grid, HelmholtzSolver, SYM_COMPONENTS};
use activefiber_ib::kernel;
use std::f64::consts::PI;

/// A straight fiber along z through `(x0, y0)` spanning the periodic box, `per_cell` segments
/// per cell: its segment midpoints are evenly spaced with the box's period.
fn straight_fiber(grid: Grid, x0: f64, y0: f64, per_cell: usize, kernel_name: &str, field: TangentField, r_h: f64) -> Fiber {
    let m = per_cell * grid.n();
    let ds = grid.length() / m as f64;
    let x: Vec<f64> = (0..=m).flat_map(|i| [x0, y0, -0.5 * grid.length() + i as f64 * ds]).collect();
    let params = FiberParams { e: 1e-3, k: 1.0, beta: 0.1, ds };
    let mut f = Fiber::new(grid, kernel(kernel_name).unwrap(), params, x, field, r_h).unwrap();
    f.evaluate(None).unwrap();
    f
}

/// `Σ_{i,j} f(i, j, k) h²` for every plane `k` of one component of a field.
fn plane_integrals(grid: &Grid, comp: &[f64]) -> Vec<f64> {
    let n = grid.n();
    let h2 = grid.h() * grid.h();
    (0..n).map(|k| (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| comp[grid.idx(i, j, k)]).sum::<f64>() * h2).collect()
}

#[test]
fn tangent_field_of_a_straight_fiber_carries_pi_rh_squared_through_every_plane() {
    let grid = Grid::new(16, 2.0).unwrap();
    let size = grid.size();
    let r_h = 1.4685 * grid.h();
    for kernel_name in ["bkp6", "peskin4"] {
        for per_cell in [1, 2] {
            // vector spread: the field before squaring is left in `work`
            let mut f = straight_fiber(grid, 0.137, -0.271, per_cell, kernel_name, TangentField::Vector, r_h);
            let (mut t, mut work) = (vec![0.0; 6 * size], vec![0.0; 3 * size]);
            f.tangent_tensor(&mut t, &mut work).unwrap();
            for (d, expect) in [(0, 0.0), (1, 0.0), (2, PI * r_h * r_h)] {
                for (k, v) in plane_integrals(&grid, &work[d * size..(d + 1) * size]).iter().enumerate() {
                    assert!((v - expect).abs() < 1e-13, "{kernel_name}, {per_cell}/cell: ∫τ_{d} over plane {k} = {v}, expected {expect}");
                }
            }
            // tensor spread: T_zz carries the same, the other components nothing
            let mut f = straight_fiber(grid, 0.137, -0.271, per_cell, kernel_name, TangentField::Tensor, r_h);
            f.tangent_tensor(&mut t, &mut work).unwrap();
            for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
                let expect = if (i, j) == (2, 2) { PI * r_h * r_h } else { 0.0 };
                for v in plane_integrals(&grid, &t[c * size..(c + 1) * size]) {
                    assert!((v - expect).abs() < 1e-13, "{kernel_name}: ∫T_{i}{j} over a plane = {v}, expected {expect}");
                }
            }
        }
    }
}

#[test]
fn lattice_of_parallel_fibers_gives_the_uniform_field_of_its_area_fraction() {
    let grid = Grid::new(16, 2.0).unwrap();
    let (n, h, size) = (grid.n(), grid.h(), grid.size());
    let r_h = 1.4685 * h;
    // fibers every 2h in x and y: area fraction π r_h² / (2h)²
    let fraction = PI * r_h * r_h / (4.0 * h * h);
    let (mut vector, mut tensor) = (vec![0.0; 3 * size], vec![0.0; 6 * size]);
    let (mut t, mut work) = (vec![0.0; 6 * size], vec![0.0; 3 * size]);
    for a in 0..n / 2 {
        for b in 0..n / 2 {
            let (x0, y0) = (-1.0 + 0.3 * h + 2.0 * a as f64 * h, -1.0 + 0.85 * h + 2.0 * b as f64 * h);
            let mut f = straight_fiber(grid, x0, y0, 2, "bkp6", TangentField::Vector, r_h);
            f.tangent_tensor(&mut t, &mut work).unwrap();
            vector.iter_mut().zip(&work).for_each(|(s, v)| *s += v);
            let mut f = straight_fiber(grid, x0, y0, 2, "bkp6", TangentField::Tensor, r_h);
            f.tangent_tensor(&mut t, &mut work).unwrap();
            tensor.iter_mut().zip(&t).for_each(|(s, v)| *s += v);
        }
    }
    for p in 0..size {
        assert!(vector[p].abs() < 1e-12 && vector[size + p].abs() < 1e-12);
        assert!((vector[2 * size + p] - fraction).abs() < 1e-12, "τ_z = {} at {p}, expected {fraction}", vector[2 * size + p]);
        for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
            let expect = if (i, j) == (2, 2) { fraction } else { 0.0 };
            assert!((tensor[c * size + p] - expect).abs() < 1e-12, "T_{i}{j} = {} at {p}, expected {expect}", tensor[c * size + p]);
        }
    }
}

/// `<c²>` and `<c⁴>` of `ψ ∝ exp(b c²)` on `c = cos θ ∈ [-1, 1]` by composite Simpson.
fn uniaxial_moments(b: f64) -> (f64, f64) {
    let n = 4000;
    let (mut z, mut m2, mut m4) = (0.0, 0.0, 0.0);
    for i in 0..=n {
        let c = i as f64 / n as f64;
        let w = if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 };
        // shift the exponent by b (b > 0) so large b does not overflow
        let e = w * (b * (c * c - 1.0)).exp();
        z += e;
        m2 += e * c * c;
        m4 += e * c * c * c * c;
    }
    (m2 / z, m4 / z)
}

/// The exact Bingham closure for Q uniaxial about z (`Q = diag(a, a, 1 - 2a)`): the exponent b
/// of `ψ ∝ exp(b c²)` by Newton on `<c²> = Q_zz`, then the transversely isotropic fourth moment.
/// Asserts that every point holds the same uniaxial Q (the test's fields are uniform).
struct UniaxialBingham;

impl UniaxialBingham {
    fn fourth_moment(qzz: f64) -> [[[[f64; 3]; 3]; 3]; 3] {
        let mut b = 0.0;
        for _ in 0..60 {
            let (m2, m4) = uniaxial_moments(b);
            let step = (m2 - qzz) / (m4 - m2 * m2);
            b -= step;
            if step.abs() < 1e-14 {
                break;
            }
        }
        let (m2, m4) = uniaxial_moments(b);
        let (xxxx, xxyy, xxzz) = (0.375 * (1.0 - 2.0 * m2 + m4), 0.125 * (1.0 - 2.0 * m2 + m4), 0.5 * (m2 - m4));
        let mut s = [[[[0.0; 3]; 3]; 3]; 3];
        for (i, si) in s.iter_mut().enumerate() {
            for (j, sj) in si.iter_mut().enumerate() {
                for (k, sk) in sj.iter_mut().enumerate() {
                    for (l, v) in sk.iter_mut().enumerate() {
                        let mut count = [0; 3];
                        for a in [i, j, k, l] {
                            count[a] += 1;
                        }
                        *v = match count {
                            [4, 0, 0] | [0, 4, 0] => xxxx,
                            [0, 0, 4] => m4,
                            [2, 2, 0] => xxyy,
                            [2, 0, 2] | [0, 2, 2] => xxzz,
                            _ => 0.0,
                        };
                    }
                }
            }
        }
        s
    }
}

impl Closure for UniaxialBingham {
    fn contract(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize {
        let size = q.len() / 6;
        let at = |f: &[f64], c: usize, p: usize| f[c * size + p];
        for p in 0..size {
            assert!(at(q, 1, p).abs() < 1e-13 && at(q, 2, p).abs() < 1e-13 && at(q, 4, p).abs() < 1e-13, "Q is not diagonal");
            assert!((at(q, 0, p) - at(q, 3, p)).abs() < 1e-13 && (at(q, 5, p) - at(q, 5, 0)).abs() < 1e-13, "Q is not uniform and uniaxial");
        }
        let s = Self::fourth_moment(at(q, 5, 0));
        for p in 0..size {
            let full = |i: usize, j: usize| {
                let c = SYM_COMPONENTS.iter().position(|&(a, b)| (a, b) == (i.min(j), i.max(j))).unwrap();
                at(a, c, p)
            };
            for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
                let mut v = 0.0;
                for k in 0..3 {
                    for l in 0..3 {
                        v += s[i][j][k][l] * full(k, l);
                    }
                }
                out[c * size + p] = v;
            }
        }
        0
    }
}

#[test]
fn imposed_alignment_relaxes_q_to_the_bingham_equilibrium_of_kinetic_theory() {
    let grid = Grid::new(8, 1.0).unwrap();
    let size = grid.size();
    for (beta, d_r) in [(4.0, 0.5), (1.0, 0.5), (2.0, 0.125)] {
        let xi = beta / (2.0 * d_r);
        let mut q = vec![0.0; 6 * size];
        for c in [0, 3, 5] {
            q[c * size..(c + 1) * size].fill(1.0 / 3.0);
        }
        let params = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r, beta, sigma_b: 0.0, zeta: 0.0 };
        let solver = QSolver::periodic(HelmholtzSolver::new(grid), 0.0);
        let mut suspension = Suspension::new(&grid, params, Box::new(UniaxialBingham), solver, q).unwrap();
        suspension.impose_tangent([0.0, 0.0, 1.0]).unwrap();
        // no fiber and no active stress: nothing drives a flow, so there is no flow solver
        let dt = 0.02;
        let mut st = Stepper::new(grid, dt, Some(suspension), None, None, None).unwrap();
        // forty relaxation times 1/(6 D_R): the initial distance to equilibrium decays below 1e-12
        st.run((40.0 / (6.0 * d_r * dt)) as u64).unwrap();
        let q = st.q().unwrap();
        let (m2, _) = uniaxial_moments(xi);
        let expect = [(1.0 - m2) / 2.0, 0.0, 0.0, (1.0 - m2) / 2.0, 0.0, m2];
        for c in 0..6 {
            assert!((q[c * size] - expect[c]).abs() < 1e-9, "β = {beta}, D_R = {d_r}: Q_{:?} = {}, kinetic theory gives {}", SYM_COMPONENTS[c], q[c * size], expect[c]);
        }
    }
}

#[test]
fn imposed_tangent_and_a_fiber_are_refused_together() {
    let grid = Grid::new(8, 1.0).unwrap();
    let size = grid.size();
    let params = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r: 0.1, beta: 0.1, sigma_b: 0.0, zeta: 0.0 };
    let solver = QSolver::periodic(HelmholtzSolver::new(grid), 0.0);
    let mut q = vec![0.0; 6 * size];
    for c in [0, 3, 5] {
        q[c * size..(c + 1) * size].fill(1.0 / 3.0);
    }
    let mut s = Suspension::new(&grid, params, Box::new(UniaxialBingham), solver, q).unwrap();
    s.impose_tangent([0.0, 0.0, 1.0]).unwrap();
    assert!(s.impose_tangent([f64::NAN, 0.0, 1.0]).is_err());
    let fiber = straight_fiber(grid, 0.0, 0.0, 1, "bkp6", TangentField::Vector, 0.2);
    let flow = Some(activefiber_engine::Flow::Periodic(activefiber_grid::StokesSolver::new(grid)));
    let err = Stepper::new(grid, 0.01, Some(s), flow, Some(fiber), None).err().expect("refused");
    assert!(err.to_string().contains("imposed tangent"), "{err}");
}
