//! The linearly implicit fiber step (docs/fiber.md, "Time schemes").
//!
//! The fiber moves with `dX/dt = S*[u]`, and the stiff part of that motion is the fiber's own
//! elastic force acting through its immersed-boundary self-mobility `M = S* L⁻¹ S`. Forward
//! Euler is stable only while `Δt λ_max(M H) < 2` (`H` the Hessian of the elastic energy), about
//! `50 h²/K` for the stretching. This step treats that part implicitly with a *local* model
//! `M_loc` of the self-mobility and keeps everything else explicit:
//!
//! ```text
//! (I + Δt M_loc H) ΔX = Δt S*[uⁿ](Xⁿ),      Xⁿ⁺¹ = Xⁿ + ΔX
//! ```
//!
//! `H` is the Hessian of the stretching energy with the transverse part of compressed segments
//! dropped (`(K/Δs)[τ̂τ̂ + max(0, 1 - 1/|D|)(I - τ̂τ̂)]` per segment, positive semi-definite: the
//! dropped part, negative, is the physical buckling and stays explicit; the tension of stretched
//! segments, about 5% of the axial stiffness in the paper's scenes, limited the step at about
//! 1000 h²/K when left explicit) plus the exact Hessian of the bending energy; the alignment term
//! stays explicit (it is `β/K` ≈ 1% of the stretching stiffness in the paper's scenes).
//!
//! `M_loc` is the mobility of a straight line of points, modelled along the fiber as
//! `M_loc(k) = (a/Δs) / (1 + ℓ² k̃²)` with `k̃²` the eigenvalues of the fiber's second
//! difference. Its inverse is banded, `M_loc⁻¹ = (Δs/a)(I - ℓ² Δ_s)` (the path-graph Laplacian
//! with free ends, so positive definite), and the step solves the symmetric positive definite
//! `(M_loc⁻¹ + Δt H) ΔX = Δt M_loc⁻¹ S*[uⁿ]`, banded with half-width 8, by a banded Cholesky
//! factorization: `O(M)` work, serial, so bitwise independent of the thread count.
//!
//! A Fourier mode with true mobility `M_k` and stiffness `h_k` is amplified by
//! `1 - Δt M_k h_k / (1 + Δt M_loc(k) h_k)`: stable at any `Δt` where `M_k < 2 M_loc(k)`, and
//! relaxed to its quasi-static balance in one step where `M_loc(k) ≈ M_k`. `a` and `ℓ` are fitted
//! to the measured line mobility of the kernel (`activefiber_engine::local_mobility`, from `line_mobility`).

use crate::{n_points, FiberError, FiberParams};

/// Half-bandwidth of the step's matrix in the flat `[x0 y0 z0 x1 …]` index: bending couples
/// points two apart, `3·2 + 2`.
const HALF_BAND: usize = 8;

/// The local self-mobility model `M_loc(k) = (a/Δs)/(1 + ℓ² k̃²)` of the implicit step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalMobility {
    /// Line mobility of the Lorentzian at `k = 0` (velocity per force per length, viscosity 1).
    pub a: f64,
    /// Its decay length along the fiber.
    pub ell: f64,
}

impl LocalMobility {
    pub fn validate(&self) -> Result<(), FiberError> {
        if !(self.a > 0.0 && self.a.is_finite()) {
            return Err(FiberError::Parameter { name: "local mobility a", value: self.a, allowed: "a finite line mobility > 0" });
        }
        if !(self.ell >= 0.0 && self.ell.is_finite()) {
            return Err(FiberError::Parameter { name: "local mobility ell", value: self.ell, allowed: "a finite length >= 0" });
        }
        Ok(())
    }
}

/// The work buffers of [`ImplicitStep::advance`], kept so repeated steps at the same `M` do not
/// allocate.
#[derive(Debug, Default)]
pub struct ImplicitStep {
    /// Lower band of the matrix, then of its Cholesky factor: row `i`, offset `d` at
    /// `band[i (HALF_BAND + 1) + d]` holds entry `(i, i - d)`.
    band: Vec<f64>,
    rhs: Vec<f64>,
}

impl ImplicitStep {
    pub fn new() -> Self {
        Self::default()
    }

    /// `X += ΔX` with `(M_loc⁻¹ + Δt H(X)) ΔX = Δt M_loc⁻¹ v`, `v = S*[uⁿ](Xⁿ)` the interpolated
    /// velocity (`3 (M + 1)` values, like `x`).
    pub fn advance(&mut self, x: &mut [f64], v: &[f64], params: &FiberParams, mobility: &LocalMobility, dt: f64) -> Result<(), FiberError> {
        let n = n_points(x)?;
        if v.len() != x.len() {
            return Err(FiberError::OutLayout { len: v.len(), points: n });
        }
        params.validate()?;
        mobility.validate()?;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(FiberError::Parameter { name: "dt", value: dt, allowed: "a positive finite time step" });
        }
        let size = 3 * n;
        self.band.clear();
        self.band.resize(size * (HALF_BAND + 1), 0.0);
        self.rhs.clear();
        self.rhs.resize(size, 0.0);
        self.add_inverse_mobility(n, params.ds, mobility);
        apply_inverse_mobility(n, params.ds, mobility, v, dt, &mut self.rhs);
        self.add_stretching(x, params, dt)?;
        self.add_bending(n, params, dt);
        self.factor()?;
        self.solve();
        for (xi, dx) in x.iter_mut().zip(&self.rhs) {
            *xi += dx;
        }
        Ok(())
    }

    fn add(&mut self, i: usize, j: usize, value: f64) {
        debug_assert!(i >= j && i - j <= HALF_BAND);
        self.band[i * (HALF_BAND + 1) + (i - j)] += value;
    }

    /// `(Δs/a)(I + (ℓ/Δs)² G)`, `G` the path-graph Laplacian, on each component.
    fn add_inverse_mobility(&mut self, n: usize, ds: f64, mobility: &LocalMobility) {
        let (scale, c2) = (ds / mobility.a, (mobility.ell / ds).powi(2));
        for p in 0..n {
            let degree = if p == 0 || p == n - 1 { 1.0 } else { 2.0 };
            for c in 0..3 {
                self.add(3 * p + c, 3 * p + c, scale * (1.0 + c2 * degree));
                if p + 1 < n {
                    self.add(3 * (p + 1) + c, 3 * p + c, -scale * c2);
                }
            }
        }
    }

    /// `Δt (K/Δs)[τ̂τ̂ + max(0, 1 - 1/|D|)(I - τ̂τ̂)]` on the blocks of each segment's two points
    /// (`+` on the diagonal blocks, `-` between them): the Hessian of `(KΔs/2)(|D| - 1)²`, exact
    /// for a stretched segment.
    fn add_stretching(&mut self, x: &[f64], params: &FiberParams, dt: f64) -> Result<(), FiberError> {
        let n = x.len() / 3;
        let stiffness = dt * params.k / params.ds;
        if stiffness == 0.0 {
            return Ok(());
        }
        for m in 0..n - 1 {
            let d = [x[3 * m + 3] - x[3 * m], x[3 * m + 4] - x[3 * m + 1], x[3 * m + 5] - x[3 * m + 2]];
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !(l > 0.0 && l.is_finite()) {
                return Err(crate::geometry::segment_error(x, m, params.ds));
            }
            let t = [d[0] / l, d[1] / l, d[2] / l];
            // the string tension of a stretched segment, (|D| - 1)/|D| (I - τ̂τ̂); zero when
            // compressed
            let tension = (1.0 - params.ds / l).max(0.0);
            for i in 0..3 {
                for j in 0..3 {
                    let transverse = if i == j { 1.0 } else { 0.0 } - t[i] * t[j];
                    let b = stiffness * (t[i] * t[j] + tension * transverse);
                    if i >= j {
                        self.add(3 * m + i, 3 * m + j, b);
                        self.add(3 * m + 3 + i, 3 * m + 3 + j, b);
                    }
                    self.add(3 * m + 3 + i, 3 * m + j, -b);
                }
            }
        }
        Ok(())
    }

    /// `Δt (E/Δs³) Σ_k w_k w_kᵀ`, `w_k = (1, -2, 1)` on points `k-1, k, k+1` (interior `k`): the
    /// bending energy is quadratic, so this is its exact Hessian.
    fn add_bending(&mut self, n: usize, params: &FiberParams, dt: f64) {
        let stiffness = dt * params.e / params.ds.powi(3);
        if stiffness == 0.0 {
            return;
        }
        const W: [f64; 3] = [1.0, -2.0, 1.0];
        for k in 1..n - 1 {
            for a in 0..3 {
                for b in 0..=a {
                    let value = stiffness * W[a] * W[b];
                    for c in 0..3 {
                        self.add(3 * (k - 1 + a) + c, 3 * (k - 1 + b) + c, value);
                    }
                }
            }
        }
    }

    /// In-place banded Cholesky `A = L Lᵀ`.
    fn factor(&mut self) -> Result<(), FiberError> {
        let size = self.rhs.len();
        let w = HALF_BAND + 1;
        for i in 0..size {
            let first = i.saturating_sub(HALF_BAND);
            for j in first..=i {
                let mut s = self.band[i * w + (i - j)];
                for k in first.max(j.saturating_sub(HALF_BAND))..j {
                    s -= self.band[i * w + (i - k)] * self.band[j * w + (j - k)];
                }
                if j < i {
                    self.band[i * w + (i - j)] = s / self.band[j * w];
                } else if s > 0.0 && s.is_finite() {
                    self.band[i * w] = s.sqrt();
                } else {
                    // positive definite for every finite fiber: a failure is a fiber gone non-finite
                    return Err(FiberError::NonFinitePoint { index: i / 3, value: [f64::NAN; 3] });
                }
            }
        }
        Ok(())
    }

    /// `rhs ← (L Lᵀ)⁻¹ rhs`.
    fn solve(&mut self) {
        let size = self.rhs.len();
        let w = HALF_BAND + 1;
        for i in 0..size {
            let mut s = self.rhs[i];
            for k in i.saturating_sub(HALF_BAND)..i {
                s -= self.band[i * w + (i - k)] * self.rhs[k];
            }
            self.rhs[i] = s / self.band[i * w];
        }
        for i in (0..size).rev() {
            let mut s = self.rhs[i];
            for k in i + 1..(i + HALF_BAND + 1).min(size) {
                s -= self.band[k * w + (k - i)] * self.rhs[k];
            }
            self.rhs[i] = s / self.band[i * w];
        }
    }
}

/// `out = Δt M_loc⁻¹ v = Δt (Δs/a)(v + (ℓ/Δs)² G v)` on each component.
fn apply_inverse_mobility(n: usize, ds: f64, mobility: &LocalMobility, v: &[f64], dt: f64, out: &mut [f64]) {
    let (scale, c2) = (dt * ds / mobility.a, (mobility.ell / ds).powi(2));
    for p in 0..n {
        for c in 0..3 {
            let i = 3 * p + c;
            let mut g = 0.0;
            if p > 0 {
                g += v[i] - v[i - 3];
            }
            if p + 1 < n {
                g += v[i] - v[i + 3];
            }
            out[i] = scale * (v[i] + c2 * g);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FiberMechanics, SplitMix64};

    fn wavy_fiber(n: usize, ds: f64, stretch: f64) -> Vec<f64> {
        let mut x = Vec::with_capacity(3 * n);
        for p in 0..n {
            let s = p as f64 * ds * stretch;
            x.extend_from_slice(&[s, 0.1 * (3.0 * s).sin(), 0.05 * (2.0 * s).cos()]);
        }
        x
    }

    /// The factorization solves the assembled system: compare `A ΔX` (applied from its parts,
    /// not from the band) with the right side.
    #[test]
    fn step_solves_its_linear_system() {
        let (n, ds) = (40, 0.05);
        let params = FiberParams { e: 0.3, k: 10.0, beta: 0.0, ds };
        let mobility = LocalMobility { a: 0.3, ell: 0.2 };
        let dt = 0.7;
        let x0 = wavy_fiber(n, ds, 1.03);
        let mut rng = SplitMix64::new(7);
        let v: Vec<f64> = (0..3 * n).map(|_| rng.next_f64() - 0.5).collect();
        let mut x = x0.clone();
        ImplicitStep::new().advance(&mut x, &v, &params, &mobility, dt).unwrap();
        let dx: Vec<f64> = x.iter().zip(&x0).map(|(a, b)| a - b).collect();
        // dense A from the parts
        let size = 3 * n;
        let mut s = ImplicitStep::new();
        s.band = vec![0.0; size * (HALF_BAND + 1)];
        s.rhs = vec![0.0; size];
        s.add_inverse_mobility(n, ds, &mobility);
        s.add_stretching(&x0, &params, dt).unwrap();
        s.add_bending(n, &params, dt);
        let a = |i: usize, j: usize| {
            let (i, j) = if i >= j { (i, j) } else { (j, i) };
            if i - j > HALF_BAND {
                0.0
            } else {
                s.band[i * (HALF_BAND + 1) + (i - j)]
            }
        };
        let mut rhs = vec![0.0; size];
        apply_inverse_mobility(n, ds, &mobility, &v, dt, &mut rhs);
        let scale = rhs.iter().map(|r| r.abs()).fold(0.0, f64::max);
        for i in 0..size {
            let ax: f64 = (0..size).map(|j| a(i, j) * dx[j]).sum();
            assert!((ax - rhs[i]).abs() < 1e-10 * scale, "row {i}: {ax} vs {}", rhs[i]);
        }
    }

    /// The Hessian blocks are the derivative of the exact forces where the Hessian is exact (every
    /// segment stretched): `(F(X + δ) - F(X - δ))/2 = -H δ + O(δ³)`. Without the tension term
    /// the check fails (by 5% at entry 0).
    #[test]
    fn hessian_matches_force_differences_on_a_stretched_fiber() {
        let (n, ds) = (12, 0.1);
        let params = FiberParams { e: 0.02, k: 10.0, beta: 0.0, ds };
        let x0 = wavy_fiber(n, ds, 1.03);
        let st = crate::stretch_stats(&x0, ds).unwrap();
        assert!(st.min > 0.0, "every segment stretched: {st:?}");
        let mut rng = SplitMix64::new(3);
        let delta: Vec<f64> = (0..3 * n).map(|_| 1e-6 * (rng.next_f64() - 0.5)).collect();
        let mut mech = FiberMechanics::new();
        let (mut f0, mut f1) = (vec![0.0; 3 * n], vec![0.0; 3 * n]);
        let minus: Vec<f64> = x0.iter().zip(&delta).map(|(a, b)| a - b).collect();
        mech.forces(&minus, None, &params, &mut f0).unwrap();
        let plus: Vec<f64> = x0.iter().zip(&delta).map(|(a, b)| a + b).collect();
        mech.forces(&plus, None, &params, &mut f1).unwrap();
        let mut s = ImplicitStep::new();
        s.band = vec![0.0; 3 * n * (HALF_BAND + 1)];
        s.rhs = vec![0.0; 3 * n];
        s.add_stretching(&x0, &params, 1.0).unwrap();
        s.add_bending(n, &params, 1.0);
        let scale = f1.iter().zip(&f0).map(|(a, b)| (0.5 * (a - b)).abs()).fold(0.0, f64::max);
        for i in 0..3 * n {
            let hd: f64 = (0..3 * n)
                .map(|j| {
                    let (a, b) = if i >= j { (i, j) } else { (j, i) };
                    if a - b > HALF_BAND { 0.0 } else { s.band[a * (HALF_BAND + 1) + (a - b)] * delta[j] }
                })
                .sum();
            let df = 0.5 * (f1[i] - f0[i]);
            assert!((df + hd).abs() < 1e-6 * scale, "entry {i}: dF = {df}, -H d = {}", -hd);
        }
    }

    /// A stretched fiber in no flow relaxes: one huge step takes it to unit stretch along the
    /// tangent (the quasi-static balance) without overshoot.
    #[test]
    fn large_step_relaxes_stretch_without_overshoot() {
        let (n, ds) = (30, 0.05);
        let params = FiberParams { e: 0.0, k: 10.0, beta: 0.0, ds };
        let mobility = LocalMobility { a: 0.3, ell: 0.2 };
        let mut mech = FiberMechanics::new();
        let mut f = vec![0.0; 3 * n];
        let mut step = ImplicitStep::new();
        let mut x: Vec<f64> = (0..n).flat_map(|p| [1.1 * p as f64 * ds, 0.0, 0.0]).collect();
        let mut previous: f64 = 0.1;
        for _ in 0..5 {
            // the velocity an exact local drag would give: v = M_loc F, formed by solving with dt→0
            mech.forces(&x, None, &params, &mut f).unwrap();
            let v = local_mobility_times(n, ds, &mobility, &f);
            step.advance(&mut x, &v, &params, &mobility, 1e6).unwrap();
            let stretch = crate::stretch_stats(&x, ds).unwrap();
            assert!(stretch.max.abs() < previous.abs() * 1e-3 + 1e-12, "stretch {} after {previous}", stretch.max);
            assert!(stretch.min > -1e-9, "overshoot to compression: {}", stretch.min);
            previous = stretch.max.max(1e-300);
        }
    }

    /// `M_loc f` by solving `M_loc⁻¹ v = f` with the same banded factorization (Δt → 0 limit).
    fn local_mobility_times(n: usize, ds: f64, mobility: &LocalMobility, f: &[f64]) -> Vec<f64> {
        let mut s = ImplicitStep::new();
        s.band = vec![0.0; 3 * n * (HALF_BAND + 1)];
        s.rhs = f.to_vec();
        s.add_inverse_mobility(n, ds, mobility);
        s.factor().unwrap();
        s.solve();
        s.rhs
    }

    #[test]
    fn refuses_bad_arguments() {
        let params = FiberParams { e: 0.0, k: 1.0, beta: 0.0, ds: 0.1 };
        let mut x = wavy_fiber(5, 0.1, 1.0);
        let v = vec![0.0; 15];
        let mut s = ImplicitStep::new();
        assert!(matches!(s.advance(&mut x, &v[..12], &params, &LocalMobility { a: 1.0, ell: 0.1 }, 0.1), Err(FiberError::OutLayout { .. })));
        assert!(matches!(s.advance(&mut x, &v, &params, &LocalMobility { a: 0.0, ell: 0.1 }, 0.1), Err(FiberError::Parameter { .. })));
        assert!(matches!(s.advance(&mut x, &v, &params, &LocalMobility { a: 1.0, ell: 0.1 }, f64::NAN), Err(FiberError::Parameter { name: "dt", .. })));
    }
}
