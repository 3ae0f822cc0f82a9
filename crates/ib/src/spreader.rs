//! Spreading and interpolation for one point set, with weights computed once per point.
//!
//! Parallel and deterministic: points are binned (stable counting sort) into tiles of the x–y
//! plane whose sides are at least the kernel width. Tiles get one of four colours by the
//! parity of their x and y tile indices; tiles of one colour touch disjoint nodes, so the
//! colours are spread one after the other, each colour's tiles in parallel, writing straight
//! into the field. Every node therefore receives its contributions in a fixed order (colour,
//! then point order within the tile) that depends on the grid and kernel only, never on the
//! number of threads or the scheduling. Interpolation only reads the field and is parallel
//! over points.
//!
//! Here: the placement, the spreader's weights and tiles (built by [`Spreader::set_points`]) and
//! the index helpers both directions share; spreading is in [`spreading`], interpolation in
//! [`interpolation`].

use crate::kernels::{Kernel, MAX_WIDTH};
use crate::IbError;
use activefiber_grid::{Grid, NodeKind};
use rayon::prelude::*;

mod interpolation;
mod spreading;

pub use interpolation::interpolate;
pub use spreading::spread;

/// Where the components of spread values live on the MAC grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// Every component on the same nodes: a `(c, n, n, n)` field.
    Nodes(NodeKind),
    /// A vector on the staggered faces: component `d` on the faces normal to `d`, a
    /// `(3, n, n, n)` field (forces, velocities).
    Faces,
}

impl Placement {
    /// Parse `"center"`, `"face_x"`, `"face_y"`, `"face_z"` or `"faces"`.
    pub fn from_name(name: &str) -> Result<Self, IbError> {
        if name == "faces" {
            return Ok(Placement::Faces);
        }
        NodeKind::from_name(name)
            .map(Placement::Nodes)
            .ok_or_else(|| IbError::UnknownPlacement(name.to_string()))
    }

    /// Node offsets (in cells, along x, y, z) of the weight sets this placement needs: one set
    /// for `Nodes`; centre offsets (set 0) and face offsets (set 1) for `Faces`.
    fn offsets(self) -> Vec<[f64; 3]> {
        match self {
            Placement::Nodes(kind) => vec![[kind.offset(0), kind.offset(1), kind.offset(2)]],
            Placement::Faces => vec![[0.5; 3], [0.0; 3]],
        }
    }
}

/// A raw pointer to an output buffer shared by tasks that write disjoint parts of it.
#[derive(Clone, Copy)]
struct FieldPtr(*mut f64);
// SAFETY: tasks of one colour write disjoint nodes (see `Spreader::spread`); interpolation
// tasks write disjoint rows (see `Spreader::interpolate`).
unsafe impl Send for FieldPtr {}
unsafe impl Sync for FieldPtr {}
impl FieldPtr {
    #[inline]
    fn get(self) -> *mut f64 {
        self.0
    }
}

/// Precomputed weights and tiles of one point set for one grid, kernel and placement.
///
/// Build once, call [`Spreader::set_points`] whenever the points move (buffers are reused), then
/// [`Spreader::spread`] / [`Spreader::interpolate`] as often as needed.
#[derive(Clone)]
pub struct Spreader {
    grid: Grid,
    kernel: &'static dyn Kernel,
    placement: Placement,
    offsets: Vec<[f64; 3]>,
    npoints: usize,
    /// Per sorted position, per weight set, per axis: `P` weights (`npoints * sets * 3 * P`).
    weights: Vec<f64>,
    /// Per sorted position, per weight set, per axis: wrapped index of the first node touched.
    first: Vec<u32>,
    /// Tile of each x (resp. y) cell index, and the number of tiles along x and y.
    tile_of: Vec<u32>,
    tiles: usize,
    /// Tiles of each colour (parity of the x and y tile indices).
    colour_tiles: [Vec<usize>; 4],
    /// Point indices in sorted order, grouped by tile and z cell (CSR over `tiles² n`
    /// buckets): tile `t` is `members[start[t n]..start[(t + 1) n]]`.
    start: Vec<usize>,
    members: Vec<u32>,
    tile_key: Vec<u32>,
    fill: Vec<usize>,
}

impl Spreader {
    /// An empty spreader (no points) for `grid`, `kernel` and `placement`.
    pub fn new(grid: Grid, kernel: &'static dyn Kernel, placement: Placement) -> Self {
        let n = grid.n();
        let p = kernel.width();
        assert!(p % 2 == 0 && p <= MAX_WIDTH, "kernel {} has unsupported width {p}", kernel.name());
        // Tiles per axis: an even number with every tile at least p = 2s cells wide. A point in
        // centre cell c touches nodes c - s ..= c + s along an axis (centre or face offsets), so
        // a tile [a, b) touches a - s ..= b - 1 + s, and tiles two apart (with a tile of >= 2s
        // cells between them) touch disjoint nodes; even counts keep this across the wrap.
        let mut tiles = 2 * (n / (2 * p));
        if tiles < 2 {
            tiles = 1;
        }
        let tile_of = (0..n).map(|i| (i * tiles / n) as u32).collect();
        let colour_tiles = std::array::from_fn(|colour| {
            (0..tiles * tiles)
                .filter(|t| (t / tiles) % 2 == colour / 2 && (t % tiles) % 2 == colour % 2)
                .collect()
        });
        Spreader {
            grid,
            kernel,
            placement,
            offsets: placement.offsets(),
            npoints: 0,
            weights: Vec::new(),
            first: Vec::new(),
            tile_of,
            tiles,
            colour_tiles,
            start: vec![0; tiles * tiles * n + 1],
            members: Vec::new(),
            tile_key: Vec::new(),
            fill: Vec::new(),
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn kernel(&self) -> &'static dyn Kernel {
        self.kernel
    }
    pub fn placement(&self) -> Placement {
        self.placement
    }
    /// Number of points currently set.
    pub fn len(&self) -> usize {
        self.npoints
    }
    pub fn is_empty(&self) -> bool {
        self.npoints == 0
    }
    /// Whether `c` components per point are allowed for this placement.
    fn check_components(&self, c: usize) -> Result<(), IbError> {
        match (self.placement, c) {
            (_, 0) => Err(IbError::NoComponents),
            (Placement::Faces, c) if c != 3 => Err(IbError::StaggeredComponents(c)),
            _ => Ok(()),
        }
    }

    /// Set the points, `points[3m..3m+3]` = `X_m` (any real coordinates; wrapped periodically).
    /// Computes and stores every weight; no allocation when the count does not grow.
    pub fn set_points(&mut self, points: &[f64]) -> Result<(), IbError> {
        if points.len() % 3 != 0 {
            return Err(IbError::Length {
                name: "points",
                got: points.len(),
                expected: 3 * (points.len() / 3),
                what: "3 coordinates per point".into(),
            });
        }
        if let Some(i) = points.iter().position(|v| !v.is_finite()) {
            let m = i / 3;
            let [x, y, z] = [points[3 * m], points[3 * m + 1], points[3 * m + 2]];
            return Err(IbError::NonFinitePoint { index: m, x, y, z });
        }
        let m = points.len() / 3;
        let p = self.kernel.width();
        let sets = self.offsets.len();
        self.npoints = m;
        let (n, inv_h, half) = (self.grid.n(), 1.0 / self.grid.h(), 0.5 * self.grid.length());
        // 1. Bucket of every point: its tile (from its centre cell along x and y), then its
        //    centre cell along z, so that a tile's points sweep the field in memory order.
        let (tile_of, tiles) = (&self.tile_of, self.tiles);
        self.tile_key.resize(m, 0);
        self.tile_key.par_iter_mut().zip(points.par_chunks(3)).for_each(|(key, x)| {
            let cell = |a: usize| wrap(((x[a] + half) * inv_h).floor() as i64, n);
            *key = (tile_of[cell(0)] * tiles as u32 + tile_of[cell(1)]) * n as u32 + cell(2) as u32;
        });
        // 2. Stable counting sort by bucket: `members[pos]` is the point at sorted position `pos`;
        //    tile `t` holds positions `start[t n]..start[(t + 1) n]`.
        self.start.iter_mut().for_each(|v| *v = 0);
        for &k in &self.tile_key {
            self.start[k as usize + 1] += 1;
        }
        for t in 0..tiles * tiles * n {
            self.start[t + 1] += self.start[t];
        }
        self.members.resize(m, 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.start);
        for (i, &k) in self.tile_key.iter().enumerate() {
            self.members[self.fill[k as usize]] = i as u32;
            self.fill[k as usize] += 1;
        }
        // 3. Weights in sorted order, so that a tile's points read contiguous weights.
        self.weights.resize(m * sets * 3 * p, 0.0);
        self.first.resize(m * sets * 3, 0);
        let (kernel, offsets, members, s) = (self.kernel, &self.offsets, &self.members, p / 2);
        self.weights
            .par_chunks_mut(sets * 3 * p)
            .zip(self.first.par_chunks_mut(sets * 3))
            .zip(members.par_iter())
            .with_min_len(256)
            .for_each(|((w, first), &i)| {
                let x = &points[3 * i as usize..3 * i as usize + 3];
                for (set, off) in offsets.iter().enumerate() {
                    for a in 0..3 {
                        let u = (x[a] + half) * inv_h - off[a];
                        let base = u.floor();
                        // u - floor(u) rounds to 1 for u just below an integer; staying in
                        // this cell keeps the node range the tiling assumes (φ is continuous).
                        let t = (u - base).min(1.0 - f64::EPSILON);
                        let slot = set * 3 + a;
                        kernel.weights(t, &mut w[slot * p..(slot + 1) * p]);
                        // Saturating: a coordinate beyond the i64 range (a fiber blowing up,
                        // before it turns non-finite) must not overflow.
                        first[slot] = wrap((base as i64).saturating_sub(s as i64 - 1), n) as u32;
                    }
                }
            });
        Ok(())
    }

    /// Length check; the description is only formatted on error (no allocation per call).
    fn check_len(&self, name: &'static str, got: usize, expected: usize, what: impl FnOnce() -> String) -> Result<(), IbError> {
        if got == expected {
            Ok(())
        } else {
            Err(IbError::Length { name, got, expected, what: what() })
        }
    }

    fn check_field(&self, name: &'static str, len: usize, c: usize) -> Result<(), IbError> {
        self.check_len(name, len, c * self.grid.size(), || format!("{c} x n³ with n = {}", self.grid.n()))
    }
    fn check_rows(&self, name: &'static str, len: usize, c: usize) -> Result<(), IbError> {
        self.check_len(name, len, self.npoints * c, || format!("{} points x {c} components", self.npoints))
    }

    /// Weights and first node of the point at sorted position `i`, every axis, component `comp`.
    #[inline]
    fn stencil(&self, i: usize, comp: usize) -> ([&[f64]; 3], [usize; 3]) {
        let p = self.kernel.width();
        let sets = self.offsets.len();
        let set_of = |a: usize| match self.placement {
            Placement::Faces if a == comp => 1,
            _ => 0,
        };
        let mut w: [&[f64]; 3] = [&[]; 3];
        let mut f = [0usize; 3];
        for a in 0..3 {
            let slot = (i * sets + set_of(a)) * 3 + a;
            w[a] = &self.weights[slot * p..(slot + 1) * p];
            f[a] = self.first[slot] as usize;
        }
        (w, f)
    }
}

/// `i mod n` in `0..n`, without a division for indices already within one period of the box.
#[inline(always)]
fn wrap(i: i64, n: usize) -> usize {
    let n = n as i64;
    let j = if i < 0 { i + n } else if i >= n { i - n } else { i };
    (if (0..n).contains(&j) { j } else { i.rem_euclid(n) }) as usize
}

/// Wrapped node indices `first, first + 1, ...` along one axis.
#[inline(always)]
fn wrapped<const P: usize>(first: usize, n: usize) -> [usize; P] {
    let mut idx = [0usize; P];
    for (k, v) in idx.iter_mut().enumerate() {
        let j = first + k;
        *v = if j >= n { j - n } else { j };
    }
    idx
}

/// Monomorphize the per-point loops for every width a kernel may have.
macro_rules! by_width {
    ($p:expr, $f:ident, $($arg:expr),*) => {
        match $p {
            2 => $f::<2>($($arg),*),
            4 => $f::<4>($($arg),*),
            6 => $f::<6>($($arg),*),
            8 => $f::<8>($($arg),*),
            p => unreachable!("kernel width {p} is not compiled (see MAX_WIDTH)"),
        }
    };
}

pub(crate) use by_width;
