//! Block-diagonal factors of the mobility matrices on a reflection-symmetric marker set.
//!
//! On markers invariant under `G = Z₂³` (`crate::symmetric`), `S = B* L⁻¹ B` commutes with the
//! reflections `P_g`, where `P_g` moves the value at marker `m`, component `c`, to marker
//! `g·m` with the sign `s_c(g)` (`-1` where `g` negates axis `c`: the velocity's sign rule; a
//! scalar has no sign). The vectors `v_p(i, c) = Σ_g χ_p(g) P_g e(i, c)` of the octant
//! markers `i` span the parity class `p`, which `S` maps to itself:
//!
//! ```text
//! S v_p(j, d) = Σ_(i,c) S_p[(i,c),(j,d)] v_p(i, c),   S_p[(i,c),(j,d)] = Σ_g χ_p(g) s_d(g) S[(i,c),(g·j,d)]
//! ```
//!
//! so `S` is 8 symmetric positive definite blocks of `c N₀` (`N₀ = N/8`). Their entries need
//! the rows of the octant markers only, which by the symmetry of `S` are its columns: one
//! periodic solve per octant marker and component. A solve projects the data onto the classes,
//! `β_p(i,c) = (1/8) Σ_g χ_p(g) s_c(g) b(g·i, c)` (O(N)), solves `S_p ξ_p = β_p` with the
//! block's Cholesky factor, and sums back, `x(g·i, c) = Σ_p χ_p(g) s_c(g) ξ_p(i, c)`. Memory and
//! traffic are `Σ_p (c N₀)² = (c N)²/8`, the factorization `8 (c N₀)³/3`, 1/64 of the dense one.

use crate::mobility::{form_columns, Formation, Operator};
use crate::spd::{check_tikhonov, inverse_norm1_estimate};
use crate::symmetric::{sign, GROUP};
use crate::{Markers, SpdFactor, SphereError};
use activefiber_grid::Grid;
use activefiber_ib::Kernel;
use faer::{Mat, MatMut, Par};
use rayon::prelude::*;

/// The 8 factors of one mobility matrix on a symmetric marker set.
pub struct BlockFactor {
    blocks: Vec<SpdFactor>,
    /// Unknowns per marker: 3 (Stokes, components with the velocity's signs) or 1 (scalar).
    components: usize,
    /// Markers per octant.
    n0: usize,
    /// The shift added to the diagonal of the whole matrix (and so of every block).
    pub shift: f64,
    /// Estimate of the 1-norm condition number of the whole (shifted) matrix.
    pub condition: f64,
    /// The data projected onto the classes: block `p` at `p · c N₀ · cols`, column-major.
    classes: Vec<f64>,
}

/// The sign twist `t_c` of component `c`'s data: `s_c(g) = χ_(t_c)(g)` (the velocity component
/// `c` changes sign where `g` negates axis `c`; a scalar never does).
fn twist(c: usize, components: usize) -> usize {
    if components == 3 {
        1 << c
    } else {
        0
    }
}

/// The character of the parity class `p` on component `c`'s data under `g`: `χ_p(g) s_c(g)`.
fn class_sign(p: usize, c: usize, components: usize, g: usize) -> f64 {
    sign(p ^ twist(c, components), g)
}

impl BlockFactor {
    /// Form the 8 blocks of the mobility of `op` from the columns of the octant markers and
    /// factor them (`tikhonov × mean diag` of the whole matrix added to every block).
    pub fn form(grid: Grid, kernel: &'static dyn Kernel, markers: &Markers, op: Operator, tikhonov: f64) -> Result<Self, SphereError> {
        check_tikhonov(tikhonov)?;
        let n0 = markers.octant.ok_or_else(|| SphereError::Invalid { name: "markers", value: format!("{} unstructured markers", markers.len()), allowed: "a reflection-symmetric set (Markers::symmetric) for block factors".into() })?;
        let c = op.components();
        let dim = c * n0;
        // columns (i, c) of the octant markers come first in the (marker, component) order
        let cols = form_columns(grid, kernel, &markers.points, op, Formation::Spectral, dim)?;
        let mean_diag = (0..dim).map(|j| cols[(j, j)]).sum::<f64>() / dim as f64;
        let shift = tikhonov * mean_diag;
        // ‖S + σI‖₁: every column of S is a signed permutation of an octant column
        let norm1 = (0..dim).map(|j| cols.col(j).iter().map(|v| v.abs()).sum::<f64>() - cols[(j, j)].abs() + (cols[(j, j)] + shift).abs()).fold(0.0, f64::max);
        let blocks = (0..GROUP)
            .into_par_iter()
            .map(|p| {
                // S_p[(i,c),(j,d)] = Σ_g χ_p(g) s_d(g) S[(g·j,d),(i,c)]
                let block = Mat::<f64>::from_fn(dim, dim, |row, col| {
                    let (j, d) = (col / c, col % c);
                    (0..GROUP).map(|g| class_sign(p, d, c, g) * cols[(c * (g * n0 + j) + d, row)]).sum()
                });
                SpdFactor::with_shift(block, shift)
            })
            .collect::<Result<Vec<_>, _>>()?;
        drop(cols);
        if crate::interrupt::requested() {
            return Err(SphereError::Interrupted);
        }
        Self::from_blocks(blocks, c, shift, f64::NAN).map(|mut f| {
            f.condition = norm1 * inverse_norm1_estimate(GROUP * dim, |x| f.solve_in_place(x));
            f
        })
    }

    /// Rebuild from 8 stored blocks of equal size (from the cache).
    pub(crate) fn from_blocks(blocks: Vec<SpdFactor>, components: usize, shift: f64, condition: f64) -> Result<Self, SphereError> {
        let dim = blocks.first().map_or(0, |b| b.dim());
        if blocks.len() != GROUP || dim == 0 || !dim.is_multiple_of(components) || blocks.iter().any(|b| b.dim() != dim) {
            let dims: Vec<usize> = blocks.iter().map(|b| b.dim()).collect();
            return Err(SphereError::Invalid { name: "blocks", value: format!("{dims:?}"), allowed: format!("{GROUP} blocks of one size, a multiple of {components}") });
        }
        Ok(BlockFactor { blocks, components, n0: dim / components, shift, condition, classes: Vec::new() })
    }

    /// The whole matrix's dimension, `8 c N₀`.
    pub fn dim(&self) -> usize {
        GROUP * self.components * self.n0
    }

    pub fn blocks(&self) -> &[SpdFactor] {
        &self.blocks
    }

    pub fn bytes(&self) -> u64 {
        self.blocks.iter().map(|b| b.bytes()).sum()
    }

    /// Overwrite the columns of `rhs` (rows in the (marker, component) order of the whole
    /// matrix) with `S⁻¹ rhs`. Allocates only on the first call with a new column count.
    pub fn solve_in_place(&mut self, mut rhs: MatMut<'_, f64>) {
        let (c, n0, ncols) = (self.components, self.n0, rhs.ncols());
        let bdim = c * n0;
        let per = bdim * ncols;
        self.classes.resize(GROUP * per, 0.0);
        // β_p(i,c) = (1/8) Σ_g χ_p(g) s_c(g) b(g·i, c): one 8-point Walsh-Hadamard transform
        // per octant marker and component (χ_p(g) s_c(g) = χ_(p ⊕ t_c)(g), t_c the sign twist)
        for col in 0..ncols {
            let src = rhs.as_ref().col(col);
            for i in 0..n0 {
                for d in 0..c {
                    let mut w: [f64; GROUP] = std::array::from_fn(|g| src[c * (g * n0 + i) + d]);
                    walsh_hadamard(&mut w);
                    let t = twist(d, c);
                    for p in 0..GROUP {
                        self.classes[p * per + col * bdim + c * i + d] = 0.125 * w[p ^ t];
                    }
                }
            }
        }
        // one triangular pair per block, the blocks on the pool's threads (each sequential:
        // the result does not depend on the thread count)
        self.classes.par_chunks_exact_mut(per).zip(self.blocks.par_iter()).for_each(|(class, block)| {
            block.solve_in_place_with(MatMut::from_column_major_slice_mut(class, bdim, ncols), Par::Seq);
        });
        // x(g·i, c) = Σ_p χ_p(g) s_c(g) ξ_p(i, c) = Σ_q χ_q(g) ξ_(q ⊕ t_c)(i, c)
        for col in 0..ncols {
            let mut dst = rhs.as_mut().col_mut(col);
            for i in 0..n0 {
                for d in 0..c {
                    let (t, at) = (twist(d, c), col * bdim + c * i + d);
                    let mut w: [f64; GROUP] = std::array::from_fn(|q| self.classes[(q ^ t) * per + at]);
                    walsh_hadamard(&mut w);
                    for (g, v) in w.iter().enumerate() {
                        dst[c * (g * n0 + i) + d] = *v;
                    }
                }
            }
        }
    }
}

/// `w_q ← Σ_g (-1)^{|q ∧ g|} w_g` in place (3 butterfly passes).
fn walsh_hadamard(w: &mut [f64; GROUP]) {
    let mut span = 1;
    while span < GROUP {
        for start in (0..GROUP).step_by(2 * span) {
            for k in start..start + span {
                let (a, b) = (w[k], w[k + span]);
                w[k] = a + b;
                w[k + span] = a - b;
            }
        }
        span *= 2;
    }
}

/// The factor of a mobility matrix whichever marker set made it: dense (any markers) or 8
/// blocks (a reflection-symmetric set). The constrained solvers take either.
pub enum BoundaryFactor {
    Dense(SpdFactor),
    Blocks(BlockFactor),
}

impl From<SpdFactor> for BoundaryFactor {
    fn from(f: SpdFactor) -> Self {
        BoundaryFactor::Dense(f)
    }
}

impl From<BlockFactor> for BoundaryFactor {
    fn from(f: BlockFactor) -> Self {
        BoundaryFactor::Blocks(f)
    }
}

impl BoundaryFactor {
    /// Form and factor the mobility of `op` on `markers`: 8 blocks on a symmetric set, one
    /// dense matrix otherwise.
    pub fn form(grid: Grid, kernel: &'static dyn Kernel, markers: &Markers, op: Operator, tikhonov: f64) -> Result<Self, SphereError> {
        Ok(match markers.octant {
            Some(_) => BlockFactor::form(grid, kernel, markers, op, tikhonov)?.into(),
            None => SpdFactor::new(crate::mobility::form(grid, kernel, &markers.points, op)?, tikhonov)?.into(),
        })
    }

    /// The whole matrix's dimension (`c N`).
    pub fn dim(&self) -> usize {
        match self {
            BoundaryFactor::Dense(f) => f.dim(),
            BoundaryFactor::Blocks(f) => f.dim(),
        }
    }

    pub fn condition(&self) -> f64 {
        match self {
            BoundaryFactor::Dense(f) => f.condition,
            BoundaryFactor::Blocks(f) => f.condition,
        }
    }

    pub fn shift(&self) -> f64 {
        match self {
            BoundaryFactor::Dense(f) => f.shift,
            BoundaryFactor::Blocks(f) => f.shift,
        }
    }

    /// Bytes held by the factor (the dense one, or the sum of the blocks: 1/8 of it).
    pub fn bytes(&self) -> u64 {
        match self {
            BoundaryFactor::Dense(f) => f.bytes(),
            BoundaryFactor::Blocks(f) => f.bytes(),
        }
    }

    /// The stored factors: the dense one, or the 8 blocks in class order.
    pub fn parts(&self) -> &[SpdFactor] {
        match self {
            BoundaryFactor::Dense(f) => std::slice::from_ref(f),
            BoundaryFactor::Blocks(f) => f.blocks(),
        }
    }

    /// Overwrite the columns of `rhs` with `S⁻¹ rhs` (rows in the (marker, component) order).
    pub fn solve_in_place(&mut self, rhs: MatMut<'_, f64>) {
        match self {
            BoundaryFactor::Dense(f) => f.solve_in_place(rhs),
            BoundaryFactor::Blocks(f) => f.solve_in_place(rhs),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ConstrainedHelmholtz, ConstrainedStokes, DomainOptions, MarkerSet, SphereDomain};
    use activefiber_ib::kernel;

    /// The symmetric markers of the default scene (1.75h, inset -0.45) in a 24³ box of side 3.
    fn scene() -> (Grid, Markers) {
        let grid = Grid::new(24, 3.0).unwrap();
        let d = SphereDomain::new(grid, kernel("bkp6").unwrap(), DomainOptions { markers: MarkerSet::Symmetric, ..Default::default() }).unwrap();
        (grid, d.markers().clone())
    }

    #[test]
    fn test_constrained_solves_with_block_and_dense_factors_agree() {
        let (grid, markers) = scene();
        let k = kernel("bkp6").unwrap();
        let size = grid.size();
        // a smooth force with no symmetry
        let f: Vec<f64> = (0..3 * size).map(|p| ((p % size) as f64 * 0.013 + (p / size) as f64).sin()).collect();
        let mut u = [vec![0.0; 3 * size], vec![0.0; 3 * size]];
        for (out, blocks) in u.iter_mut().zip([true, false]) {
            let factor: BoundaryFactor = if blocks {
                BlockFactor::form(grid, k, &markers, Operator::Stokes, 0.0).unwrap().into()
            } else {
                SpdFactor::new(crate::mobility::form_with(grid, k, &markers.points, Operator::Stokes, Formation::Spectral).unwrap(), 0.0).unwrap().into()
            };
            ConstrainedStokes::new(grid, k, &markers, factor).unwrap().solve(&f, out);
        }
        let scale = u[1].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = u[0].iter().zip(&u[1]).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
        assert!(diff < 1e-10, "constrained Stokes velocities differ by {diff:e}");
        let kappa = 0.01;
        let g: Vec<f64> = (0..6 * size).map(|p| ((p % size) as f64 * 0.007).cos() + (p / size) as f64).collect();
        let b: Vec<f64> = (0..6 * markers.len()).map(|i| (i as f64 * 0.11).sin()).collect();
        let mut phi = [vec![0.0; 6 * size], vec![0.0; 6 * size]];
        for (out, blocks) in phi.iter_mut().zip([true, false]) {
            let op = Operator::Helmholtz { kappa };
            let factor: BoundaryFactor = if blocks {
                BlockFactor::form(grid, k, &markers, op, 0.0).unwrap().into()
            } else {
                SpdFactor::new(crate::mobility::form_with(grid, k, &markers.points, op, Formation::Spectral).unwrap(), 0.0).unwrap().into()
            };
            ConstrainedHelmholtz::new(grid, k, &markers, kappa, factor).unwrap().solve(&g, &b, out);
        }
        let scale = phi[1].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let diff = phi[0].iter().zip(&phi[1]).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / scale;
        assert!(diff < 1e-10, "constrained Helmholtz fields differ by {diff:e}");
    }
}
