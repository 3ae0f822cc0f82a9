//! Interpolation `S*[u]` from the grid to the points, the adjoint of spreading with the same
//! weights: parallel over points (it only reads the field), the per-point gather monomorphized by
//! kernel width, and the one-shot [`interpolate`].

use super::{by_width, wrapped, FieldPtr, Placement, Spreader};
use crate::kernels::Kernel;
use crate::IbError;
use activefiber_grid::Grid;
use rayon::prelude::*;

impl Spreader {
    /// `out = S*[field]`: interpolate `field` (`c × n³`) to every point, `out` (`len() × c`).
    /// Each value is `Σ_x u(x) φφφ`, the exact adjoint of [`Spreader::spread`] in the sense
    /// `<S F, u>_grid h³ = <F, S* u>`.
    pub fn interpolate(&self, field: &[f64], c: usize, out: &mut [f64]) -> Result<(), IbError> {
        self.check_components(c)?;
        self.check_field("field", field.len(), c)?;
        self.check_rows("out", out.len(), c)?;
        // In sorted (tile) order for locality; each point's output row is written by one task.
        let ptr = FieldPtr(out.as_mut_ptr());
        self.members.par_iter().enumerate().with_min_len(256).for_each(|(pos, &i)| {
            // SAFETY: `members` is a permutation of 0..len(), so rows `i` are disjoint, and
            // `out` holds `len() * c` doubles.
            let o = unsafe { std::slice::from_raw_parts_mut(ptr.get().add(i as usize * c), c) };
            self.interpolate_point(field, pos, o);
        });
        Ok(())
    }

    #[inline]
    fn interpolate_point(&self, field: &[f64], i: usize, out: &mut [f64]) {
        let (n, size, p) = (self.grid.n(), self.grid.size(), self.kernel.width());
        match self.placement {
            Placement::Nodes(_) => {
                let (w, f) = self.stencil(i, 0);
                gather(p, n, field, size, w, f, out);
            }
            Placement::Faces => {
                for comp in 0..3 {
                    let (w, f) = self.stencil(i, comp);
                    gather(p, n, &field[comp * size..(comp + 1) * size], size, w, f, &mut out[comp..comp + 1]);
                }
            }
        }
    }
}

/// `out[comp] = Σ φφφ field[comp]` over the `P³` nodes of one point.
///
/// Sums `Σ_{ab} wx_a wy_b u[a][b][k]` into `P` independent accumulators per component and
/// contracts with `wz` at the end, so the loop is not one long dependency chain.
#[inline(always)]
fn gather_p<const P: usize>(n: usize, field: &[f64], size: usize, w: [&[f64]; 3], f: [usize; 3], out: &mut [f64]) {
    let (ix, iy, iz) = (wrapped::<P>(f[0], n), wrapped::<P>(f[1], n), wrapped::<P>(f[2], n));
    let contiguous = f[2] + P <= n;
    let mut acc = [[0.0f64; P]; 6];
    for chunk in 0..out.len().div_ceil(6) {
        let comps = (6 * chunk)..(6 * chunk + 6).min(out.len());
        acc.iter_mut().for_each(|a| *a = [0.0; P]);
        for a in 0..P {
            for b in 0..P {
                let wab = w[0][a] * w[1][b];
                let row = (ix[a] * n + iy[b]) * n;
                for (slot, comp) in comps.clone().enumerate() {
                    let r = &field[comp * size + row..][..n];
                    let acc = &mut acc[slot];
                    if contiguous {
                        let src: &[f64; P] = r[f[2]..f[2] + P].try_into().expect("P nodes");
                        for k in 0..P {
                            acc[k] += wab * src[k];
                        }
                    } else {
                        for k in 0..P {
                            acc[k] += wab * r[iz[k]];
                        }
                    }
                }
            }
        }
        for (slot, comp) in comps.enumerate() {
            out[comp] = (0..P).map(|k| acc[slot][k] * w[2][k]).sum();
        }
    }
}

#[inline]
fn gather(p: usize, n: usize, field: &[f64], size: usize, w: [&[f64]; 3], f: [usize; 3], out: &mut [f64]) {
    by_width!(p, gather_p, n, field, size, w, f, out)
}

/// One-shot `S*[u]` of `field` (`c × n³`) at `points` (`M × 3`); returns `M × c` values.
pub fn interpolate(
    grid: Grid,
    kernel: &'static dyn Kernel,
    placement: Placement,
    field: &[f64],
    c: usize,
    points: &[f64],
) -> Result<Vec<f64>, IbError> {
    let mut sp = Spreader::new(grid, kernel, placement);
    sp.set_points(points)?;
    let mut out = vec![0.0; c * sp.len()];
    sp.interpolate(field, c, &mut out)?;
    Ok(out)
}
