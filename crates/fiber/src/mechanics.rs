//! Discrete energy and exact forces (formulas in the crate docs). The point and segment geometry
//! they share with the tangents and stretch statistics is in [`crate::geometry`].

use crate::geometry::{segment_error, vec3};
use crate::{n_points, FiberError, CHUNK};
use rayon::prelude::*;

/// Moduli and spacing of the fiber (dimensionless, as in docs/model.md §1.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FiberParams {
    /// Bending modulus `E >= 0`.
    pub e: f64,
    /// Stretching modulus `K >= 0`.
    pub k: f64,
    /// Alignment strength `β` (any finite value; `β < 0` favours normal alignment).
    pub beta: f64,
    /// Rest spacing `Δs > 0` between consecutive points.
    pub ds: f64,
}

impl FiberParams {
    pub fn validate(&self) -> Result<(), FiberError> {
        let bad = |name, value, allowed| Err(FiberError::Parameter { name, value, allowed });
        if !(self.e >= 0.0 && self.e.is_finite()) {
            return bad("E", self.e, "a finite bending modulus >= 0");
        }
        if !(self.k >= 0.0 && self.k.is_finite()) {
            return bad("K", self.k, "a finite stretching modulus >= 0");
        }
        if !self.beta.is_finite() {
            return bad("beta", self.beta, "a finite alignment strength");
        }
        if !(self.ds > 0.0 && self.ds.is_finite()) {
            return bad("ds", self.ds, "a finite spacing > 0");
        }
        Ok(())
    }
}

/// The three parts of `ℰ_h`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energy {
    pub bending: f64,
    pub stretching: f64,
    pub alignment: f64,
}

impl Energy {
    pub fn total(&self) -> f64 {
        self.bending + self.stretching + self.alignment
    }
}

/// Per-chunk partial sums: bending, stretching, alignment, first bad segment (or NaN).
const PARTS: usize = 4;

/// Energy and forces of one fiber, holding the work buffers so repeated calls at the same `M`
/// do not allocate. Results are bitwise independent of the number of rayon threads.
#[derive(Debug, Default)]
pub struct FiberMechanics {
    /// Segment tensions `t_m` (3 per point; the last entry stays zero).
    tension: Vec<f64>,
    /// Second differences `c_k` at the points (zero at both ends).
    curv: Vec<f64>,
    partial: Vec<f64>,
}

/// `Q·v` for `Q` stored as `xx, xy, xz, yy, yz, zz`.
#[inline]
fn sym_mul(q: &[f64], v: [f64; 3]) -> [f64; 3] {
    [
        q[0] * v[0] + q[1] * v[1] + q[2] * v[2],
        q[1] * v[0] + q[3] * v[1] + q[4] * v[2],
        q[2] * v[0] + q[4] * v[1] + q[5] * v[2],
    ]
}

fn check_q(q_mid: Option<&[f64]>, segments: usize) -> Result<(), FiberError> {
    if let Some(q) = q_mid {
        if q.len() != 6 * segments {
            return Err(FiberError::QLayout { len: q.len(), segments });
        }
        if let Some(i) = q.chunks_exact(6).position(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(FiberError::NonFiniteQ { index: i });
        }
    }
    Ok(())
}

impl FiberMechanics {
    pub fn new() -> Self {
        Self::default()
    }

    fn resize(&mut self, n: usize) {
        let chunks = n.div_ceil(CHUNK);
        self.tension.resize(3 * n, 0.0);
        self.curv.resize(3 * n, 0.0);
        self.partial.resize(PARTS * chunks, 0.0);
    }

    /// Pass 1 (parallel over points): tensions, second differences, energy partials.
    fn first_pass(&mut self, x: &[f64], q_mid: Option<&[f64]>, p: &FiberParams) -> Result<Energy, FiberError> {
        let n = n_points(x)?;
        p.validate()?;
        check_q(q_mid, n - 1)?;
        self.resize(n);
        let (k, beta, ds) = (p.k, p.beta, p.ds);
        let inv_ds = 1.0 / ds;
        self.tension
            .par_chunks_mut(3 * CHUNK)
            .zip(self.curv.par_chunks_mut(3 * CHUNK))
            .zip(self.partial.par_chunks_mut(PARTS))
            .enumerate()
            .for_each(|(chunk, ((t, c), part))| {
                let (mut eb, mut es, mut ea) = (0.0, 0.0, 0.0);
                let mut bad = f64::NAN;
                let start = chunk * CHUNK;
                for (local, j) in (start..(start + t.len() / 3)).enumerate() {
                    let tj = &mut t[3 * local..3 * local + 3];
                    let cj = &mut c[3 * local..3 * local + 3];
                    if j + 1 < n {
                        let a = vec3(x, j);
                        let b = vec3(x, j + 1);
                        let d = [(b[0] - a[0]) * inv_ds, (b[1] - a[1]) * inv_ds, (b[2] - a[2]) * inv_ds];
                        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                        if !(l > 0.0 && l.is_finite()) {
                            if bad.is_nan() {
                                bad = j as f64;
                            }
                            tj.fill(0.0);
                            cj.fill(0.0);
                            continue;
                        }
                        let tau = [d[0] / l, d[1] / l, d[2] / l];
                        let s = k * (l - 1.0);
                        es += (l - 1.0) * (l - 1.0);
                        let mut tv = [s * tau[0], s * tau[1], s * tau[2]];
                        if let Some(q) = q_mid {
                            let qt = sym_mul(&q[6 * j..6 * j + 6], tau);
                            let a2 = qt[0] * tau[0] + qt[1] * tau[1] + qt[2] * tau[2];
                            ea += a2;
                            let w = beta / l;
                            for i in 0..3 {
                                tv[i] -= w * (qt[i] - a2 * tau[i]);
                            }
                        }
                        tj.copy_from_slice(&tv);
                    } else {
                        tj.fill(0.0);
                    }
                    if j > 0 && j + 1 < n {
                        let mut cc = 0.0;
                        for i in 0..3 {
                            cj[i] = x[3 * (j + 1) + i] - 2.0 * x[3 * j + i] + x[3 * (j - 1) + i];
                            cc += cj[i] * cj[i];
                        }
                        eb += cc;
                    } else {
                        cj.fill(0.0);
                    }
                }
                part.copy_from_slice(&[eb, es, ea, bad]);
            });
        let mut energy = Energy::default();
        for part in self.partial.chunks_exact(PARTS) {
            if !part[3].is_nan() {
                return Err(segment_error(x, part[3] as usize, ds));
            }
            energy.bending += part[0];
            energy.stretching += part[1];
            energy.alignment += part[2];
        }
        energy.bending *= p.e / (2.0 * ds * ds * ds);
        energy.stretching *= 0.5 * k * ds;
        energy.alignment *= -0.5 * beta * ds;
        Ok(energy)
    }

    /// The discrete energy `ℰ_h` (parts). `q_mid`: `6M` values, `(M, 6)` symmetric components.
    pub fn energy(&mut self, x: &[f64], q_mid: Option<&[f64]>, p: &FiberParams) -> Result<Energy, FiberError> {
        self.first_pass(x, q_mid, p)
    }

    /// Forces `F_m = -∂ℰ_h/∂X_m` written into `out` (`3(M+1)` values); returns `ℰ_h`.
    pub fn forces(&mut self, x: &[f64], q_mid: Option<&[f64]>, p: &FiberParams, out: &mut [f64]) -> Result<Energy, FiberError> {
        if out.len() != x.len() {
            return Err(FiberError::OutLayout { len: out.len(), points: x.len() / 3 });
        }
        let energy = self.first_pass(x, q_mid, p)?;
        let n = x.len() / 3;
        let eb = p.e / (p.ds * p.ds * p.ds);
        let (t, c) = (&self.tension, &self.curv);
        out.par_chunks_mut(3 * CHUNK).enumerate().for_each(|(chunk, f)| {
            let start = chunk * CHUNK;
            for (local, j) in (start..(start + f.len() / 3)).enumerate() {
                for i in 0..3 {
                    let tm = if j > 0 { t[3 * (j - 1) + i] } else { 0.0 };
                    let cm = if j > 0 { c[3 * (j - 1) + i] } else { 0.0 };
                    let cp = if j + 1 < n { c[3 * (j + 1) + i] } else { 0.0 };
                    f[3 * local + i] = t[3 * j + i] - tm - eb * (cm - 2.0 * c[3 * j + i] + cp);
                }
            }
        });
        Ok(energy)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::SplitMix64;

    /// A bent, stretched fiber: a perturbed helix with spacing `1.05 ds` on average.
    pub(crate) fn bent_fiber(n: usize, ds: f64, seed: u64) -> Vec<f64> {
        let mut g = SplitMix64::new(seed);
        let mut x = Vec::with_capacity(3 * n);
        for m in 0..n {
            let s = 1.05 * ds * m as f64;
            x.push(0.3 * (s / 0.3).cos() + 0.1 * ds * (g.next_f64() - 0.5));
            x.push(0.3 * (s / 0.3).sin() + 0.1 * ds * (g.next_f64() - 0.5));
            x.push(0.5 * s + 0.1 * ds * (g.next_f64() - 0.5));
        }
        x
    }

    fn random_q(segments: usize, seed: u64) -> Vec<f64> {
        let mut g = SplitMix64::new(seed);
        (0..6 * segments).map(|_| g.next_f64() - 0.3).collect()
    }

    fn fd_check(q: Option<&[f64]>) {
        let p = FiberParams { e: 0.3, k: 10.0, beta: 0.7, ds: 0.05 };
        let x = bent_fiber(23, p.ds, 3);
        let mut mech = FiberMechanics::new();
        let mut f = vec![0.0; x.len()];
        mech.forces(&x, q, &p, &mut f).unwrap();
        let h = 1e-6;
        let mut err: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for i in 0..x.len() {
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[i] += h;
            xm[i] -= h;
            let g = (mech.energy(&xp, q, &p).unwrap().total() - mech.energy(&xm, q, &p).unwrap().total()) / (2.0 * h);
            err = err.max((f[i] + g).abs());
            scale = scale.max(g.abs());
        }
        assert!(err / scale < 1e-6, "relative error {}", err / scale);
    }

    #[test]
    fn forces_are_minus_fd_gradient_elastic() {
        fd_check(None);
    }

    #[test]
    fn forces_are_minus_fd_gradient_with_alignment() {
        let q = random_q(22, 9);
        fd_check(Some(&q));
    }

    #[test]
    fn elastic_forces_have_zero_net_force_and_torque() {
        let p = FiberParams { e: 0.2, k: 5.0, beta: 0.0, ds: 0.05 };
        let x = bent_fiber(40, p.ds, 1);
        let mut f = vec![0.0; x.len()];
        FiberMechanics::new().forces(&x, None, &p, &mut f).unwrap();
        let (mut net, mut torque, mut scale) = ([0.0; 3], [0.0; 3], 0.0f64);
        for m in 0..40 {
            let (r, fm) = (vec3(&x, m), vec3(&f, m));
            for i in 0..3 {
                net[i] += fm[i];
            }
            torque[0] += r[1] * fm[2] - r[2] * fm[1];
            torque[1] += r[2] * fm[0] - r[0] * fm[2];
            torque[2] += r[0] * fm[1] - r[1] * fm[0];
            scale = scale.max(fm.iter().map(|v| v.abs()).fold(0.0, f64::max));
        }
        assert!(net.iter().all(|v| v.abs() < 1e-12 * scale * 40.0), "{net:?}");
        assert!(torque.iter().all(|v| v.abs() < 1e-12 * scale * 40.0), "{torque:?}");
    }

    #[test]
    fn straight_unit_fiber_feels_no_force() {
        let p = FiberParams { e: 1.0, k: 10.0, beta: 0.0, ds: 0.1 };
        let dir = [0.48, -0.6, 0.64];
        let x: Vec<f64> = (0..30).flat_map(|m| dir.map(|d| 0.2 + d * p.ds * m as f64)).collect();
        let mut f = vec![1.0; x.len()];
        let e = FiberMechanics::new().forces(&x, None, &p, &mut f).unwrap();
        assert!(e.total().abs() < 1e-25);
        assert!(f.iter().all(|v| v.abs() < 1e-12), "{:?}", f.iter().fold(0.0f64, |a, v| a.max(v.abs())));
    }

    /// `M + 1` points along `dir` (a unit vector) with spacing `stretch * ds`.
    fn straight(m: usize, ds: f64, stretch: f64, dir: [f64; 3]) -> Vec<f64> {
        (0..=m).flat_map(|i| dir.map(|d| 0.1 + d * stretch * ds * i as f64)).collect()
    }

    #[test]
    fn uniform_stretch_energy_is_k_over_2_strain_squared_times_length_and_pulls_the_ends_in() {
        let p = FiberParams { e: 0.5, k: 7.0, beta: 0.0, ds: 0.05 };
        let (m, strain, dir) = (40, 0.03, [0.6, 0.0, 0.8]);
        let x = straight(m, p.ds, 1.0 + strain, dir);
        let mut f = vec![0.0; x.len()];
        let e = FiberMechanics::new().forces(&x, None, &p, &mut f).unwrap();
        let length = m as f64 * p.ds;
        assert!((e.stretching - 0.5 * p.k * strain * strain * length).abs() < 1e-14, "{e:?}");
        assert!(e.bending.abs() < 1e-20);
        // tension K ε: the end points are pulled along the fiber, interior points balance (to the
        // round-off of the bending term, E/Δs³ times the second differences' round-off, ~1e-12)
        for i in 0..3 {
            assert!((f[i] - p.k * strain * dir[i]).abs() < 1e-10, "{:?}", &f[..3]);
            assert!((f[3 * m + i] + p.k * strain * dir[i]).abs() < 1e-10);
        }
        assert!(f[3..3 * m].iter().all(|v| v.abs() < 1e-10));
    }

    #[test]
    fn circular_arc_bending_energy_is_e_over_2_curvature_squared_per_interior_point() {
        // points on a circle of radius R with chords exactly ds (no stretching): each interior
        // second difference has length ds²/R, so ℰ_b = (E/2) (M - 1) ds / R² (continuum E L/2R²)
        let p = FiberParams { e: 0.3, k: 10.0, beta: 0.0, ds: 0.02 };
        let (m, r) = (60, 0.4);
        let theta = 2.0 * (p.ds / (2.0 * r)).asin();
        let x: Vec<f64> = (0..=m).flat_map(|i| {
            let a = theta * i as f64;
            [r * a.cos(), r * a.sin(), 0.3]
        }).collect();
        let e = FiberMechanics::new().energy(&x, None, &p).unwrap();
        let expect = 0.5 * p.e * (m - 1) as f64 * p.ds / (r * r);
        assert!((e.bending - expect).abs() < 1e-12 * expect, "{} vs {expect}", e.bending);
        assert!(e.stretching.abs() < 1e-25);
    }

    #[test]
    fn straight_fiber_in_uniform_q_has_alignment_energy_minus_half_beta_q_tt_length() {
        let p = FiberParams { e: 0.0, k: 0.0, beta: 0.35, ds: 0.05 };
        let (m, dir) = (30, [0.0, 0.6, 0.8]);
        let x = straight(m, p.ds, 1.0, dir);
        let q6 = [0.2, 0.05, -0.02, 0.3, 0.1, 0.5];
        let q: Vec<f64> = (0..m).flat_map(|_| q6).collect();
        let e = FiberMechanics::new().energy(&x, Some(&q), &p).unwrap();
        let qt = sym_mul(&q6, dir);
        let qtt = qt[0] * dir[0] + qt[1] * dir[1] + qt[2] * dir[2];
        assert!((e.alignment + 0.5 * p.beta * qtt * m as f64 * p.ds).abs() < 1e-14, "{e:?}");
    }

    #[test]
    fn results_do_not_depend_on_thread_count() {
        let p = FiberParams { e: 0.1, k: 10.0, beta: 0.3, ds: 1e-3 };
        let n = 3 * CHUNK + 17;
        let x = bent_fiber(n, p.ds, 5);
        let q = random_q(n - 1, 2);
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut f = vec![0.0; x.len()];
            let e = pool.install(|| FiberMechanics::new().forces(&x, Some(&q), &p, &mut f).unwrap());
            (e, f)
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn bad_inputs_are_reported() {
        let p = FiberParams { e: 1.0, k: 1.0, beta: 0.0, ds: 0.1 };
        let mut m = FiberMechanics::new();
        assert!(matches!(m.energy(&[0.0; 6], None, &p), Err(FiberError::TooFewPoints { n: 2 })));
        let x = [0.0, 0.0, 0.0, 0.1, 0.0, 0.0, f64::NAN, 0.0, 0.0];
        assert!(matches!(m.energy(&x, None, &p), Err(FiberError::NonFinitePoint { index: 2, .. })));
        let x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0];
        assert!(matches!(m.energy(&x, None, &p), Err(FiberError::DegenerateSegment { index: 0, .. })));
        let bad = FiberParams { k: -1.0, ..p };
        assert!(matches!(m.energy(&[0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0], None, &bad), Err(FiberError::Parameter { name: "K", .. })));
    }
}
