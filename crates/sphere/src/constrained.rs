//! Constrained solves through the Schur complement (docs/model.md §2.6, docs/sphere.md):
//!
//! ```text
//! [ L  B ] [u]   [f]        (B* L⁻¹ B) Λ = B* L⁻¹ f - b,    L u = f - B Λ
//! [ B* 0 ] [Λ] = [b]
//! ```
//!
//! with the factor of `M = B* L⁻¹ B` formed once. Each solve is two periodic solves, one
//! interpolation, one spreading and one pair of triangular solves; buffers are held here.

use crate::blocks::BoundaryFactor;
use crate::mobility::Operator;
use crate::{CacheKey, FactorCache, Lookup, Markers, SphereError};
use activefiber_grid::{Grid, HelmholtzSolver, NodeKind, StokesSolver};
use activefiber_ib::{Kernel, Placement, Spreader};
use faer::MatMut;
use std::time::Instant;

/// How a factor was obtained, for reports.
#[derive(Clone, Debug)]
pub struct FactorInfo {
    pub dim: usize,
    pub condition: f64,
    pub shift: f64,
    pub seconds: f64,
    pub bytes: u64,
    pub from_cache: bool,
    /// Why a cache file was not used (one found and rejected), or why the formed factor could
    /// not be stored ("not cached: ...").
    pub cache_note: Option<String>,
}

/// Build or load the factor of the mobility of `op` (through [`crate::SphereDomain`], which
/// checks the memory first): 8 blocks on a reflection-symmetric marker set, one dense matrix
/// otherwise.
pub(crate) fn mobility_factor(grid: Grid, kernel: &'static dyn Kernel, markers: &Markers, op: Operator, tikhonov: f64, cache: Option<(&FactorCache, CacheKey)>) -> Result<(BoundaryFactor, FactorInfo), SphereError> {
    let t0 = Instant::now();
    let mut note = None;
    let info = |f: &BoundaryFactor, from_cache: bool, cache_note: Option<String>| FactorInfo { dim: f.dim(), condition: f.condition(), shift: f.shift(), seconds: t0.elapsed().as_secs_f64(), bytes: f.bytes(), from_cache, cache_note };
    if let Some((cache, key)) = &cache {
        match cache.load(key, op.components()) {
            // the key names the marker set and count; the layout is checked all the same
            Lookup::Hit(f) if f.dim() == op.components() * markers.len() && matches!(f, BoundaryFactor::Blocks(_)) == markers.octant.is_some() => {
                let info = info(&f, true, None);
                return Ok((f, info));
            }
            Lookup::Hit(f) => note = Some(format!("a factor of {} unknowns in {} part(s), not this marker set's", f.dim(), f.parts().len())),
            Lookup::Rejected(reason) => note = Some(reason),
            Lookup::Miss => {}
        }
    }
    let f = BoundaryFactor::form(grid, kernel, markers, op, tikhonov)?;
    // an interrupt during the factorization (which cannot stop midway) is honoured here, before
    // anything is cached
    if crate::interrupt::requested() {
        return Err(SphereError::Interrupted);
    }
    if let Some((cache, key)) = &cache {
        // the factor is formed: a cache folder that cannot be written costs the next run the
        // formation again, never this run its result
        if let Err(e) = cache.store(key, &f) {
            note = Some(format!("not cached: {e}"));
        }
    }
    let info = info(&f, false, note);
    Ok((f, info))
}

/// Copy point-major `(points × c)` values into a column-major `(points·c)`-vector view (same
/// order) or `(points × c)` matrix, and back.
fn as_columns(values: &mut [f64], rows: usize, cols: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(values, rows, cols)
}

/// No-slip Stokes in the sphere: `-Δu + ∇q + BΛ = f`, `∇·u = 0`, `B*u = 0`.
pub struct ConstrainedStokes {
    stokes: StokesSolver,
    markers: Spreader,
    factor: BoundaryFactor,
    rhs: Vec<f64>,
    lambda: Vec<f64>,
    /// Multiplier of the last solve (`Nb × 3`, point-major): the force the wall exerts.
    pub last_multiplier_norm: f64,
}

impl ConstrainedStokes {
    pub(crate) fn new(grid: Grid, kernel: &'static dyn Kernel, markers: &Markers, factor: impl Into<BoundaryFactor>) -> Result<Self, SphereError> {
        let mut sp = Spreader::new(grid, kernel, Placement::Faces);
        sp.set_points(&markers.points).map_err(|e| SphereError::Invalid { name: "markers", value: markers.len().to_string(), allowed: e.to_string() })?;
        Ok(ConstrainedStokes { stokes: StokesSolver::new(grid), markers: sp, factor: factor.into(), rhs: vec![0.0; 3 * grid.size()], lambda: vec![0.0; 3 * markers.len()], last_multiplier_norm: 0.0 })
    }

    /// Face velocity `u` (3 n³) with no slip at the markers for the face force `f` (3 n³).
    pub fn solve(&mut self, f: &[f64], u: &mut [f64]) {
        self.solve_with_pressure(f, u, None);
    }

    /// As [`ConstrainedStokes::solve`], also writing the centre pressure `q` (n³) of the final
    /// periodic solve (the pressure of the constrained flow, zero mean over the box).
    pub fn solve_with_pressure(&mut self, f: &[f64], u: &mut [f64], q: Option<&mut [f64]>) {
        self.stokes.solve(f, u, None).expect("sizes fixed");
        self.markers.interpolate(u, 3, &mut self.lambda).expect("sizes fixed");
        let dim = self.lambda.len();
        self.factor.solve_in_place(as_columns(&mut self.lambda, dim, 1));
        self.last_multiplier_norm = self.lambda.iter().map(|v| v * v).sum::<f64>().sqrt();
        self.rhs.copy_from_slice(f);
        for v in self.lambda.iter_mut() {
            *v = -*v;
        }
        self.markers.spread_add(&self.lambda, 3, None, &mut self.rhs).expect("sizes fixed");
        self.stokes.solve(&self.rhs, u, q).expect("sizes fixed");
    }
}

/// Screened Poisson in the sphere with Dirichlet values at the markers, for `c` fields at once
/// sharing one factor: `(I - κΔ)φ + BΛ = g`, `B*φ = b`.
pub struct ConstrainedHelmholtz {
    helmholtz: HelmholtzSolver,
    kappa: f64,
    markers: Spreader,
    factor: BoundaryFactor,
    rhs: Vec<f64>,
    at_markers: Vec<f64>,
    columns: Vec<f64>,
}

impl ConstrainedHelmholtz {
    pub(crate) fn new(grid: Grid, kernel: &'static dyn Kernel, markers: &Markers, kappa: f64, factor: impl Into<BoundaryFactor>) -> Result<Self, SphereError> {
        let mut sp = Spreader::new(grid, kernel, Placement::Nodes(NodeKind::Center));
        sp.set_points(&markers.points).map_err(|e| SphereError::Invalid { name: "markers", value: markers.len().to_string(), allowed: e.to_string() })?;
        Ok(ConstrainedHelmholtz { helmholtz: HelmholtzSolver::new(grid), kappa, markers: sp, factor: factor.into(), rhs: Vec::new(), at_markers: Vec::new(), columns: Vec::new() })
    }

    pub fn kappa(&self) -> f64 {
        self.kappa
    }

    /// Solve for `c` stacked centre fields `g` (`c n³`) with marker values `b` (`Nb × c`,
    /// point-major) into `phi`.
    pub fn solve(&mut self, g: &[f64], b: &[f64], phi: &mut [f64]) {
        let nb = self.markers.len();
        let c = b.len() / nb;
        self.rhs.resize(g.len(), 0.0);
        self.at_markers.resize(nb * c, 0.0);
        self.columns.resize(nb * c, 0.0);
        self.helmholtz.solve(g, self.kappa, phi).expect("sizes fixed");
        self.markers.interpolate(phi, c, &mut self.at_markers).expect("sizes fixed");
        // right side B* L⁻¹ g - b, transposed to one column per field
        for m in 0..nb {
            for k in 0..c {
                self.columns[k * nb + m] = self.at_markers[m * c + k] - b[m * c + k];
            }
        }
        self.factor.solve_in_place(as_columns(&mut self.columns, nb, c));
        for m in 0..nb {
            for k in 0..c {
                self.at_markers[m * c + k] = -self.columns[k * nb + m];
            }
        }
        self.rhs.copy_from_slice(g);
        self.markers.spread_add(&self.at_markers, c, None, &mut self.rhs).expect("sizes fixed");
        self.helmholtz.solve(&self.rhs, self.kappa, phi).expect("sizes fixed");
    }
}
