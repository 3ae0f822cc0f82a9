//! A confined scene: grid, kernel, markers and the factors of its mobility matrices, built with
//! every argument checked and the memory they need measured before any matrix is formed.
//!
//! [`SphereDomain`] is the one composition of the sphere: the engine's step takes its owned
//! solvers ([`SphereDomain::stokes_solver`], [`SphereDomain::helmholtz_solver`]) and Python's
//! `SphereDomain` keeps them ([`SphereDomain::prepare_stokes`], ...). Both go through the same
//! checks, the same cache key and the same memory guard on every factor.

use crate::mobility::Operator;
use crate::{mobility_factor, CacheKey, ConstrainedHelmholtz, ConstrainedStokes, FactorCache, FactorInfo, MarkerSet, Markers, SphereError};
use activefiber_grid::Grid;
use activefiber_ib::Kernel;
use std::path::PathBuf;

/// Default marker spacing in units of h (chosen from benchmarks/results/sphere.md, docs/sphere.md).
pub const DEFAULT_SPACING_H: f64 = 1.75;
/// Default inset of the markers below the sphere radius, in units of h (same source).
pub const DEFAULT_INSET_H: f64 = -0.45;
/// Largest allowed marker spacing in units of h: beyond it fluid leaks between the markers.
pub const MAX_SPACING_H: f64 = 4.0;

/// Scene parameters other than the grid and kernel.
#[derive(Clone, Debug)]
pub struct DomainOptions {
    /// Radius of the sphere.
    pub radius: f64,
    /// Marker spacing in units of h, in `(0, 4]`.
    pub spacing_h: f64,
    /// Markers sit on the radius `radius - inset_h h`; `inset_h` in `[-2, 2]`.
    pub inset_h: f64,
    /// Tikhonov shift relative to the mean diagonal of each mobility matrix.
    pub tikhonov: f64,
    /// Folder of cached factors, or `None` for no cache.
    pub cache_dir: Option<PathBuf>,
    /// The marker set (its factors: 8 blocks for the symmetric one, dense for Fibonacci).
    pub markers: MarkerSet,
}

impl Default for DomainOptions {
    fn default() -> Self {
        DomainOptions { radius: 1.0, spacing_h: DEFAULT_SPACING_H, inset_h: DEFAULT_INSET_H, tikhonov: 0.0, cache_dir: None, markers: MarkerSet::default() }
    }
}

/// Bytes of the dense matrices a scene with `nb` markers holds: the `3Nb × 3Nb` Stokes factor
/// (if `stokes`) and `helmholtz` factors of `Nb × Nb` (each matrix is factored in place, so
/// formation needs no second copy).
pub fn matrix_bytes(nb: usize, stokes: bool, helmholtz: usize) -> u64 {
    // saturating: a marker count far too large must give "too large", not wrap around
    let square = (nb as u64).saturating_mul(nb as u64);
    let blocks = if stokes { 9 } else { 0 } + helmholtz as u64;
    square.saturating_mul(blocks).saturating_mul(8)
}

/// `MemAvailable` of `/proc/meminfo` in bytes (`None` where it cannot be read).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuse `needed` bytes beyond 90% of the available memory.
fn check_memory(needed: u64) -> Result<(), SphereError> {
    if let Some(avail) = available_memory() {
        let allowed = avail / 10 * 9;
        if needed > allowed {
            return Err(SphereError::TooLarge { needed, available: allowed });
        }
    }
    Ok(())
}

/// Check the scene arguments and build its markers (no matrix is formed).
fn scene_markers(grid: &Grid, kernel: &dyn Kernel, opts: &DomainOptions) -> Result<Markers, SphereError> {
    let h = grid.h();
    let r = opts.radius;
    if !(r.is_finite() && r > 0.0) {
        return Err(SphereError::Invalid { name: "radius", value: r.to_string(), allowed: "a positive finite number".into() });
    }
    let s = opts.spacing_h;
    if !(s.is_finite() && s > 0.0 && s <= MAX_SPACING_H) {
        return Err(SphereError::Invalid { name: "marker_spacing", value: format!("{s} (in grid spacings h; {} in length)", s * h), allowed: format!("a spacing in (0, {MAX_SPACING_H}] grid spacings") });
    }
    if !(opts.inset_h.is_finite() && (-2.0..=2.0).contains(&opts.inset_h)) {
        return Err(SphereError::Invalid { name: "inset", value: opts.inset_h.to_string(), allowed: "a number of grid spacings in [-2, 2] (negative: markers outside the radius)".into() });
    }
    let support = 0.5 * kernel.width() as f64 * h;
    let half = 0.5 * grid.length();
    let outer = r - opts.inset_h.min(0.0) * h;
    if outer + support >= half {
        return Err(SphereError::Invalid {
            name: "radius",
            value: r.to_string(),
            allowed: format!("the markers (radius {outer}) plus the kernel support ({} = {} h of kernel {}) must fit in the half box {half}", support, kernel.width() / 2, kernel.name()),
        });
    }
    // the matrices' memory is checked from the marker count before the markers are placed
    let count = opts.markers.count(Markers::count_for_spacing(r - opts.inset_h * h, s * h)?);
    check_memory(opts.markers.matrix_bytes(matrix_bytes(count, true, 1)))?;
    opts.markers.place(r - opts.inset_h * h, count)
}

/// The cache key of the factor of `op` for this scene.
fn factor_key(grid: &Grid, kernel: &dyn Kernel, markers: &Markers, op: Operator, tikhonov: f64) -> CacheKey {
    let (kind, kappa) = match op {
        Operator::Stokes => ("stokes", 0.0),
        Operator::Helmholtz { kappa } => ("helmholtz", kappa),
    };
    CacheKey::new(
        kind,
        &[
            ("n", grid.n().to_string()),
            ("length", format!("{:e}", grid.length())),
            ("marker_radius", format!("{:e}", markers.radius)),
            ("markers", format!("{} {}", markers.set().name(), markers.len())),
            ("kernel", kernel.name().to_string()),
            ("kappa", format!("{kappa:e}")),
            ("tikhonov", format!("{tikhonov:e}")),
        ],
    )
}

/// A sphere in a periodic box with lazily built, optionally cached, constrained solvers.
pub struct SphereDomain {
    grid: Grid,
    kernel: &'static dyn Kernel,
    opts: DomainOptions,
    markers: Markers,
    stokes: Option<(ConstrainedStokes, FactorInfo)>,
    helmholtz: Vec<(ConstrainedHelmholtz, FactorInfo)>,
}

impl SphereDomain {
    pub fn new(grid: Grid, kernel: &'static dyn Kernel, opts: DomainOptions) -> Result<Self, SphereError> {
        let markers = scene_markers(&grid, kernel, &opts)?;
        Ok(SphereDomain { grid, kernel, opts, markers, stokes: None, helmholtz: Vec::new() })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    pub fn markers(&self) -> &Markers {
        &self.markers
    }
    pub fn options(&self) -> &DomainOptions {
        &self.opts
    }
    /// Factors built or loaded so far: Stokes first (if any), then Helmholtz by κ.
    pub fn factor_infos(&self) -> (Option<&FactorInfo>, Vec<(f64, &FactorInfo)>) {
        (self.stokes.as_ref().map(|s| &s.1), self.helmholtz.iter().map(|(h, i)| (h.kappa(), i)).collect())
    }

    /// Refuse, before any matrix is formed, a set of factors (the Stokes one if `stokes`, and
    /// `helmholtz` screened-Poisson ones, e.g. one per level of an adaptive step) that would not
    /// fit in memory together.
    pub fn check_memory_for(&self, stokes: bool, helmholtz: usize) -> Result<(), SphereError> {
        check_memory(self.markers.set().matrix_bytes(matrix_bytes(self.markers.len(), stokes, helmholtz)))
    }

    /// Form (or load from the cache) the factor of `op`, after checking that it fits in the
    /// memory available now (the factors formed before it are already resident, so the check
    /// is cumulative).
    fn factor(&self, op: Operator) -> Result<(crate::BoundaryFactor, FactorInfo), SphereError> {
        let (stokes, helmholtz) = match op {
            Operator::Stokes => (true, 0),
            Operator::Helmholtz { .. } => (false, 1),
        };
        self.check_memory_for(stokes, helmholtz)?;
        let cache = self.opts.cache_dir.as_ref().map(|d| (FactorCache::new(d), factor_key(&self.grid, self.kernel, &self.markers, op, self.opts.tikhonov)));
        mobility_factor(self.grid, self.kernel, &self.markers, op, self.opts.tikhonov, cache.as_ref().map(|(c, k)| (c, k.clone())))
    }

    /// A no-slip Stokes solver of its own, with its factor formed or loaded now.
    pub fn stokes_solver(&self) -> Result<(ConstrainedStokes, FactorInfo), SphereError> {
        let (f, info) = self.factor(Operator::Stokes)?;
        Ok((ConstrainedStokes::new(self.grid, self.kernel, &self.markers, f)?, info))
    }

    /// A Dirichlet screened-Poisson solver `I - κΔ` of its own, with its factor formed or
    /// loaded now.
    pub fn helmholtz_solver(&self, kappa: f64) -> Result<(ConstrainedHelmholtz, FactorInfo), SphereError> {
        if !(kappa.is_finite() && kappa >= 0.0) {
            return Err(SphereError::Invalid { name: "kappa", value: kappa.to_string(), allowed: "a finite number >= 0".into() });
        }
        let (f, info) = self.factor(Operator::Helmholtz { kappa })?;
        Ok((ConstrainedHelmholtz::new(self.grid, self.kernel, &self.markers, kappa, f)?, info))
    }

    /// Build (or load) the Stokes factor now and keep its solver.
    pub fn prepare_stokes(&mut self) -> Result<&FactorInfo, SphereError> {
        if self.stokes.is_none() {
            self.stokes = Some(self.stokes_solver()?);
        }
        Ok(&self.stokes.as_ref().unwrap().1)
    }

    /// Index of the kept Helmholtz solver for `kappa`, built (or loaded) if new.
    pub fn prepare_helmholtz(&mut self, kappa: f64) -> Result<usize, SphereError> {
        if let Some(i) = self.helmholtz.iter().position(|(h, _)| h.kappa() == kappa) {
            return Ok(i);
        }
        let solver = self.helmholtz_solver(kappa)?;
        self.helmholtz.push(solver);
        Ok(self.helmholtz.len() - 1)
    }

    /// No-slip Stokes: face velocity `u` (3 n³) and the pressure `q` (n³) of the final periodic
    /// solve, for the face force `f` (3 n³).
    pub fn solve_stokes(&mut self, f: &[f64], u: &mut [f64], q: Option<&mut [f64]>) -> Result<(), SphereError> {
        let size = self.grid.size();
        for (name, len, want) in [("f", f.len(), 3 * size), ("u", u.len(), 3 * size)] {
            if len != want {
                return Err(SphereError::Invalid { name, value: format!("{len} values"), allowed: format!("{want} values (3 n³)") });
            }
        }
        if let Some(q) = &q {
            if q.len() != size {
                return Err(SphereError::Invalid { name: "q", value: format!("{} values", q.len()), allowed: format!("{size} values (n³)") });
            }
        }
        self.prepare_stokes()?;
        self.stokes.as_mut().unwrap().0.solve_with_pressure(f, u, q);
        Ok(())
    }

    /// Dirichlet screened Poisson for `c` stacked centre fields `g` (`c n³`) with values `b` at
    /// the markers (`Nb × c`, point-major).
    pub fn solve_helmholtz(&mut self, g: &[f64], kappa: f64, b: &[f64], phi: &mut [f64]) -> Result<(), SphereError> {
        let size = self.grid.size();
        let nb = self.markers.len();
        if g.is_empty() || g.len() % size != 0 {
            return Err(SphereError::Invalid { name: "g", value: format!("{} values", g.len()), allowed: format!("a positive multiple of n³ = {size}") });
        }
        let c = g.len() / size;
        if b.len() != nb * c {
            return Err(SphereError::Invalid { name: "boundary_values", value: format!("{} values", b.len()), allowed: format!("{nb} markers x {c} fields") });
        }
        if phi.len() != g.len() {
            return Err(SphereError::Invalid { name: "phi", value: format!("{} values", phi.len()), allowed: format!("{} values", g.len()) });
        }
        let i = self.prepare_helmholtz(kappa)?;
        self.helmholtz[i].0.solve(g, b, phi);
        Ok(())
    }
}
