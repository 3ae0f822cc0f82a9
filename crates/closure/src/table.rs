//! Evaluator of the fitted eigenframe moments: piecewise tensor Chebyshev on the mapped square.
//!
//! The ordered eigenvalues `μ1 ≥ μ2 ≥ μ3` (sum 1) map to `r = 1 - 3μ3`,
//! `s = (μ1 - μ2)/(μ1 + μ2 - 2μ3)` in `[0, 1]²`; the table holds, per patch of a tensor mesh, the
//! Chebyshev coefficients of `g_k = (S_k - S_k^iso)/r` for `S_k = S_1111, S_1122, S_2222` (see
//! `python/activefiber/closure/table.py`, which writes them). The remaining `S_iijj` follow from
//! `Σ_j S_iijj = μ_i`, so the trace identities hold to round-off and `Q = I/3` gives the isotropic
//! tensor exactly.

use crate::error::ClosureError;
use crate::simd::{Quad, Real};

/// Largest supported polynomial degree per variable.
pub const MAX_DEGREE: usize = 63;
const S_ISO: [f64; 3] = [1.0 / 5.0, 1.0 / 15.0, 1.0 / 5.0];
/// Stored coefficients per `(i, j)`: the three moments and a zero.
const PAD: usize = 4;
/// The widest [`Real`] type's lane count this module is ready for.
const MAX_LANES: usize = 4;

/// Piecewise Chebyshev table of the three fitted eigenframe moments.
#[derive(Debug, Clone)]
pub struct MomentTable {
    r_axis: Axis,
    s_axis: Axis,
    n: usize,
    /// Largest `i + j` of a nonzero coefficient: the terms kept form the triangle `i + j <= d`
    /// (the file zeroes the terms whose sum is below its accuracy; see `closure/fit.py`).
    total_degree: usize,
    /// Values stored per patch, `PAD * terms(n, total_degree)`.
    block: usize,
    /// Per patch `(ir, is)`: the rows `i` of the triangle one after the other, each `[j][k]` with
    /// k = 0, 1, 2 and a zero pad, so the three moments of one term are one 4-wide operation.
    coeffs: Aligned,
}

/// Values on 64-byte boundaries: each term's four values are then one aligned 32-byte load that
/// never straddles a cache line (a plain `Vec<f64>` of this size is 16 bytes off).
#[derive(Debug, Clone)]
struct Aligned {
    lines: Vec<Line>,
    len: usize,
}

#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f64; 8]);

impl Aligned {
    fn new(values: &[f64]) -> Self {
        let mut lines = vec![Line([0.0; 8]); values.len().div_ceil(8)];
        for (i, &v) in values.iter().enumerate() {
            lines[i / 8].0[i % 8] = v;
        }
        Aligned { lines, len: values.len() }
    }

    fn len(&self) -> usize {
        self.len
    }

    fn as_ptr(&self) -> *const f64 {
        self.lines.as_ptr() as *const f64
    }
}

fn check_breaks(name: &'static str, b: &[f64]) -> Result<(), ClosureError> {
    let ok = b.len() >= 2
        && b[0] == 0.0
        && b[b.len() - 1] == 1.0
        && b.windows(2).all(|w| w[1] > w[0]);
    if ok {
        Ok(())
    } else {
        Err(ClosureError::Breaks { name, got: b.len() })
    }
}

/// Chebyshev values `T_0(x) .. T_{n-1}(x)`.
#[inline(always)]
fn chebyshev<T: Real, const N: usize>(x: T, n: usize) -> [T; N] {
    let mut t = [T::splat(0.0); N];
    t[0] = T::splat(1.0);
    if n > 1 {
        t[1] = x;
    }
    let x2 = x * 2.0;
    for i in 2..n {
        t[i] = x2.mul_add(t[i - 1], -t[i - 2]);
    }
    t
}

/// Terms `j` kept in row `i` of the triangle `i + j <= d` of an `n x n` table.
#[inline(always)]
const fn row_len(n: usize, d: usize, i: usize) -> usize {
    if i > d {
        0
    } else if d + 1 - i < n {
        d + 1 - i
    } else {
        n
    }
}

/// Terms kept per patch.
const fn terms(n: usize, d: usize) -> usize {
    let mut t = 0;
    let mut i = 0;
    while i < n {
        t += row_len(n, d, i);
        i += 1;
    }
    t
}

/// The size of a patch's series: `n` values per variable, the terms `i + j <= d`. A trait so
/// that the shipped sizes are compile-time constants (the loops unroll) and the same code
/// serves any other table at run time.
trait Shape: Copy {
    fn n(self) -> usize;
    fn d(self) -> usize;
}

#[derive(Clone, Copy)]
struct Fixed<const N: usize, const D: usize>;

impl<const N: usize, const D: usize> Shape for Fixed<N, D> {
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn d(self) -> usize {
        D
    }
}

#[derive(Clone, Copy)]
struct Runtime {
    n: usize,
    d: usize,
}

impl Shape for Runtime {
    #[inline(always)]
    fn n(self) -> usize {
        self.n
    }
    #[inline(always)]
    fn d(self) -> usize {
        self.d
    }
}

/// Bounds of the uniform lookup grid that maps a coordinate to its patch without a search:
/// the grid is refined (by powers of two, so that `x * cells` is exact) until no cell holds more
/// than one breakpoint, which makes the lookup one branch-free step; past the largest size, a
/// cell may hold several and the lookup walks them.
const MIN_CELLS: usize = 1024;
const MAX_CELLS: usize = 1 << 16;

/// Breakpoints of one variable with a uniform lookup grid over [0, 1].
#[derive(Debug, Clone)]
struct Axis {
    breaks: Vec<f64>,
    /// `breaks[i + 1]`, and infinity for the last patch, so the step past it is never taken.
    next: Vec<f64>,
    /// `2 / (breaks[i + 1] - breaks[i])`, so the lookup needs no division.
    scale: Vec<f64>,
    /// `first[c]`: the patch containing `c / cells`.
    first: Vec<u16>,
    cells: usize,
    /// Every cell meets at most two patches (one step from `first` suffices).
    one_step: bool,
}

impl Axis {
    fn new(breaks: &[f64]) -> Self {
        let last = breaks.len() - 2;
        let patch_of = |x: f64| (breaks.partition_point(|&v| v <= x).clamp(1, last + 1) - 1) as u16;
        let mut cells = MIN_CELLS;
        let (first, one_step) = loop {
            let first: Vec<u16> = (0..=cells).map(|c| patch_of(c as f64 / cells as f64)).collect();
            let one_step = first.windows(2).all(|w| w[1] <= w[0] + 1);
            if one_step || cells == MAX_CELLS {
                break (first[..cells].to_vec(), one_step);
            }
            cells *= 2;
        };
        let scale = breaks.windows(2).map(|w| 2.0 / (w[1] - w[0])).collect();
        let next = (0..=last).map(|i| if i < last { breaks[i + 1] } else { f64::INFINITY }).collect();
        Axis { breaks: breaks.to_vec(), next, scale, first, cells, one_step }
    }

    fn patches(&self) -> usize {
        self.breaks.len() - 1
    }

    /// Patch index and local coordinate in [-1, 1] of every lane of `x` (in [0, 1]).
    #[inline(always)]
    fn locate<T: Real>(&self, x: T) -> ([usize; MAX_LANES], T) {
        // The lookup cell of x clamped into [0, 1] (a NaN to 0); exact, `cells` being a power of 2.
        let cell = x.max(T::splat(0.0)).min(T::splat(1.0)) * self.cells as f64;
        let (mut patch, mut lo, mut scale) = ([0usize; MAX_LANES], [0.0; MAX_LANES], [0.0; MAX_LANES]);
        for l in 0..T::LANES {
            let (xl, cl) = (x.lane(l), cell.lane(l));
            // SAFETY: 0 <= cl <= cells, finite, so the conversion is exact and in range.
            let c = (unsafe { cl.to_int_unchecked::<u32>() } as usize).min(self.cells - 1);
            let mut i = self.first[c] as usize;
            if self.one_step {
                i += (xl >= self.next[i]) as usize;
            } else {
                while xl >= self.next[i] {
                    i += 1;
                }
            }
            (patch[l], lo[l], scale[l]) = (i, self.breaks[i], self.scale[i]);
        }
        // SAFETY: `T::LANES <= MAX_LANES` values.
        let (lo, scale) = unsafe { (T::load(lo.as_ptr()), T::load(scale.as_ptr())) };
        (patch, ((x - lo) * scale - 1.0).clamp(-1.0, 1.0))
    }
}

impl MomentTable {
    /// Build from the arrays of the coefficient file: breakpoints in r and s (from 0 to 1,
    /// increasing), the degree, and `coeffs` in C order `(patches_r, patches_s, 3, degree+1, degree+1)`.
    pub fn new(r_breaks: &[f64], s_breaks: &[f64], degree: usize, coeffs: &[f64]) -> Result<Self, ClosureError> {
        check_breaks("r_breaks", r_breaks)?;
        check_breaks("s_breaks", s_breaks)?;
        if degree > MAX_DEGREE {
            return Err(ClosureError::Degree(degree));
        }
        let n = degree + 1;
        let patches = (r_breaks.len() - 1) * (s_breaks.len() - 1);
        let expected = patches * 3 * n * n;
        if coeffs.len() != expected {
            return Err(ClosureError::Coeffs { got: coeffs.len(), expected });
        }
        let source = |p: usize, k: usize, i: usize, j: usize| coeffs[p * 3 * n * n + (k * n + i) * n + j];
        let mut total_degree = 0;
        for p in 0..patches {
            for k in 0..3 {
                for i in 0..n {
                    for j in 0..n {
                        if source(p, k, i, j) != 0.0 {
                            total_degree = total_degree.max(i + j);
                        }
                    }
                }
            }
        }
        let block = PAD * terms(n, total_degree);
        let mut packed = vec![0.0; patches * block];
        for p in 0..patches {
            let mut t = p * block;
            for i in 0..n {
                for j in 0..row_len(n, total_degree, i) {
                    for k in 0..3 {
                        packed[t + k] = source(p, k, i, j);
                    }
                    t += PAD;
                }
            }
        }
        Ok(MomentTable { r_axis: Axis::new(r_breaks), s_axis: Axis::new(s_breaks), n, total_degree, block, coeffs: Aligned::new(&packed) })
    }

    /// `Σ_{i+j<=D} c_kij T_i(x) T_j(y)` for k = 0, 1, 2 at lane `l` of the Chebyshev values
    /// `tx[i] = T_i(x)`, `ty[j] = T_j(y)` (lanes as stored by [`lanes`]), on the patch whose
    /// terms start at `c`, the three moments of a term in one [`Quad`].
    ///
    /// # Safety
    /// `c` must point at a patch of `PAD * terms(N, D)` values.
    #[inline(always)]
    unsafe fn point_sum<T: Real, S: Shape, const N: usize>(shape: S, c: *const f64, tx: &[T; N], ty: &[T; N], l: usize) -> [f64; 3] {
        type Q<T> = <T as Real>::Quad;
        let (n, d) = (shape.n(), shape.d());
        let mut g = Q::<T>::zero();
        let mut t = 0;
        for i in 0..n {
            let mut acc = Q::<T>::zero();
            for j in 0..row_len(n, d, i) {
                acc = acc.add_mul(unsafe { Q::<T>::load(c.add(PAD * (t + j))) }, ty[j].lane(l));
            }
            g = g.add_mul(acc, tx[i].lane(l));
            t += row_len(n, d, i);
        }
        g.first3()
    }

    /// The same sum for every lane of `T` on one patch they all share (the usual case on a grid,
    /// where neighbouring points have nearby Q), vectorized over the lanes with the coefficients
    /// broadcast. Per lane the operations and their order are those of `point_sum`, so the
    /// result is bitwise equal.
    ///
    /// # Safety
    /// As `point_sum`.
    #[inline(always)]
    unsafe fn shared_sum<T: Real, S: Shape, const N: usize>(shape: S, c: *const f64, tx: &[T; N], ty: &[T; N]) -> [T; 3] {
        let (n, d) = (shape.n(), shape.d());
        let zero = T::splat(0.0);
        let mut g = [zero; 3];
        // One moment at a time: the `ty` vectors, one accumulator and the sum then fit in the
        // registers (all three moments at once spilled, and cost more than the point sums).
        for k in 0..3 {
            let mut t = 0;
            for i in 0..n {
                let mut acc = zero;
                for j in 0..row_len(n, d, i) {
                    acc = T::splat(unsafe { *c.add(PAD * (t + j) + k) }).mul_add(ty[j], acc);
                }
                g[k] = acc.mul_add(tx[i], g[k]);
                t += row_len(n, d, i);
            }
        }
        g
    }

    /// The sums for all lanes of one located vector, each at the patch starting at `bases[l]`;
    /// `N` bounds the degree.
    #[inline(always)]
    fn sums<T: Real, S: Shape, const N: usize>(&self, shape: S, at: &Located<T>) -> [T; 3] {
        debug_assert!(shape.n() <= N && PAD * terms(shape.n(), shape.d()) == self.block);
        let bases = &at.bases;
        debug_assert!(bases[..T::LANES].iter().all(|&b| b + self.block <= self.coeffs.len()));
        let tx: [T; N] = chebyshev(at.x, shape.n());
        let ty: [T; N] = chebyshev(at.y, shape.n());
        let c = self.coeffs.as_ptr();
        // SAFETY: every base is `patch * block` for a patch index from `Axis::locate` (below the
        // patch count), and `coeffs` holds `patches * block` values (`MomentTable::new`).
        unsafe {
            if T::LANES > 1 && bases[1..T::LANES].iter().all(|&b| b == bases[0]) {
                Self::shared_sum::<T, S, N>(shape, c.add(bases[0]), &tx, &ty)
            } else {
                let mut g = [[0.0; MAX_LANES]; 3];
                for l in 0..T::LANES {
                    let gl = Self::point_sum::<T, S, N>(shape, c.add(bases[l]), &tx, &ty, l);
                    for k in 0..3 {
                        g[k][l] = gl[k];
                    }
                }
                // SAFETY: `T::LANES <= MAX_LANES` values.
                [T::load(g[0].as_ptr()), T::load(g[1].as_ptr()), T::load(g[2].as_ptr())]
            }
        }
    }

    /// The patch and local coordinates of every lane of `mu` (feasible, ordered eigenvalues).
    #[inline(always)]
    fn locate<T: Real>(&self, mu: &[T; 3]) -> Located<T> {
        let [m1, m2, m3] = *mu;
        let r = T::splat(1.0) - m3 * 3.0;
        let den = m1 + m2 - m3 * 2.0;
        let spread = den.gt(T::splat(0.0));
        let s = T::select(spread, ((m1 - m2) / T::select(spread, den, T::splat(1.0))).clamp(0.0, 1.0), T::splat(0.5));
        assert!(T::LANES <= MAX_LANES);
        let (ir, x) = self.r_axis.locate(r);
        let (is, y) = self.s_axis.locate(s);
        let mut bases = [0usize; MAX_LANES];
        for l in 0..T::LANES {
            bases[l] = (ir[l] * self.s_axis.patches() + is[l]) * self.block;
        }
        Located { r, x, y, bases }
    }

    /// The moments from the fitted `g` (the trace identities close the rest).
    #[inline(always)]
    fn assemble<T: Real>(mu: &[T; 3], r: T, g: [T; 3]) -> [[T; 3]; 3] {
        let [m1, m2, m3] = *mu;
        let s11 = r * g[0] + S_ISO[0];
        let s12 = r * g[1] + S_ISO[1];
        let s22 = r * g[2] + S_ISO[2];
        let s13 = m1 - s11 - s12;
        let s23 = m2 - s12 - s22;
        let s33 = m3 - s13 - s23;
        [[s11, s12, s13], [s12, s22, s23], [s13, s23, s33]]
    }

    /// `moments` of the first `n` vectors of a block, stage by stage over the block (locate,
    /// then the sums, then the assembly), so that the processor overlaps the dependency chains of
    /// consecutive points. Same operations per lane as [`MomentTable::moments`], same bits.
    #[inline(always)]
    pub fn moments_block<T: Real, const B: usize>(&self, mu: &[[T; 3]; B], n: usize, out: &mut [[[T; 3]; 3]; B]) {
        let mut at = [Located::placeholder(); B];
        for v in 0..n {
            at[v] = self.locate(&mu[v]);
        }
        let (nd, d) = (self.n, self.total_degree);
        let mut g = [[T::splat(0.0); 3]; B];
        macro_rules! run {
            ($shape:expr, $n:expr) => {
                for v in 0..n {
                    g[v] = self.sums::<T, _, { $n }>($shape, &at[v]);
                }
            };
        }
        match (nd, d) {
            (10, 8) => run!(Fixed::<10, 8>, 10),
            (10, 7) => run!(Fixed::<10, 7>, 10),
            (10, 18) => run!(Fixed::<10, 18>, 10),
            _ if nd <= 16 => run!(Runtime { n: nd, d }, 16),
            _ => run!(Runtime { n: nd, d }, MAX_DEGREE + 1),
        }
        for v in 0..n {
            out[v] = Self::assemble(&mu[v], at[v].r, g[v]);
        }
    }

    /// Polynomial degree per variable.
    pub fn degree(&self) -> usize {
        self.n - 1
    }

    /// Largest `i + j` of the terms evaluated.
    pub fn total_degree(&self) -> usize {
        self.total_degree
    }

    /// Eigenframe moments `S_iijj` (symmetric 3x3) for feasible ordered eigenvalues `mu`, for
    /// one point (`T = f64`) or one per lane. The patch sums run lane by lane (each point has its
    /// own patch), vectorized over the three moments; the rest over the lanes.
    #[inline(always)]
    pub fn moments<T: Real>(&self, mu: [T; 3]) -> [[T; 3]; 3] {
        let mut out = [[[T::splat(0.0); 3]; 3]; 1];
        self.moments_block(&[mu], 1, &mut out);
        out[0]
    }
}

/// Where the lanes of one vector fall in the table.
#[derive(Clone, Copy)]
struct Located<T> {
    r: T,
    /// Local coordinates in [-1, 1] on the patch.
    x: T,
    y: T,
    /// Per lane, the index of the patch's first coefficient.
    bases: [usize; MAX_LANES],
}

impl<T: Real> Located<T> {
    fn placeholder() -> Self {
        let z = T::splat(0.0);
        Located { r: z, x: z, y: z, bases: [0; MAX_LANES] }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A table whose g vanishes: S_1111 = S_2222 = 1/5, S_1122 = 1/15 everywhere.
    pub(crate) fn flat_table() -> MomentTable {
        MomentTable::new(&[0.0, 0.5, 1.0], &[0.0, 1.0], 2, &[0.0; 2 * 3 * 9]).unwrap()
    }

    #[test]
    fn rows_sum_to_eigenvalues_and_isotropic_value_exact() {
        let t = flat_table();
        let s = t.moments([1.0 / 3.0; 3]);
        assert_eq!(s[0][0], 0.2);
        assert_eq!(s[0][1], 1.0 / 15.0);
        assert!((s[2][2] - 0.2).abs() < 1e-16);
        let mu = [0.6, 0.3, 0.1];
        let s = t.moments(mu);
        for i in 0..3 {
            assert!((s[i].iter().sum::<f64>() - mu[i]).abs() < 1e-16);
        }
    }

    #[test]
    fn chebyshev_patch_reproduces_polynomial() {
        // g_0 = T_1(x) on the single patch r in [0, 1]: x = 2r - 1, so S_1111 = 1/5 + r (2r - 1).
        let mut c = vec![0.0; 3 * 4];
        c[2] = 1.0; // k = 0, i = 1, j = 0
        let t = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], 1, &c).unwrap();
        let mu = [0.5, 0.3, 0.2];
        let r = 1.0 - 3.0 * 0.2;
        assert!((t.moments(mu)[0][0] - (0.2 + r * (2.0 * r - 1.0))).abs() < 1e-15);
    }

    #[test]
    fn lookup_finds_the_patch_of_every_coordinate() {
        // A mesh graded like the shipped one (one step from the grid suffices) and one with two
        // breakpoints inside one cell of the finest grid (the lookup walks).
        let graded: Vec<f64> = (0..=8).map(|i| i as f64 * 0.75 / 8.0).chain((1..18).map(|k| 1.0 - 0.25 * 0.5f64.powf(k as f64 / 2.0))).chain([1.0]).collect();
        let steep = vec![0.0, 0.3, 0.5, 0.5 + 1e-6, 0.5 + 2e-6, 0.9999, 0.99999, 1.0];
        for (breaks, one_step) in [(graded, true), (steep, false)] {
            let axis = Axis::new(&breaks);
            assert_eq!(axis.one_step, one_step);
            let probes = (0..=20000).map(|k| 1.0 - (k as f64 / 20000.0).powi(4)).chain((0..=100).map(|k| 0.5 + k as f64 * 3e-8)).chain(breaks.iter().copied());
            for x in probes {
                let (i, local) = axis.locate(x);
                let i = i[0];
                assert!(breaks[i] <= x && (x < breaks[i + 1] || i == breaks.len() - 2), "{x} -> {i}");
                assert!((-1.0..=1.0).contains(&local));
            }
            let (i, local) = axis.locate(f64::NAN);
            assert!(i[0] == 0 && local.is_nan());
        }
    }

    #[test]
    fn high_degree_path_matches_low_degree_path() {
        // The same polynomial g_1 = T_1(y) stored at degree 1 and at degree 20.
        let (lo, hi) = (1usize, 20usize);
        let mut c_lo = vec![0.0; 3 * (lo + 1) * (lo + 1)];
        let mut c_hi = vec![0.0; 3 * (hi + 1) * (hi + 1)];
        c_lo[(lo + 1) * (lo + 1) + 1] = 1.0; // k = 1, i = 0, j = 1
        c_hi[(hi + 1) * (hi + 1) + 1] = 1.0;
        let t_lo = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], lo, &c_lo).unwrap();
        let t_hi = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], hi, &c_hi).unwrap();
        let mu = [0.55, 0.3, 0.15];
        assert_eq!(t_lo.moments(mu), t_hi.moments(mu));
    }

    #[test]
    fn zero_terms_beyond_the_triangle_are_skipped_exactly() {
        // The same series stored dense (degree 3, all 16 terms) and with a zeroed corner: the
        // evaluator keeps the triangle i + j <= 3 and gives the same moments.
        let n = 4;
        let dense: Vec<f64> = (0..3 * n * n).map(|t| 0.01 * (t as f64).sin()).collect();
        let tri: Vec<f64> = dense.iter().enumerate().map(|(t, &v)| if (t / n) % n + t % n <= 3 { v } else { 0.0 }).collect();
        let full = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], n - 1, &dense).unwrap();
        let cut = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], n - 1, &tri).unwrap();
        assert_eq!((full.total_degree(), cut.total_degree()), (6, 3));
        let mu = [0.5, 0.3, 0.2];
        let (r, s) = (1.0 - 3.0 * 0.2, 0.2 / 0.4);
        let (x, y) = (2.0 * r - 1.0, 2.0 * s - 1.0);
        let t = |k: usize, v: f64| (k as f64 * v.acos()).cos();
        let g: f64 = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).filter(|&(i, j)| i + j <= 3).map(|(i, j)| tri[i * n + j] * t(i, x) * t(j, y)).sum();
        assert!((cut.moments(mu)[0][0] - (0.2 + r * g)).abs() < 1e-15);
        let g_full: f64 = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| dense[i * n + j] * t(i, x) * t(j, y)).sum();
        assert!((full.moments(mu)[0][0] - (0.2 + r * g_full)).abs() < 1e-15);
    }

    #[test]
    fn bad_coefficient_count_is_rejected() {
        let e = MomentTable::new(&[0.0, 1.0], &[0.0, 1.0], 2, &[0.0; 5]).unwrap_err();
        assert_eq!(e, ClosureError::Coeffs { got: 5, expected: 27 });
    }
}
