//! The explicit part `H^n` of the Q step (docs/model.md §2.5), point by point at cell centres.

use activefiber_grid::SYM_COMPONENTS;
use rayon::prelude::*;

/// Parameters of the suspension that enter the pointwise right side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SuspensionParams {
    /// Sign of the dipole strength: -1 extensile, +1 contractile, 0 passive.
    pub sigma_a: f64,
    pub d_t: f64,
    pub d_r: f64,
    /// Alignment strength β of the fiber on the suspension.
    pub beta: f64,
    /// Particle constraint stress coefficient σ_b (0: the dilute model).
    pub sigma_b: f64,
    /// Steric (Maier–Saupe) alignment strength ζ (0: none).
    pub zeta: f64,
}

impl SuspensionParams {
    /// Whether the suspension's stress drives a flow: the active stress, or the steric stress
    /// `−2 σ_b ζ W`.
    pub fn drives_flow(&self) -> bool {
        self.sigma_a != 0.0 || self.sigma_b * self.zeta != 0.0
    }
}

/// Component index in the order of `SYM_COMPONENTS` of the symmetric pair `(i, j)`.
pub(crate) const fn sym_index(i: usize, j: usize) -> usize {
    let (a, b) = if i <= j { (i, j) } else { (j, i) };
    match (a, b) {
        (0, 0) => 0,
        (0, 1) => 1,
        (0, 2) => 2,
        (1, 1) => 3,
        (1, 2) => 4,
        _ => 5,
    }
}

/// Points `start..start + len` of component `c` of a field of `size` points per component.
fn rows(f: &[f64], c: usize, size: usize, start: usize, len: usize) -> &[f64] {
    &f[c * size + start..c * size + start + len]
}

/// Points per task: the 27 input rows of a chunk (about 200 KB) stay in cache while all six
/// output components are formed; fixed, so results do not depend on the thread count.
const CHUNK: usize = 1024;

/// `H = Q + dt [ -u·∇Q + G·Q + Q·Gᵀ - 2 S:A + β (T·Q + Q·T) - 6 D_R (Q - I/3) + 4ζ W ]` at every
/// centre, where `A = E + βT` was contracted with the closure beforehand (`sa = S:A`, one
/// contraction per point instead of two, by linearity) and `T = ττ` is the tangent tensor
/// (`None` without a fiber), `W = Q·Q − S:Q` the steric tensor (`None` when ζ = 0). All fields are structure-of-arrays over `size` points:
/// `q`, `adv`, `sa`, `t`, `out` with 6 components (order of `SYM_COMPONENTS`), `g` with 9.
///
/// Computed a chunk of points at a time, one output component at a time over contiguous rows
/// (so the inner loops vectorize); the operations per point are in a fixed order.
pub fn q_rhs(params: &SuspensionParams, dt: f64, q: &[f64], g: &[f64], adv: &[f64], sa: &[f64], t: Option<&[f64]>, w: Option<&[f64]>, out: &mut [f64]) {
    let size = q.len() / 6;
    assert!(g.len() == 9 * size && adv.len() == 6 * size && sa.len() == 6 * size && out.len() == 6 * size);
    assert!(t.is_none_or(|t| t.len() == 6 * size) && w.is_none_or(|w| w.len() == 6 * size));
    let out_ptr = OutPtr(out.as_mut_ptr());
    (0..size.div_ceil(CHUNK)).into_par_iter().for_each(|chunk| {
        let o = out_ptr;
        let (start, len) = (chunk * CHUNK, CHUNK.min(size - chunk * CHUNK));
        let row = |f, c| rows(f, c, size, start, len);
        let qr: [&[f64]; 6] = std::array::from_fn(|c| row(q, c));
        let gr: [&[f64]; 9] = std::array::from_fn(|c| row(g, c));
        let tr: Option<[&[f64]; 6]> = t.map(|t| std::array::from_fn(|c| row(t, c)));
        for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
            // SAFETY: each chunk writes only its own points of component c; chunks are disjoint.
            let h = unsafe { std::slice::from_raw_parts_mut(o.0.add(c * size + start), len) };
            let (qik, qkj): ([&[f64]; 3], [&[f64]; 3]) = (std::array::from_fn(|k| qr[sym_index(i, k)]), std::array::from_fn(|k| qr[sym_index(k, j)]));
            let (gik, gjk): ([&[f64]; 3], [&[f64]; 3]) = (std::array::from_fn(|k| gr[3 * i + k]), std::array::from_fn(|k| gr[3 * j + k]));
            let (qc, ac, sc) = (qr[c], row(adv, c), row(sa, c));
            let iso = if i == j { 1.0 / 3.0 } else { 0.0 };
            for p in 0..len {
                // (G·Q + Q·Gᵀ)_ij
                let mut v = 0.0;
                for k in 0..3 {
                    v += gik[k][p] * qkj[k][p] + qik[k][p] * gjk[k][p];
                }
                h[p] = v;
            }
            if let Some(tr) = &tr {
                let (tik, tkj): ([&[f64]; 3], [&[f64]; 3]) = (std::array::from_fn(|k| tr[sym_index(i, k)]), std::array::from_fn(|k| tr[sym_index(k, j)]));
                for p in 0..len {
                    let mut tq = 0.0;
                    for k in 0..3 {
                        tq += tik[k][p] * qkj[k][p] + qik[k][p] * tkj[k][p];
                    }
                    h[p] += params.beta * tq;
                }
            }
            if let Some(w) = w {
                for (hp, wp) in h.iter_mut().zip(row(w, c)) {
                    *hp += 4.0 * params.zeta * wp;
                }
            }
            for p in 0..len {
                let v = h[p] + (-ac[p] - 2.0 * sc[p] - 6.0 * params.d_r * (qc[p] - iso));
                h[p] = qc[p] + dt * v;
            }
        }
    });
}

#[derive(Clone, Copy)]
struct OutPtr(*mut f64);
unsafe impl Send for OutPtr {}
unsafe impl Sync for OutPtr {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isotropic_state_at_rest_is_a_fixed_point() {
        let size = 10;
        let mut q = vec![0.0; 6 * size];
        for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
            if i == j {
                q[c * size..(c + 1) * size].fill(1.0 / 3.0);
            }
        }
        let zeros6 = vec![0.0; 6 * size];
        let g = vec![0.0; 9 * size];
        let mut out = vec![0.0; 6 * size];
        let p = SuspensionParams { sigma_a: -1.0, d_t: 0.0, d_r: 0.1, beta: 0.3, sigma_b: 0.0, zeta: 0.0 };
        q_rhs(&p, 0.1, &q, &g, &zeros6, &zeros6, None, None, &mut out);
        assert_eq!(out, q);
    }

    #[test]
    fn rotational_diffusion_relaxes_towards_isotropy_at_rate_6_dr() {
        let size = 3;
        let mut q = vec![0.0; 6 * size];
        // Q = diag(0.5, 0.25, 0.25)
        q[..size].fill(0.5);
        q[3 * size..4 * size].fill(0.25);
        q[5 * size..6 * size].fill(0.25);
        let zeros6 = vec![0.0; 6 * size];
        let g = vec![0.0; 9 * size];
        let mut out = vec![0.0; 6 * size];
        let (dr, dt) = (0.2, 0.01);
        let p = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r: dr, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
        q_rhs(&p, dt, &q, &g, &zeros6, &zeros6, None, None, &mut out);
        let expect = 0.5 - dt * 6.0 * dr * (0.5 - 1.0 / 3.0);
        assert!((out[0] - expect).abs() < 1e-15);
    }

    #[test]
    fn advection_and_closure_terms_enter_as_minus_u_grad_q_and_minus_two_s_a() {
        // ∂Q/∂t = -u·∇Q - 2 S:A + …: with G = 0 and Q = I/3 only those two terms act
        let q = vec![1.0 / 3.0, 0.0, 0.0, 1.0 / 3.0, 0.0, 1.0 / 3.0];
        let adv = vec![0.3, -0.1, 0.2, 0.05, 0.7, -0.4];
        let sa = vec![0.01, 0.02, -0.03, 0.04, 0.05, -0.06];
        let g = vec![0.0; 9];
        let mut out = vec![0.0; 6];
        let p = SuspensionParams { sigma_a: -1.0, d_t: 0.0, d_r: 0.0, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
        let dt = 0.5;
        q_rhs(&p, dt, &q, &g, &adv, &sa, None, None, &mut out);
        for c in 0..6 {
            assert!((out[c] - (q[c] - dt * (adv[c] + 2.0 * sa[c]))).abs() < 1e-15, "component {c}: {}", out[c]);
        }
    }

    #[test]
    fn velocity_gradient_term_is_g_q_plus_q_gt() {
        // Q = I/3 + small xy part; G = simple shear du_x/dy = 1
        let q = vec![0.4, 0.05, 0.0, 0.3, 0.0, 0.3];
        let mut g = vec![0.0; 9];
        g[1] = 1.0;
        let zeros6 = vec![0.0; 6];
        let mut out = vec![0.0; 6];
        let p = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r: 0.0, beta: 0.0, sigma_b: 0.0, zeta: 0.0 };
        q_rhs(&p, 1.0, &q, &g, &zeros6, &zeros6, None, None, &mut out);
        // (GQ + QGᵀ): xx = 2 Q_yx = 0.1, xy = Q_yy = 0.3, yy = 0
        assert!((out[0] - (0.4 + 0.1)).abs() < 1e-15);
        assert!((out[1] - (0.05 + 0.3)).abs() < 1e-15);
        assert!((out[3] - 0.3).abs() < 1e-15);
    }
}
