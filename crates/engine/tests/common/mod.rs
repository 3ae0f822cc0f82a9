//! Shared by the engine's integration tests.

use activefiber_engine::Closure;

/// The isotropic fourth moment `(δδ+δδ+δδ)/15` for every Q: `S_iso:A = (tr A I + 2 A) / 15`.
/// Exact at Q = I/3, which is all the linearization about isotropy sees.
pub struct IsotropicClosure;

impl Closure for IsotropicClosure {
    fn contract(&self, _q: &mut [f64], a: &[f64], out: &mut [f64]) -> usize {
        let size = a.len() / 6;
        for p in 0..size {
            let tr = a[p] + a[3 * size + p] + a[5 * size + p];
            for c in 0..6 {
                let diag = matches!(c, 0 | 3 | 5) as u8 as f64;
                out[c * size + p] = (diag * tr + 2.0 * a[c * size + p]) / 15.0;
            }
        }
        0
    }
}
