//! The particle stresses of the full Doi-type model (docs/model.md §1.3, §2.5): the constraint
//! stress `σ_b S_B(Q):E` and the steric (Maier–Saupe) tensor `W = Q·Q − S_B(Q):Q` that enters
//! both the Q equation (`4ζ W`) and the stress (`−2 σ_b ζ W`).
//!
//! The constraint stress depends on the velocity being solved for, so the flow is a fixed point
//! `u = T(u) = L⁻¹[f + G u]`, `G v = ∇·(σ_b χ S_B(Q):E(v))`, with `L` the Stokes operator. Q is
//! fixed during the step, so the map is affine and the fixed point is the linear system
//! `(I − K) u = L⁻¹ f` with `K = L⁻¹ G`. It is solved by GMRES started from the previous
//! step's u: the first solve forms the residual `r_0 = T(u_0) − u_0` (the only solve of `f`),
//! every further one applies `K` to a new direction of the Krylov space. Every iterate of the
//! relaxed iteration this replaced (`u_m = u_{m−1} + ω r(u_{m−1})`) lies in the same Krylov
//! space, and GMRES takes the iterate of least residual in it, so it never needs more solves
//! for the same stopping rule; on the benchmark scenes it needs fewer
//! (`benchmarks/results/constraint_stress.md`).
//!
//! The stopping rule and the returned u are those of the relaxed iteration: with `u_k` the
//! GMRES iterate after `k + 1` solves and `r_k` its residual, the step returns
//! `u_k + ω r_k` once `ω |r_k| ≤ 10⁻⁸ |u_k + ω r_k|` (at most 10 solves), with the relaxation
//! `ω` below. `r_k` is known from the Arnoldi relation without a solve, so the last update is
//! free. The relaxation damps the isotropic part of the stress, `S_iso:E = 2E/15`, a viscosity
//! `σ_b/15`: at `Q = I/3` the update contracts the residual by `σ_b sin²(kh/2)/(15 + σ_b)`
//! with `ω = 1/(1 + σ_b/15)`. In the sphere `L` is the constrained (no-slip) solve, and the
//! stresses act inside only, as the active stress (`χ S_B(Q):E`, `χ W`; docs/model.md §2.7):
//! the exterior stays inert. Every direction is a combination of velocities that vanish at the
//! markers, and so is u. There the added viscosity is `σ_b χ/15`, the update's factors at
//! isotropy are `1 − ω(1 + λ σ_b/15)` with λ ∈ [0, 1] the share of a mode's dissipation inside
//! the ball, and `ω = 2/(2 + σ_b/15)` minimizes the largest of them (`σ_b/(30 + σ_b)`).
//!
//! Only `f` is solved with its own round-off once: re-solving `f + G u` for every iterate
//! would carry that round-off into every direction, and where `f` is large against the flow
//! it drives (the sphere's `∇·(χ Q)`, whose jump at the wall the pressure absorbs) that noise
//! alone is a residual far above the tolerance. The inner products are sums over fixed chunks
//! added in order, so the iteration does not depend on the thread count.

use crate::domain::Flow;
use crate::qrhs::sym_index;
use crate::{Closure, EngineError};
use activefiber_grid::{operators, Grid, SYM_COMPONENTS};
use rayon::prelude::*;

/// Relative change of u at which the fixed point is converged.
pub const FLOW_TOLERANCE: f64 = 1e-8;
/// Most Stokes solves of one step's fixed point.
pub const MAX_FLOW_ITERATIONS: usize = 10;
/// Krylov directions kept (one per solve).
const M: usize = MAX_FLOW_ITERATIONS;
/// Values per partial sum of the inner products (fixed: the sums do not depend on the thread count).
const SUM_CHUNK: usize = 4096;

/// `W = Q·Q − S_B(Q):Q` at every centre (6-component structure of arrays). `a` is a work
/// buffer for the copy of Q the closure contracts with (it may project `q`, and then the
/// contraction is repeated with the projected Q). Returns the points projected.
pub fn steric(closure: &dyn Closure, q: &mut [f64], a: &mut [f64], w: &mut [f64]) -> usize {
    a.copy_from_slice(q);
    let projected = closure.contract(q, a, w);
    if projected > 0 {
        a.copy_from_slice(q);
        closure.contract(q, a, w);
    }
    let size = q.len() / 6;
    let q: &[f64] = q;
    w.par_chunks_mut(size).enumerate().for_each(|(c, wc)| {
        let (i, j) = SYM_COMPONENTS[c];
        let qik: [&[f64]; 3] = std::array::from_fn(|k| &q[sym_index(i, k) * size..][..size]);
        let qkj: [&[f64]; 3] = std::array::from_fn(|k| &q[sym_index(k, j) * size..][..size]);
        for p in 0..size {
            wc[p] = qik[0][p] * qkj[0][p] + qik[1][p] * qkj[1][p] + qik[2][p] * qkj[2][p] - wc[p];
        }
    });
    projected
}

/// The work fields of one application of the stress operator.
struct StressWork {
    sigma_b: f64,
    grad_u: Vec<f64>,
    e: Vec<f64>,
    se: Vec<f64>,
    rhs: Vec<f64>,
}

/// The problem of one step: the grid, the closure at this step's Q, χ and the flow solve.
struct Problem<'a> {
    grid: &'a Grid,
    closure: &'a dyn Closure,
    q: &'a mut [f64],
    inside: Option<&'a [bool]>,
    flow: &'a mut Flow,
}

impl StressWork {
    /// `out = L⁻¹[f + G v]` (`f` absent: `L⁻¹ G v`, the linear part); the points projected.
    fn apply(&mut self, p: &mut Problem, v: &[f64], f: Option<&[f64]>, out: &mut [f64]) -> Result<usize, EngineError> {
        let sigma_b = self.sigma_b;
        operators::velocity_gradient(p.grid, v, &mut self.grad_u);
        strain(&self.grad_u, &mut self.e);
        let projected = p.closure.contract(p.q, &self.e, &mut self.se);
        if let Some(inside) = p.inside {
            zero_outside(&mut self.se, inside);
        }
        operators::tensor_divergence(p.grid, &self.se, &mut self.rhs);
        match f {
            Some(f) => self.rhs.par_iter_mut().zip(f).for_each(|(r, fv)| *r = fv + sigma_b * *r),
            None => self.rhs.par_iter_mut().for_each(|r| *r *= sigma_b),
        }
        p.flow.solve(&self.rhs, out)?;
        Ok(projected)
    }
}

/// The fixed point's work buffers (allocated only in a scene with `σ_b ≠ 0`): the stress
/// fields, one velocity and the [`MAX_FLOW_ITERATIONS`] directions of the Krylov basis
/// (`30 + 3 · 11` doubles per cell in all).
pub struct ConstraintFlow {
    work: StressWork,
    next: Vec<f64>,
    /// The orthonormal basis `v_0 … v_{M−1}` of the Krylov space, `M` vectors of `3n³`.
    basis: Vec<f64>,
    /// Partial sums of one inner product, one per [`SUM_CHUNK`] values.
    parts: Vec<f64>,
    /// The relaxation ω of the final update.
    omega: f64,
}

/// What one step's fixed point did.
pub struct FixedPoint {
    pub iterations: usize,
    pub projected: usize,
}

/// `Σ_chunks f(offset, chunk)` over fixed chunks of `x`, in parallel (each call may write its
/// chunk), the partial sums added in order: the same bits for any thread count.
fn chunked_sum(parts: &mut [f64], x: &mut [f64], f: impl Fn(usize, &mut [f64]) -> f64 + Sync) -> f64 {
    x.par_chunks_mut(SUM_CHUNK).zip(parts.par_iter_mut()).enumerate().for_each(|(c, (xc, part))| *part = f(c * SUM_CHUNK, xc));
    parts.iter().sum()
}

/// The small least-squares problem of GMRES on `(I − K)u = b`: the Hessenberg matrix of
/// `I − K` in the basis, its Givens-rotated triangle and right side, and `(u_0, v_i)`.
struct Arnoldi {
    beta: f64,
    h: [[f64; M]; M + 1],
    r: [[f64; M]; M + 1],
    g: [f64; M + 1],
    rotations: [(f64, f64); M],
    u0_sq: f64,
    u0_v: [f64; M],
}

impl Arnoldi {
    fn new(beta: f64, u0_sq: f64, u0_v0: f64) -> Self {
        let mut g = [0.0; M + 1];
        g[0] = beta;
        let mut u0_v = [0.0; M];
        u0_v[0] = u0_v0;
        Arnoldi { beta, h: [[0.0; M]; M + 1], r: [[0.0; M]; M + 1], g, rotations: [(1.0, 0.0); M], u0_sq, u0_v }
    }

    /// Take column `k` of the Hessenberg matrix (`h[0..=k+1]`), and `(u_0, v_{k+1})`.
    fn push(&mut self, k: usize, column: &[f64; M + 1], u0_next: f64) {
        let mut col = *column;
        for (i, &(c, s)) in self.rotations[..k].iter().enumerate() {
            (col[i], col[i + 1]) = (c * col[i] + s * col[i + 1], -s * col[i] + c * col[i + 1]);
        }
        let d = col[k].hypot(col[k + 1]);
        let (c, s) = if d > 0.0 { (col[k] / d, col[k + 1] / d) } else { (1.0, 0.0) };
        self.rotations[k] = (c, s);
        (col[k], col[k + 1]) = (d, 0.0);
        (self.g[k], self.g[k + 1]) = (c * self.g[k], -s * self.g[k]);
        for i in 0..=k + 1 {
            self.h[i][k] = column[i];
            self.r[i][k] = col[i];
        }
        if k + 1 < M {
            self.u0_v[k + 1] = u0_next;
        }
    }

    /// With `k` directions pushed: the coefficients `c` of `u_k + ω r_k = u_0 + Σ_{i≤k} c_i v_i`,
    /// the relative change `ω |r_k| / |u_k + ω r_k|` (|·| from the basis' orthonormality).
    fn update(&self, k: usize, omega: f64) -> ([f64; M], f64) {
        let mut y = [0.0; M];
        for i in (0..k).rev() {
            let tail: f64 = (i + 1..k).map(|j| self.r[i][j] * y[j]).sum();
            y[i] = (self.g[i] - tail) / self.r[i][i];
        }
        let mut c = [0.0; M];
        for i in 0..=k {
            let hy: f64 = (0..k).map(|j| self.h[i][j] * y[j]).sum();
            let e1 = if i == 0 { self.beta } else { 0.0 };
            c[i] = y[i] + omega * (e1 - hy);
        }
        let norm_sq = self.u0_sq + (0..=k).map(|i| 2.0 * c[i] * self.u0_v[i] + c[i] * c[i]).sum::<f64>();
        // u = 0 (no force, no flow) is converged; a NaN is left to the step's finiteness check
        (c, if norm_sq > 0.0 { omega * self.g[k].abs() / norm_sq.sqrt() } else { 0.0 })
    }
}

impl ConstraintFlow {
    /// `inside`: χ at the centres (`None`: the periodic box, χ = 1).
    pub fn new(grid: &Grid, sigma_b: f64, inside: Option<&[bool]>) -> Self {
        let size = grid.size();
        let s = sigma_b / 15.0;
        let omega = if inside.is_some() { 2.0 / (2.0 + s) } else { 1.0 / (1.0 + s) };
        let work = StressWork { sigma_b, grad_u: vec![0.0; 9 * size], e: vec![0.0; 6 * size], se: vec![0.0; 6 * size], rhs: vec![0.0; 3 * size] };
        ConstraintFlow { work, next: vec![0.0; 3 * size], basis: vec![0.0; M * 3 * size], parts: vec![0.0; (3 * size).div_ceil(SUM_CHUNK)], omega }
    }

    /// Solve `−Δu + ∇p = f + ∇·(σ_b χ S_B(Q):E(u))` starting from the `u` given (the previous
    /// step's); `inside` is χ at the centres (`None`: 1 everywhere, the periodic box). Fails
    /// with [`EngineError::NotConverged`] (at step 0: the caller names the step).
    pub fn solve(&mut self, grid: &Grid, closure: &dyn Closure, q: &mut [f64], inside: Option<&[bool]>, flow: &mut Flow, f: &[f64], u: &mut [f64]) -> Result<FixedPoint, EngineError> {
        let omega = self.omega;
        let n3 = u.len();
        let mut problem = Problem { grid, closure, q, inside, flow };
        let ConstraintFlow { work, next, basis, parts, .. } = self;
        let mut projected = work.apply(&mut problem, u, Some(f), next)?;
        // v_0 = r_0 / β with r_0 = T(u_0) − u_0
        let u0: &[f64] = u;
        let v0 = &mut basis[..n3];
        let beta = chunked_sum(parts, v0, |o, v| v.iter_mut().zip(&next[o..]).zip(&u0[o..]).map(|((v, &t), &x)| {
            *v = t - x;
            *v * *v
        }).sum())
        .sqrt();
        let inv = if beta > 0.0 { 1.0 / beta } else { 0.0 };
        let u0_v0 = chunked_sum(parts, v0, |o, v| v.iter_mut().zip(&u0[o..]).map(|(v, &x)| {
            *v *= inv;
            *v * x
        }).sum());
        u0.par_chunks(SUM_CHUNK).zip(parts.par_iter_mut()).for_each(|(x, part)| *part = x.iter().map(|x| x * x).sum());
        let u0_sq: f64 = parts.iter().sum();
        let mut arnoldi = Arnoldi::new(beta, u0_sq, u0_v0);
        let mut change = f64::INFINITY;
        for k in 0..M {
            let (c, ch) = arnoldi.update(k, omega);
            change = ch;
            if change <= FLOW_TOLERANCE {
                combine(u, &basis[..(k + 1) * n3], &c[..=k]);
                return Ok(FixedPoint { iterations: k + 1, projected });
            }
            if k + 1 == M {
                break;
            }
            // v_{k+1} from (I − K) v_k, orthogonalized against v_0 … v_k (modified Gram–Schmidt,
            // each pass subtracting one direction and taking the product with the next)
            let (done, rest) = basis.split_at_mut((k + 1) * n3);
            let vk = &done[k * n3..];
            projected += work.apply(&mut problem, vk, None, next)?;
            let w = &mut rest[..n3];
            let mut column = [0.0; M + 1];
            let v = |i: usize| &done[i * n3..(i + 1) * n3];
            column[0] = chunked_sum(parts, w, |o, w| w.iter_mut().zip(&vk[o..]).zip(&next[o..]).zip(&v(0)[o..]).map(|(((w, &a), &b), &v0)| {
                *w = a - b;
                *w * v0
            }).sum());
            for i in 1..=k + 1 {
                let (hp, prev) = (column[i - 1], v(i - 1));
                let other = (i <= k).then(|| v(i));
                column[i] = chunked_sum(parts, w, |o, w| {
                    let subtract = w.iter_mut().zip(&prev[o..]).map(|(w, &p)| {
                        *w -= hp * p;
                        *w
                    });
                    match other {
                        Some(x) => subtract.zip(&x[o..]).map(|(w, &x)| w * x).sum(),
                        None => subtract.map(|w| w * w).sum(),
                    }
                });
            }
            column[k + 1] = column[k + 1].sqrt();
            let inv = if column[k + 1] > 0.0 { 1.0 / column[k + 1] } else { 0.0 };
            let u0_next = chunked_sum(parts, w, |o, w| w.iter_mut().zip(&u0[o..]).map(|(w, &x)| {
                *w *= inv;
                *w * x
            }).sum());
            arnoldi.push(k, &column, u0_next);
        }
        Err(EngineError::NotConverged { step: 0, iterations: MAX_FLOW_ITERATIONS, change })
    }
}

/// `u += Σ_i c_i v_i` over the first `c.len()` vectors of `basis`.
fn combine(u: &mut [f64], basis: &[f64], c: &[f64]) {
    let n3 = u.len();
    u.par_chunks_mut(SUM_CHUNK).enumerate().for_each(|(chunk, uc)| {
        let o = chunk * SUM_CHUNK;
        for (i, &ci) in c.iter().enumerate() {
            for (x, &v) in uc.iter_mut().zip(&basis[i * n3 + o..]) {
                *x += ci * v;
            }
        }
    });
}

/// `E = (G + Gᵀ)/2` from the 9-component velocity gradient.
pub(crate) fn strain(g: &[f64], e: &mut [f64]) {
    let size = g.len() / 9;
    e.par_chunks_mut(size).enumerate().for_each(|(c, ec)| {
        let (i, j) = SYM_COMPONENTS[c];
        let (gij, gji) = (&g[(3 * i + j) * size..][..size], &g[(3 * j + i) * size..][..size]);
        for p in 0..size {
            ec[p] = 0.5 * (gij[p] + gji[p]);
        }
    });
}

/// Zero a centre field (any number of components) outside the fluid region.
fn zero_outside(field: &mut [f64], inside: &[bool]) {
    field.par_chunks_mut(inside.len()).for_each(|c| {
        for (v, &fluid) in c.iter_mut().zip(inside) {
            if !fluid {
                *v = 0.0;
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use activefiber_grid::StokesSolver;

    const N: usize = 12;

    /// `S:A = (tr A I + 2A)/15 + (Q:A) Q`: the isotropic moment plus a symmetric positive
    /// anisotropic part (`S_ijkl = Q_ij Q_kl`), so the constraint stress is a positive,
    /// direction-dependent viscosity, as the Bingham closure's.
    struct QuadraticClosure;

    impl Closure for QuadraticClosure {
        fn contract(&self, q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize {
            let size = a.len() / 6;
            for p in 0..size {
                let (qp, ap): ([f64; 6], [f64; 6]) = (std::array::from_fn(|c| q[c * size + p]), std::array::from_fn(|c| a[c * size + p]));
                let weight = [1.0, 2.0, 2.0, 1.0, 2.0, 1.0];
                let qa: f64 = (0..6).map(|c| weight[c] * qp[c] * ap[c]).sum();
                let tr = ap[0] + ap[3] + ap[5];
                for c in 0..6 {
                    let diag = if matches!(c, 0 | 3 | 5) { 1.0 } else { 0.0 };
                    out[c * size + p] = (diag * tr + 2.0 * ap[c]) / 15.0 + qa * qp[c];
                }
            }
            0
        }
    }

    /// An ordered Q (order parameter 0.7) whose director turns across the box, and a smooth force.
    fn fields(grid: &Grid) -> (Vec<f64>, Vec<f64>) {
        let size = grid.size();
        let (mut q, mut f) = (vec![0.0; 6 * size], vec![0.0; 3 * size]);
        let tau = std::f64::consts::TAU / N as f64;
        for p in 0..size {
            let (x, y, z) = ((p / (N * N)) as f64 * tau, ((p / N) % N) as f64 * tau, (p % N) as f64 * tau);
            let (theta, phi) = (0.8 * x.sin() + 0.5 * z.cos(), 0.3 + y);
            let d = [theta.cos(), theta.sin() * phi.cos(), theta.sin() * phi.sin()];
            for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
                q[c * size + p] = 0.7 * d[i] * d[j] + if i == j { 0.1 } else { 0.0 };
            }
            f[p] = (y + 2.0 * z).sin();
            f[size + p] = (x - z).cos() + 0.5 * (2.0 * x).sin();
            f[2 * size + p] = (x + y).sin() * z.cos();
        }
        (q, f)
    }

    fn norm(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// The relaxed iteration the Krylov solve replaced, `u_m = u_{m−1} + ω r(u_{m−1})` on the
    /// increments, stopping at `|u_m − u_{m−1}| ≤ tol |u_m|`: its u and its solves.
    fn relaxed(cf: &mut ConstraintFlow, p: &mut Problem, f: &[f64], u: &mut [f64], tol: f64, max: usize) -> (usize, f64) {
        let (omega, mut delta, mut next) = (cf.omega, vec![0.0; u.len()], vec![0.0; u.len()]);
        let mut change = f64::INFINITY;
        for m in 1..=max {
            let first = m == 1;
            cf.work.apply(p, if first { u } else { &delta }, first.then_some(f), &mut next).unwrap();
            for ((d, &nv), uv) in delta.iter_mut().zip(&next).zip(u.iter_mut()) {
                *d = if first { omega * (nv - *uv) } else { omega * nv + (1.0 - omega) * *d };
                *uv += *d;
            }
            change = norm(&delta) / norm(u);
            if change <= tol {
                return (m, change);
            }
        }
        panic!("the relaxed iteration did not reach {tol:e} in {max} solves (change {change:e})");
    }

    #[test]
    fn krylov_fixed_point_reaches_the_relaxed_iterations_velocity_in_fewer_solves() {
        let grid = Grid::new(N, 1.0).unwrap();
        let (q0, f) = fields(&grid);
        for sigma_b in [1.0, 2.0] {
            let mut cf = ConstraintFlow::new(&grid, sigma_b, None);
            let mut flow = Flow::Periodic(StokesSolver::new(grid));
            let mut q = q0.clone();
            let mut u = vec![0.0; 3 * grid.size()];
            let fp = cf.solve(&grid, &QuadraticClosure, &mut q, None, &mut flow, &f, &mut u).unwrap();
            let mut p = Problem { grid: &grid, closure: &QuadraticClosure, q: &mut q, inside: None, flow: &mut flow };
            let mut reference = vec![0.0; u.len()];
            let (solves, _) = relaxed(&mut cf, &mut p, &f, &mut reference, FLOW_TOLERANCE, 40);
            // the same u to the tolerance, and the fixed point's own residual |T(u) − u| below it
            let diff: Vec<f64> = u.iter().zip(&reference).map(|(a, b)| a - b).collect();
            assert!(norm(&diff) <= FLOW_TOLERANCE * norm(&reference), "σ_b = {sigma_b}: |u − u_relaxed| / |u| = {:e}", norm(&diff) / norm(&reference));
            let mut t = vec![0.0; u.len()];
            cf.work.apply(&mut p, &u, Some(&f), &mut t).unwrap();
            let residual: Vec<f64> = t.iter().zip(&u).map(|(a, b)| a - b).collect();
            assert!(norm(&residual) <= FLOW_TOLERANCE * norm(&u), "σ_b = {sigma_b}: residual {:e}", norm(&residual) / norm(&u));
            println!("σ_b = {sigma_b}: {} solves (Krylov) against {solves} (relaxed)", fp.iterations);
            // from rest: 7 against 9 at σ_b = 1, 8 against 11 at σ_b = 2
            assert!(fp.iterations + 2 <= solves, "σ_b = {sigma_b}: {} solves (Krylov) against {solves} (relaxed)", fp.iterations);
        }
    }

    #[test]
    fn krylov_fixed_point_does_not_depend_on_the_thread_count() {
        let grid = Grid::new(N, 1.0).unwrap();
        let (q0, f) = fields(&grid);
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
                let mut cf = ConstraintFlow::new(&grid, 2.0, None);
                let mut flow = Flow::Periodic(StokesSolver::new(grid));
                let (mut q, mut u) = (q0.clone(), vec![0.0; 3 * grid.size()]);
                let fp = cf.solve(&grid, &QuadraticClosure, &mut q, None, &mut flow, &f, &mut u).unwrap();
                (fp.iterations, u)
            })
        };
        assert_eq!(run(1), run(2));
    }

    #[test]
    fn no_force_and_no_flow_is_converged_at_the_first_solve() {
        let grid = Grid::new(N, 1.0).unwrap();
        let (mut q, _) = fields(&grid);
        let mut cf = ConstraintFlow::new(&grid, 1.0, None);
        let mut flow = Flow::Periodic(StokesSolver::new(grid));
        let (f, mut u) = (vec![0.0; 3 * grid.size()], vec![0.0; 3 * grid.size()]);
        let fp = cf.solve(&grid, &QuadraticClosure, &mut q, None, &mut flow, &f, &mut u).unwrap();
        assert_eq!(fp.iterations, 1);
        assert!(u.iter().all(|&v| v == 0.0));
    }
}
