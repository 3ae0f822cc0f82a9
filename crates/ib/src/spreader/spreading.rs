//! Spreading `S[w Φ]` from the points onto the grid: the colour-by-colour parallel sweep over
//! tiles, the per-point splat monomorphized by kernel width, and the one-shot [`spread`]. Apart
//! from the weights and tiles it reads (parent module) and from interpolation, which only reads
//! the field.

use super::{by_width, wrapped, FieldPtr, Placement, Spreader};
use crate::kernels::Kernel;
use crate::IbError;
use activefiber_grid::Grid;
use rayon::prelude::*;

impl Spreader {
    /// `out = S[w Φ]`: spread `values` (`len() × c`, row-major) times the optional per-point
    /// `weights` into `out` (`c × n³`, overwritten). Each node of `out` is
    /// `Σ_m w_m Φ_m δ_h(x - X_m)` with `δ_h = h⁻³ φφφ`.
    pub fn spread(&self, values: &[f64], c: usize, weights: Option<&[f64]>, out: &mut [f64]) -> Result<(), IbError> {
        self.check_field("field", out.len(), c)?;
        out.par_iter_mut().with_min_len(4096).for_each(|v| *v = 0.0);
        self.spread_add(values, c, weights, out)
    }

    /// `out += S[w Φ]`, as [`Spreader::spread`] but accumulating (e.g. fiber forces and sphere
    /// multipliers into one force field).
    pub fn spread_add(&self, values: &[f64], c: usize, weights: Option<&[f64]>, out: &mut [f64]) -> Result<(), IbError> {
        self.check_components(c)?;
        self.check_rows("values", values.len(), c)?;
        if let Some(w) = weights {
            self.check_len("weights", w.len(), self.npoints, || "one weight per point".into())?;
        }
        self.check_field("field", out.len(), c)?;
        let ptr = FieldPtr(out.as_mut_ptr());
        let scale = self.grid.h().powi(-3);
        for ids in &self.colour_tiles {
            ids.par_iter().for_each(|&t| {
                let n = self.grid.n();
                for pos in self.start[t * n]..self.start[(t + 1) * n] {
                    let i = self.members[pos] as usize;
                    let wm = scale * weights.map_or(1.0, |w| w[i]);
                    // SAFETY: `ptr` points to `c * size` doubles; every index below is
                    // `comp * size + idx` with `idx < size`. Tiles of one colour are separated
                    // by a full tile (>= width cells) along x or y, and a point touches only
                    // nodes within width/2 cells of its own tile, so concurrent tasks write
                    // disjoint nodes.
                    unsafe { self.spread_point(ptr.get(), pos, &values[i * c..(i + 1) * c], wm) };
                }
            });
        }
        Ok(())
    }

    /// # Safety
    /// `field` must point to `c * n³` doubles that no other thread touches near point `i`.
    #[inline]
    unsafe fn spread_point(&self, field: *mut f64, i: usize, v: &[f64], scale: f64) {
        let size = self.grid.size();
        match self.placement {
            Placement::Nodes(_) => {
                let (w, f) = self.stencil(i, 0);
                // SAFETY: forwarded from the caller.
                unsafe { dispatch_splat(self.kernel.width(), self.grid.n(), field, size, w, f, v, scale) };
            }
            Placement::Faces => {
                for (comp, vc) in v.iter().enumerate() {
                    let (w, f) = self.stencil(i, comp);
                    // SAFETY: component `comp` starts `comp * size` doubles in.
                    unsafe {
                        let base = field.add(comp * size);
                        dispatch_splat(self.kernel.width(), self.grid.n(), base, size, w, f, std::slice::from_ref(vc), scale)
                    };
                }
            }
        }
    }

}

/// Add `scale * φφφ * v[comp]` to the `P³` nodes of one point, every component.
///
/// # Safety
/// `field` must point to `v.len() * size` doubles, none of which another thread accesses for
/// the nodes touched here.
#[inline(always)]
unsafe fn splat<const P: usize>(n: usize, field: *mut f64, size: usize, w: [&[f64]; 3], f: [usize; 3], v: &[f64], scale: f64) {
    let (ix, iy) = (wrapped::<P>(f[0], n), wrapped::<P>(f[1], n));
    let wz: [f64; P] = std::array::from_fn(|k| w[2][k]);
    let contiguous = f[2] + P <= n;
    let iz = wrapped::<P>(f[2], n);
    for a in 0..P {
        let wa = scale * w[0][a];
        for b in 0..P {
            let wab = wa * w[1][b];
            let row = (ix[a] * n + iy[b]) * n;
            for (comp, &vc) in v.iter().enumerate() {
                let q = wab * vc;
                // SAFETY: `row + iz[k] < size` (and `row + f[2] + P <= row + n <= size` on the
                // contiguous path) and `comp < v.len()`; exclusivity from the caller.
                unsafe {
                    let base = field.add(comp * size + row);
                    if contiguous {
                        let dst = &mut *(base.add(f[2]) as *mut [f64; P]);
                        for k in 0..P {
                            dst[k] += q * wz[k];
                        }
                    } else {
                        for k in 0..P {
                            *base.add(iz[k]) += q * wz[k];
                        }
                    }
                }
            }
        }
    }
}

/// # Safety
/// As for [`splat`].
#[inline]
unsafe fn dispatch_splat(p: usize, n: usize, field: *mut f64, size: usize, w: [&[f64]; 3], f: [usize; 3], v: &[f64], scale: f64) {
    // SAFETY: forwarded.
    unsafe { by_width!(p, splat, n, field, size, w, f, v, scale) }
}

/// One-shot `S[w Φ]` for `points` (`M × 3`) and `values` (`M × c`); returns the `c × n³` field.
pub fn spread(
    grid: Grid,
    kernel: &'static dyn Kernel,
    placement: Placement,
    points: &[f64],
    values: &[f64],
    c: usize,
    weights: Option<&[f64]>,
) -> Result<Vec<f64>, IbError> {
    let mut sp = Spreader::new(grid, kernel, placement);
    sp.set_points(points)?;
    let mut out = vec![0.0; c * grid.size()];
    sp.spread(values, c, weights, &mut out)?;
    Ok(out)
}
