//! Geometry of a fiber's point slice: unit tangents, segment midpoints, stretch statistics, the
//! ghost points of the free ends and the discrete `X_ss`, with the point accessor and the
//! bad-segment error the mechanics shares. Apart from the energy and forces because none of it
//! depends on the moduli or on Q.

use crate::{n_points, FiberError};

#[inline]
pub(crate) fn vec3(x: &[f64], i: usize) -> [f64; 3] {
    [x[3 * i], x[3 * i + 1], x[3 * i + 2]]
}

/// The error for the first bad segment `m`: a non-finite point or a zero-length segment.
pub(crate) fn segment_error(x: &[f64], m: usize, ds: f64) -> FiberError {
    for i in [m, m + 1] {
        let p = vec3(x, i);
        if p.iter().any(|v| !v.is_finite()) {
            return FiberError::NonFinitePoint { index: i, value: p };
        }
    }
    let (a, b) = (vec3(x, m), vec3(x, m + 1));
    let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
    FiberError::DegenerateSegment { index: m, length: l / ds }
}

/// Unit tangents `τ̂_m` of the `M` segments into `out` (`3M` values).
pub fn tangents(x: &[f64], out: &mut [f64]) -> Result<(), FiberError> {
    let n = n_points(x)?;
    if out.len() != 3 * (n - 1) {
        return Err(FiberError::OutLayout { len: out.len(), points: n - 1 });
    }
    for (m, t) in out.chunks_exact_mut(3).enumerate() {
        let (a, b) = (vec3(x, m), vec3(x, m + 1));
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(l > 0.0 && l.is_finite()) {
            return Err(segment_error(x, m, 1.0));
        }
        t.copy_from_slice(&[d[0] / l, d[1] / l, d[2] / l]);
    }
    Ok(())
}

/// Midpoints `(X_m + X_{m+1})/2` of the `M` segments into `out` (`3M` values): where the
/// time step interpolates `Q` for the alignment term.
pub fn segment_midpoints(x: &[f64], out: &mut [f64]) -> Result<(), FiberError> {
    let n = n_points(x)?;
    if out.len() != 3 * (n - 1) {
        return Err(FiberError::OutLayout { len: out.len(), points: n - 1 });
    }
    for (i, o) in out.iter_mut().enumerate() {
        *o = 0.5 * (x[i] + x[i + 3]);
    }
    Ok(())
}

/// Minimum, maximum and mean of the stretch `|X_s| - 1` over the segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StretchStats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

pub fn stretch_stats(x: &[f64], ds: f64) -> Result<StretchStats, FiberError> {
    let n = n_points(x)?;
    if !(ds > 0.0 && ds.is_finite()) {
        return Err(FiberError::Parameter { name: "ds", value: ds, allowed: "a finite spacing > 0" });
    }
    let mut st = StretchStats { min: f64::INFINITY, max: f64::NEG_INFINITY, mean: 0.0 };
    for m in 0..n - 1 {
        let (a, b) = (vec3(x, m), vec3(x, m + 1));
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() / ds;
        if !l.is_finite() {
            return Err(segment_error(x, m, ds));
        }
        st.min = st.min.min(l - 1.0);
        st.max = st.max.max(l - 1.0);
        st.mean += l - 1.0;
    }
    st.mean /= (n - 1) as f64;
    Ok(st)
}

/// The ghost points of the free ends, `[X_{-2}, X_{-1}, X_{M+1}, X_{M+2}]` (linear extrapolation,
/// see the crate docs).
pub fn ghost_points(x: &[f64]) -> Result<[[f64; 3]; 4], FiberError> {
    let n = n_points(x)?;
    let (x0, x1) = (vec3(x, 0), vec3(x, 1));
    let (xm, xm1) = (vec3(x, n - 1), vec3(x, n - 2));
    let lin = |a: [f64; 3], b: [f64; 3], s: f64| [a[0] + s * (a[0] - b[0]), a[1] + s * (a[1] - b[1]), a[2] + s * (a[2] - b[2])];
    Ok([lin(x0, x1, 2.0), lin(x0, x1, 1.0), lin(xm, xm1, 1.0), lin(xm, xm1, 2.0)])
}

/// The discrete `X_ss` at every point, `(X_{k+1} - 2X_k + X_{k-1})/Δs²` with the ghost points at
/// the ends, into `out` (`3(M+1)` values); the end values are zero by the ghost construction.
pub fn second_differences(x: &[f64], ds: f64, out: &mut [f64]) -> Result<(), FiberError> {
    let n = n_points(x)?;
    if out.len() != x.len() {
        return Err(FiberError::OutLayout { len: out.len(), points: n });
    }
    let g = ghost_points(x)?;
    let at = |k: isize, i: usize| -> f64 {
        if k < 0 {
            g[1][i]
        } else if k as usize >= n {
            g[2][i]
        } else {
            x[3 * k as usize + i]
        }
    };
    let inv = 1.0 / (ds * ds);
    for k in 0..n {
        for i in 0..3 {
            let kk = k as isize;
            out[3 * k + i] = (at(kk + 1, i) - 2.0 * at(kk, i) + at(kk - 1, i)) * inv;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanics::tests::bent_fiber;

    #[test]
    fn ghost_construction_makes_end_curvature_vanish() {
        let x = bent_fiber(12, 0.1, 4);
        let mut xss = vec![0.0; x.len()];
        second_differences(&x, 0.1, &mut xss).unwrap();
        assert!(xss[..3].iter().chain(&xss[xss.len() - 3..]).all(|v| v.abs() < 1e-12));
        let g = ghost_points(&x).unwrap();
        for i in 0..3 {
            // one-sided third difference at the ends: (c_0 - c_{-1}) with c_{-1} = X_{-2} - 2X_{-1} + X_0
            assert!((g[0][i] - 2.0 * g[1][i] + x[i]).abs() < 1e-12);
            assert!((g[3][i] - 2.0 * g[2][i] + x[x.len() - 3 + i]).abs() < 1e-12);
        }
    }

    #[test]
    fn midpoints_average_consecutive_points() {
        let x = bent_fiber(5, 0.1, 2);
        let mut mid = vec![0.0; 12];
        segment_midpoints(&x, &mut mid).unwrap();
        for m in 0..4 {
            for i in 0..3 {
                assert_eq!(mid[3 * m + i], 0.5 * (x[3 * m + i] + x[3 * m + 3 + i]));
            }
        }
    }
}
