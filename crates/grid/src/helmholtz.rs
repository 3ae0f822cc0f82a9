//! Screened Poisson solve `(I - κΔ) φ = g` with the 7-point Laplacian symbol, for one or many
//! periodic scalar fields (any node kind: the symbol is the same on centres and faces).

use crate::{Complex, Fft3, Grid, GridError, Symbols};
use rayon::prelude::*;

/// Solver with plans, symbols and one spectrum built once; `solve` allocates nothing after
/// its first call (which sizes the cached multiplier).
pub struct HelmholtzSolver {
    grid: Grid,
    fft: Fft3,
    sym: Symbols,
    spec: Vec<Complex>,
    /// `1 / (n³ (1 + κ λ))` per mode for `multiplier_kappa` (a division per mode costs more
    /// than reading it).
    multiplier: Vec<f64>,
    multiplier_kappa: f64,
}

impl HelmholtzSolver {
    pub fn new(grid: Grid) -> Self {
        let fft = Fft3::new(grid.n());
        HelmholtzSolver {
            grid,
            sym: Symbols::new(&grid),
            spec: vec![Complex::default(); fft.spectrum_len()],
            multiplier: Vec::new(),
            multiplier_kappa: f64::NAN,
            fft,
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Solve for every field stacked in `g` (a multiple of n³ values) into `phi`.
    pub fn solve(&mut self, g: &[f64], kappa: f64, phi: &mut [f64]) -> Result<(), GridError> {
        self.solve_visiting(g, kappa, phi, |_, _| {})
    }

    fn check(&self, g: &[f64], kappa: f64, phi: &[f64]) -> Result<(), GridError> {
        if !(kappa.is_finite() && kappa >= 0.0) {
            return Err(GridError::BadKappa(kappa));
        }
        let size = self.grid.size();
        if g.is_empty() || g.len() % size != 0 || phi.len() != g.len() {
            return Err(GridError::Shape { name: "g", got: vec![g.len()], expected: vec![size] });
        }
        Ok(())
    }

    /// [`HelmholtzSolver::solve`], also handing each field's solution spectrum to `visit`
    /// (field index, spectrum of φ divided by n³) before it is transformed back: a caller that
    /// needs a linear function of the solution's spectrum gets it without a forward transform.
    pub fn solve_visiting(&mut self, g: &[f64], kappa: f64, phi: &mut [f64], mut visit: impl FnMut(usize, &[Complex])) -> Result<(), GridError> {
        self.check(g, kappa, phi)?;
        let size = self.grid.size();
        for (field, (src, dst)) in g.chunks(size).zip(phi.chunks_mut(size)).enumerate() {
            self.fft.forward(src, &mut self.spec);
            self.apply_symbol(kappa);
            visit(field, &self.spec);
            self.fft.inverse(&mut self.spec, dst);
        }
        Ok(())
    }

    /// The spectrum a [`HelmholtzSolver::solve_spectral`] starts from: the unnormalized forward
    /// transform ([`Fft3::forward`] layout) of one right side.
    pub fn spectrum_mut(&mut self) -> &mut [Complex] {
        &mut self.spec
    }

    /// Finish the solve of one field from the spectrum written into
    /// [`HelmholtzSolver::spectrum_mut`] (consumed), without the forward transform.
    pub fn solve_spectral(&mut self, kappa: f64, phi: &mut [f64]) -> Result<(), GridError> {
        if !(kappa.is_finite() && kappa >= 0.0) {
            return Err(GridError::BadKappa(kappa));
        }
        let size = self.grid.size();
        if phi.len() != size {
            return Err(GridError::Shape { name: "phi", got: vec![phi.len()], expected: vec![size] });
        }
        self.apply_symbol(kappa);
        self.fft.inverse(&mut self.spec, phi);
        Ok(())
    }

    /// `spec ← spec / (n³ (1 + κ λ))`: the solution's spectrum, scaled for the inverse transform.
    fn apply_symbol(&mut self, kappa: f64) {
        let (n, m) = (self.grid.n(), self.fft.half());
        if self.multiplier_kappa != kappa {
            let scale = 1.0 / self.grid.size() as f64;
            let sym = &self.sym;
            self.multiplier.resize(n * n * m, 0.0);
            self.multiplier.par_chunks_mut(n * m).enumerate().for_each(|(i, plane)| {
                for j in 0..n {
                    for k in 0..m {
                        plane[j * m + k] = scale / (1.0 + kappa * sym.neg_laplacian(i, j, k));
                    }
                }
            });
            self.multiplier_kappa = kappa;
        }
        self.spec.par_chunks_mut(n * m).zip(self.multiplier.par_chunks(n * m)).for_each(|(s, w)| {
            for (v, w) in s.iter_mut().zip(w) {
                *v *= *w;
            }
        });
    }
}
