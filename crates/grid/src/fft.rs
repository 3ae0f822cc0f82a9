//! Three-dimensional real-to-complex FFT of `n³` fields, plans and scratch built once.
//!
//! The transform is a real FFT along z (contiguous), then complex FFTs along y and x. Each
//! pass works on whole planes that are transposed into a contiguous scratch buffer, so every
//! 1-D transform runs on contiguous memory. Work is split by plane index with one preallocated
//! scratch per plane: no allocation per transform, and the result is independent of the
//! number of threads (each line is computed identically whoever computes it).

use crate::Complex;
use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

struct PlaneScratch {
    line: Vec<f64>,
    real_scratch: Vec<Complex>,
    plane: Vec<Complex>,
    fft_scratch: Vec<Complex>,
}

/// Raw pointer to a spectrum, shared by the x pass whose planes are disjoint strided sets.
#[derive(Clone, Copy)]
struct SpectrumPtr(*mut Complex);
unsafe impl Send for SpectrumPtr {}
unsafe impl Sync for SpectrumPtr {}

/// Unnormalized forward and inverse 3-D real FFTs on an `n³` grid.
pub struct Fft3 {
    n: usize,
    m: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    forward: Arc<dyn Fft<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    scratch: Vec<PlaneScratch>,
}

impl Fft3 {
    pub fn new(n: usize) -> Self {
        let m = n / 2 + 1;
        let mut rp = RealFftPlanner::<f64>::new();
        let r2c = rp.plan_fft_forward(n);
        let c2r = rp.plan_fft_inverse(n);
        let mut cp = FftPlanner::<f64>::new();
        let forward = cp.plan_fft_forward(n);
        let inverse = cp.plan_fft_inverse(n);
        let real_len = r2c.get_scratch_len().max(c2r.get_scratch_len());
        let fft_len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        let scratch = (0..n)
            .map(|_| PlaneScratch {
                line: vec![0.0; n],
                real_scratch: vec![Complex::default(); real_len],
                plane: vec![Complex::default(); n * m],
                fft_scratch: vec![Complex::default(); fft_len],
            })
            .collect();
        Fft3 { n, m, r2c, c2r, forward, inverse, scratch }
    }

    /// Cells per side.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of complex values of one spectrum, `n · n · (n/2 + 1)`.
    pub fn spectrum_len(&self) -> usize {
        self.n * self.n * self.m
    }

    /// Length of the last spectral axis, `n/2 + 1`.
    pub fn half(&self) -> usize {
        self.m
    }

    /// Forward transform of the real field `input` (`n³`, C order) into `spectrum`.
    pub fn forward(&mut self, input: &[f64], spectrum: &mut [Complex]) {
        let (n, m) = (self.n, self.m);
        assert_eq!(input.len(), n * n * n);
        assert_eq!(spectrum.len(), n * n * m);
        let (r2c, fwd) = (&self.r2c, &self.forward);
        // z (real) and y passes, one x-plane at a time.
        input
            .par_chunks(n * n)
            .zip(spectrum.par_chunks_mut(n * m))
            .zip(self.scratch.par_iter_mut())
            .for_each(|((src, dst), s)| {
                for y in 0..n {
                    s.line.copy_from_slice(&src[y * n..(y + 1) * n]);
                    r2c.process_with_scratch(&mut s.line, &mut dst[y * m..(y + 1) * m], &mut s.real_scratch)
                        .expect("real FFT buffer sizes are fixed at plan time");
                }
                transform_strided(dst, &mut s.plane, &mut s.fft_scratch, n, m, fwd.as_ref());
            });
        self.x_pass(spectrum, true);
    }

    /// Inverse transform of `spectrum` into the real field `output`; `spectrum` is destroyed.
    /// Unnormalized: the result is `n³` times the field.
    pub fn inverse(&mut self, spectrum: &mut [Complex], output: &mut [f64]) {
        let (n, m) = (self.n, self.m);
        assert_eq!(output.len(), n * n * n);
        assert_eq!(spectrum.len(), n * n * m);
        self.x_pass(spectrum, false);
        let (c2r, inv) = (&self.c2r, &self.inverse);
        spectrum
            .par_chunks_mut(n * m)
            .zip(output.par_chunks_mut(n * n))
            .zip(self.scratch.par_iter_mut())
            .for_each(|((src, dst), s)| {
                transform_strided(src, &mut s.plane, &mut s.fft_scratch, n, m, inv.as_ref());
                for y in 0..n {
                    let line = &mut src[y * m..(y + 1) * m];
                    // Hermitian symmetry makes these real; drop round-off before the c2r.
                    line[0].im = 0.0;
                    line[m - 1].im = 0.0;
                    c2r.process_with_scratch(line, &mut dst[y * n..(y + 1) * n], &mut s.real_scratch)
                        .expect("inverse real FFT buffer sizes are fixed at plan time");
                }
            });
    }

    /// Complex FFT along x for every (y, kz): one y index per task.
    fn x_pass(&mut self, spectrum: &mut [Complex], forward: bool) {
        let (n, m) = (self.n, self.m);
        let plan = if forward { &self.forward } else { &self.inverse };
        let ptr = SpectrumPtr(spectrum.as_mut_ptr());
        self.scratch.par_iter_mut().enumerate().for_each(|(y, s)| {
            let p = ptr;
            // SAFETY: task `y` touches only elements (x, y, kz) = `(x n + y) m + kz` for its own y
            // (rows of stride n m starting at y m, m values each, the last ending inside the
            // n n m spectrum); tasks are disjoint and the spectrum outlives the parallel loop.
            unsafe {
                transpose(p.0.add(y * m), n * m, n, m, s.plane.as_mut_ptr(), n);
                plan.process_with_scratch(&mut s.plane, &mut s.fft_scratch);
                transpose(s.plane.as_ptr(), n, m, n, p.0.add(y * m), n * m);
            }
        });
    }
}

/// `dst[c · dst_stride + r] = src[r · src_stride + c]` for `r < rows`, `c < cols`, in 4 × 4
/// tiles: element-wise, each strided store would touch its own cache line.
///
/// # Safety
/// `src` must be readable and `dst` writable at every index named above, and the two must
/// not overlap.
unsafe fn transpose(src: *const Complex, src_stride: usize, rows: usize, cols: usize, dst: *mut Complex, dst_stride: usize) {
    const T: usize = 4;
    let (rt, ct) = (rows - rows % T, cols - cols % T);
    unsafe {
        for r0 in (0..rt).step_by(T) {
            for c0 in (0..ct).step_by(T) {
                let tile: [[Complex; T]; T] = std::array::from_fn(|r| std::array::from_fn(|c| *src.add((r0 + r) * src_stride + c0 + c)));
                for c in 0..T {
                    for r in 0..T {
                        *dst.add((c0 + c) * dst_stride + r0 + r) = tile[r][c];
                    }
                }
            }
            for c in ct..cols {
                for r in r0..r0 + T {
                    *dst.add(c * dst_stride + r) = *src.add(r * src_stride + c);
                }
            }
        }
        for r in rt..rows {
            for c in 0..cols {
                *dst.add(c * dst_stride + r) = *src.add(r * src_stride + c);
            }
        }
    }
}

/// Transform the `n × m` row-major block `data` along its first (strided) axis.
fn transform_strided(data: &mut [Complex], plane: &mut [Complex], scratch: &mut [Complex], n: usize, m: usize, plan: &dyn Fft<f64>) {
    assert!(data.len() >= n * m && plane.len() >= n * m);
    // SAFETY: both blocks hold n m values (checked above) and are distinct slices.
    unsafe { transpose(data.as_ptr(), m, n, m, plane.as_mut_ptr(), n) };
    plan.process_with_scratch(plane, scratch);
    unsafe { transpose(plane.as_ptr(), n, m, n, data.as_mut_ptr(), m) };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn direct_dft(n: usize, f: &[f64], kx: usize, ky: usize, kz: usize) -> Complex {
        let mut s = Complex::default();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let ph = -2.0 * std::f64::consts::PI * ((i * kx + j * ky + k * kz) as f64) / n as f64;
                    s += Complex::new(ph.cos(), ph.sin()) * f[(i * n + j) * n + k];
                }
            }
        }
        s
    }

    #[test]
    fn forward_matches_direct_dft_and_inverse_round_trips() {
        let n = 8;
        let f: Vec<f64> = (0..n * n * n).map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.3).collect();
        let mut fft = Fft3::new(n);
        let mut spec = vec![Complex::default(); fft.spectrum_len()];
        fft.forward(&f, &mut spec);
        let m = fft.half();
        for &(kx, ky, kz) in &[(0, 0, 0), (1, 2, 3), (7, 5, 4), (3, 0, 1)] {
            let d = direct_dft(n, &f, kx, ky, kz);
            let got = spec[(kx * n + ky) * m + kz];
            assert!((d - got).norm() < 1e-11, "mode {kx},{ky},{kz}: {d} vs {got}");
        }
        let mut back = vec![0.0; n * n * n];
        fft.inverse(&mut spec, &mut back);
        let scale = (n * n * n) as f64;
        for (a, b) in f.iter().zip(&back) {
            assert!((a - b / scale).abs() < 1e-13);
        }
    }
}
