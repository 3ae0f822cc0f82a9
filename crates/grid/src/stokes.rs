//! Periodic Stokes solve `-Δu + ∇q = f`, `∇·u = 0` on the MAC grid, exact for the discrete
//! operators: the discrete divergence of `u` vanishes to round-off.

use crate::{Complex, Fft3, Grid, GridError, Symbols, SYM_COMPONENTS};
use rayon::prelude::*;

/// Solver with plans, symbols and spectra built once; `solve` allocates nothing.
///
/// Convention of the periodic array: the mean of `f` is dropped (it would drive a uniform
/// flow) and the mean velocity and mean pressure are zero.
pub struct StokesSolver {
    grid: Grid,
    fft: Fft3,
    sym: Symbols,
    spec: [Vec<Complex>; 3],
    pressure: Vec<Complex>,
    /// `1 / λ` per mode of `-Δ_h`, zero for the mean mode (a division per mode costs more
    /// than reading it).
    inv_neg_laplacian: Vec<f64>,
}

impl StokesSolver {
    pub fn new(grid: Grid) -> Self {
        let fft = Fft3::new(grid.n());
        let len = fft.spectrum_len();
        let sym = Symbols::new(&grid);
        let (n, m) = (grid.n(), fft.half());
        let inv_neg_laplacian = (0..len)
            .map(|t| {
                let lam = sym.neg_laplacian(t / (n * m), (t / m) % n, t % m);
                if lam == 0.0 { 0.0 } else { 1.0 / lam }
            })
            .collect();
        StokesSolver {
            inv_neg_laplacian,
            grid,
            sym,
            spec: std::array::from_fn(|_| vec![Complex::default(); len]),
            pressure: vec![Complex::default(); len],
            fft,
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// Solve for face velocities `u` (3 · n³) and, if given, centre pressure `q` (n³) from the
    /// face force `f` (3 · n³). Component `d` of `f` and `u` sits on the faces normal to `d`.
    pub fn solve(&mut self, f: &[f64], u: &mut [f64], q: Option<&mut [f64]>) -> Result<(), GridError> {
        let size = self.grid.size();
        for (name, len) in [("f", f.len()), ("u", u.len())] {
            if len != 3 * size {
                return Err(GridError::Shape { name, got: vec![len], expected: vec![3 * size] });
            }
        }
        if let Some(q) = &q {
            if q.len() != size {
                return Err(GridError::Shape { name: "q", got: vec![q.len()], expected: vec![size] });
            }
        }
        for d in 0..3 {
            self.fft.forward(&f[d * size..(d + 1) * size], &mut self.spec[d]);
        }
        self.finish(u, q);
        Ok(())
    }

    /// The three force spectra a [`StokesSolver::solve_spectral`] starts from: component `d` is
    /// the unnormalized forward transform ([`Fft3::forward`] layout, `n · n · (n/2 + 1)` values)
    /// of the face force `f_d`. Write them, then call `solve_spectral`.
    pub fn force_spectra_mut(&mut self) -> &mut [Vec<Complex>; 3] {
        &mut self.spec
    }

    /// The force spectra as they stand (see [`StokesSolver::force_spectra_mut`]).
    pub fn force_spectra(&self) -> &[Vec<Complex>; 3] {
        &self.spec
    }

    /// Write the spectra of the face force `f` (3 · n³) into the force spectra, for a later
    /// [`StokesSolver::solve_spectral`] or [`StokesSolver::solve_adding`].
    pub fn transform_force(&mut self, f: &[f64]) -> Result<(), GridError> {
        let size = self.grid.size();
        if f.len() != 3 * size {
            return Err(GridError::Shape { name: "f", got: vec![f.len()], expected: vec![3 * size] });
        }
        for d in 0..3 {
            self.fft.forward(&f[d * size..(d + 1) * size], &mut self.spec[d]);
        }
        Ok(())
    }

    /// Finish a solve from force spectra already written into [`StokesSolver::force_spectra_mut`]
    /// (they are consumed): the same result as [`StokesSolver::solve`] of the force they
    /// transform, without the forward transforms (for callers that know the spectrum in closed
    /// form, e.g. of one spread point).
    pub fn solve_spectral(&mut self, u: &mut [f64], q: Option<&mut [f64]>) -> Result<(), GridError> {
        let size = self.grid.size();
        if u.len() != 3 * size {
            return Err(GridError::Shape { name: "u", got: vec![u.len()], expected: vec![3 * size] });
        }
        if let Some(q) = &q {
            if q.len() != size {
                return Err(GridError::Shape { name: "q", got: vec![q.len()], expected: vec![size] });
            }
        }
        self.finish(u, q);
        Ok(())
    }

    /// Zero the force spectra, to accumulate terms into them with
    /// [`StokesSolver::add_tensor_divergence`].
    pub fn clear_force_spectra(&mut self) {
        for s in &mut self.spec {
            s.par_iter_mut().for_each(|v| *v = Complex::default());
        }
    }

    /// Add `factor` times the spectrum of [`crate::operators::tensor_divergence`] of the
    /// symmetric tensor field whose component `comp` ([`crate::SYM_COMPONENTS`] order) has the
    /// unnormalized spectrum `spectrum` (the other components taken as zero). Summing this over
    /// the six components gives the force spectrum of `factor · ∇·Q` without a transform: the
    /// periodic step forms its active force from the Q spectrum its Helmholtz solve computed.
    pub fn add_tensor_divergence(&mut self, comp: usize, spectrum: &[Complex], factor: f64) -> Result<(), GridError> {
        let len = self.fft.spectrum_len();
        if spectrum.len() != len || comp >= 6 {
            return Err(GridError::Shape { name: "spectrum", got: vec![comp, spectrum.len()], expected: vec![6, len] });
        }
        let (n, m) = (self.grid.n(), self.fft.half());
        let sym = &self.sym;
        let (a, b) = SYM_COMPONENTS[comp];
        // component (a, b) enters the force along a and, off the diagonal, along b
        let targets: &[(usize, usize)] = if a == b { &[(a, a)] } else { &[(a, b), (b, a)] };
        for &(d, e) in targets {
            let [fx, fy, fz] = std::array::from_fn(|axis| divergence_factor(sym, axis, d, e));
            let at = |f: Option<&[Complex]>, i: usize| f.map_or(Complex::new(1.0, 0.0), |f| f[i]);
            self.spec[d].par_chunks_mut(n * m).zip(spectrum.par_chunks(n * m)).enumerate().for_each(|(i, (dst, src))| {
                let cx = at(fx, i) * factor;
                for j in 0..n {
                    let cxy = cx * at(fy, j);
                    let (dst, src) = (&mut dst[j * m..(j + 1) * m], &src[j * m..(j + 1) * m]);
                    match fz {
                        Some(fz) => dst.iter_mut().zip(src).zip(fz).for_each(|((o, v), z)| *o += cxy * z * v),
                        None => dst.iter_mut().zip(src).for_each(|(o, v)| *o += cxy * v),
                    }
                }
            });
        }
        Ok(())
    }

    /// Finish a solve from the force spectra accumulated so far plus the face force `extra`
    /// (3 · n³), which is transformed and added: the same result as [`StokesSolver::solve`] of
    /// the total force. The spectra are consumed.
    pub fn solve_adding(&mut self, extra: &[f64], u: &mut [f64]) -> Result<(), GridError> {
        let size = self.grid.size();
        for (name, len) in [("f", extra.len()), ("u", u.len())] {
            if len != 3 * size {
                return Err(GridError::Shape { name, got: vec![len], expected: vec![3 * size] });
            }
        }
        for d in 0..3 {
            // the pressure spectrum is free until `finish` and serves as the transform's output
            self.fft.forward(&extra[d * size..(d + 1) * size], &mut self.pressure);
            self.spec[d].par_iter_mut().zip(self.pressure.par_iter()).for_each(|(s, p)| *s += p);
        }
        self.finish(u, None);
        Ok(())
    }

    /// Apply the Stokes symbol to the force spectra and transform back.
    fn finish(&mut self, u: &mut [f64], q: Option<&mut [f64]>) {
        let size = self.grid.size();
        let n = self.grid.n();
        let m = self.fft.half();
        let scale = 1.0 / size as f64;
        let with_pressure = q.is_some();
        let (sym, inv_lap) = (&self.sym, &self.inv_neg_laplacian);
        let [s0, s1, s2] = &mut self.spec;
        s0.par_chunks_mut(n * m)
            .zip(s1.par_chunks_mut(n * m))
            .zip(s2.par_chunks_mut(n * m))
            .zip(self.pressure.par_chunks_mut(n * m))
            .zip(inv_lap.par_chunks(n * m))
            .enumerate()
            .for_each(|(i, ((((a, b), c), p), inv))| {
                for j in 0..n {
                    for k in 0..m {
                        let t = j * m + k;
                        // zero for the mean mode: the mean force is dropped
                        let il = inv[t];
                        let (gx, gy, gz) = (sym.grad[i], sym.grad[j], sym.grad[k]);
                        let div = gx.conj() * a[t] + gy.conj() * b[t] + gz.conj() * c[t];
                        let qh = div * il;
                        let w = scale * il;
                        a[t] = (a[t] - gx * qh) * w;
                        b[t] = (b[t] - gy * qh) * w;
                        c[t] = (c[t] - gz * qh) * w;
                        if with_pressure {
                            p[t] = qh * scale;
                        }
                    }
                }
            });
        for d in 0..3 {
            self.fft.inverse(&mut self.spec[d], &mut u[d * size..(d + 1) * size]);
        }
        if let Some(q) = q {
            self.fft.inverse(&mut self.pressure, q);
        }
    }
}

/// The factor along `axis` of the symbol of the tensor divergence's term from component (d, e)
/// into force component d: the backward difference on the diagonal, else the average along d
/// and the centred difference along e; `None` for the axes the term does not involve (factor 1).
fn divergence_factor(sym: &Symbols, axis: usize, d: usize, e: usize) -> Option<&[Complex]> {
    match (axis == d, axis == e) {
        (true, true) => Some(&sym.grad),
        (true, false) => Some(&sym.average),
        (false, true) => Some(&sym.centred),
        (false, false) => None,
    }
}
