//! The explicit part `H^n` of the Q step (DESIGN.md 2.5), point by point at cell centres.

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
}

/// The full matrix of a symmetric tensor stored in the order of `SYM_COMPONENTS`.
#[inline]
fn sym(s: &[f64; 6]) -> [[f64; 3]; 3] {
    [[s[0], s[1], s[2]], [s[1], s[3], s[4]], [s[2], s[4], s[5]]]
}

/// Point `p` of a structure-of-arrays field of `N` components over `size` points.
#[inline]
fn gather<const N: usize>(field: &[f64], size: usize, p: usize) -> [f64; N] {
    std::array::from_fn(|c| field[c * size + p])
}

/// `H = Q + dt [ -u·∇Q + G·Q + Q·Gᵀ - 2 S:A + β (T·Q + Q·T) - 6 D_R (Q - I/3) ]` at every
/// centre, where `A = E + βT` was contracted with the closure beforehand (`sa = S:A`, one
/// contraction per point instead of two, by linearity) and `T = ττ` is the tangent tensor
/// (`None` without a fiber). All fields are structure-of-arrays over `size` points:
/// `q`, `adv`, `sa`, `t`, `out` with 6 components (order of `SYM_COMPONENTS`), `g` with 9.
pub fn q_rhs(params: &SuspensionParams, dt: f64, q: &[f64], g: &[f64], adv: &[f64], sa: &[f64], t: Option<&[f64]>, out: &mut [f64]) {
    let size = q.len() / 6;
    assert!(g.len() == 9 * size && adv.len() == 6 * size && sa.len() == 6 * size && out.len() == 6 * size);
    const CHUNK: usize = 4096;
    let out_ptr = OutPtr(out.as_mut_ptr());
    (0..size.div_ceil(CHUNK)).into_par_iter().for_each(|chunk| {
        let o = out_ptr;
        for p in chunk * CHUNK..((chunk + 1) * CHUNK).min(size) {
            let qv: [f64; 6] = gather(q, size, p);
            let qm = sym(&qv);
            let gv: [f64; 9] = gather(g, size, p);
            let tm = t.map(|t| sym(&gather::<6>(t, size, p)));
            let mut h = [0.0; 6];
            for (c, &(i, j)) in SYM_COMPONENTS.iter().enumerate() {
                // (G·Q + Q·Gᵀ)_ij
                let mut v = 0.0;
                for k in 0..3 {
                    v += gv[3 * i + k] * qm[k][j] + qm[i][k] * gv[3 * j + k];
                }
                if let Some(tm) = &tm {
                    let mut tq = 0.0;
                    for k in 0..3 {
                        tq += tm[i][k] * qm[k][j] + qm[i][k] * tm[k][j];
                    }
                    v += params.beta * tq;
                }
                let iso = if i == j { 1.0 / 3.0 } else { 0.0 };
                v += -adv[c * size + p] - 2.0 * sa[c * size + p] - 6.0 * params.d_r * (qv[c] - iso);
                h[c] = qv[c] + dt * v;
            }
            for c in 0..6 {
                // SAFETY: each chunk writes only its own points; chunks are disjoint.
                unsafe { *o.0.add(c * size + p) = h[c] };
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
        let p = SuspensionParams { sigma_a: -1.0, d_t: 0.0, d_r: 0.1, beta: 0.3 };
        q_rhs(&p, 0.1, &q, &g, &zeros6, &zeros6, None, &mut out);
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
        let p = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r: dr, beta: 0.0 };
        q_rhs(&p, dt, &q, &g, &zeros6, &zeros6, None, &mut out);
        let expect = 0.5 - dt * 6.0 * dr * (0.5 - 1.0 / 3.0);
        assert!((out[0] - expect).abs() < 1e-15);
    }

    #[test]
    fn velocity_gradient_term_is_g_q_plus_q_gt() {
        // Q = I/3 + small xy part; G = simple shear du_x/dy = 1
        let q = vec![0.4, 0.05, 0.0, 0.3, 0.0, 0.3];
        let mut g = vec![0.0; 9];
        g[1] = 1.0;
        let zeros6 = vec![0.0; 6];
        let mut out = vec![0.0; 6];
        let p = SuspensionParams { sigma_a: 0.0, d_t: 0.0, d_r: 0.0, beta: 0.0 };
        q_rhs(&p, 1.0, &q, &g, &zeros6, &zeros6, None, &mut out);
        // (GQ + QGᵀ): xx = 2 Q_yx = 0.1, xy = Q_yy = 0.3, yy = 0
        assert!((out[0] - (0.4 + 0.1)).abs() < 1e-15);
        assert!((out[1] - (0.05 + 0.3)).abs() < 1e-15);
        assert!((out[3] - 0.3).abs() < 1e-15);
    }
}
