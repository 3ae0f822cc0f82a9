//! Several fibers in one flat point slice.
//!
//! A scene's fibers are stored one after the other in a single `[x0 y0 z0 x1 …]` slice, so the
//! spreading, interpolation and output treat all points alike; [`Chains`] says where each fiber
//! starts (CSR-style point offsets `0 = o_0 < o_1 < … < o_C = N`, fiber `c` at points
//! `o_c .. o_{c+1}`). Its segments are stored the same way: fiber `c`'s `M_c = o_{c+1} - o_c - 1`
//! segments start at segment `o_c - c`, so segment-wise data (tangents, midpoints, Q at the
//! midpoints) is the concatenation of each fiber's. Every per-fiber operation here runs the
//! single-fiber code on each fiber's sub-slice, so a scene with one fiber computes exactly what
//! it did before, and no coupling between fibers appears except through the fluid (and the
//! relaxation's excluded volume, [`crate::Relaxer::relax_chains`]).

use crate::{stretch_stats, tangents, segment_midpoints, Energy, FiberError, FiberMechanics, FiberParams, ImplicitStep, LocalMobility, StretchStats};
use std::ops::Range;

/// Where each fiber of a flat point slice starts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chains {
    offsets: Vec<usize>,
}

impl Chains {
    /// One fiber of `points` points.
    pub fn single(points: usize) -> Result<Self, FiberError> {
        if points < 3 {
            return Err(FiberError::TooFewPoints { n: points });
        }
        Self::from_offsets(vec![0, points])
    }

    /// Fibers of the given numbers of points, in order.
    pub fn from_points(points: &[usize]) -> Result<Self, FiberError> {
        let mut offsets = Vec::with_capacity(points.len() + 1);
        offsets.push(0usize);
        for &p in points {
            let last = *offsets.last().expect("starts with 0");
            offsets.push(last.checked_add(p).ok_or(FiberError::ChainOffsets { reason: "the total number of points overflows" })?);
        }
        Self::from_offsets(offsets)
    }

    /// From point offsets `[0, o_1, …, N]`: at least one fiber, each of at least 3 points.
    pub fn from_offsets(offsets: Vec<usize>) -> Result<Self, FiberError> {
        if offsets.len() < 2 || offsets[0] != 0 {
            return Err(FiberError::ChainOffsets { reason: "expected [0, o_1, ..., N] with at least one fiber" });
        }
        if let Some(c) = offsets.windows(2).position(|w| w[1] < w[0] + 3) {
            let n = offsets[c + 1].saturating_sub(offsets[c]);
            return Err(FiberError::TooFewPointsIn { fiber: c, n });
        }
        Ok(Chains { offsets })
    }

    /// Number of fibers.
    pub fn count(&self) -> usize {
        self.offsets.len() - 1
    }
    /// Total number of points `N`.
    pub fn points(&self) -> usize {
        *self.offsets.last().expect("at least one fiber")
    }
    /// Total number of segments `N - C`.
    pub fn segments(&self) -> usize {
        self.points() - self.count()
    }
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }
    /// Fiber `c`'s point range and the index of its first segment.
    pub fn fiber(&self, c: usize) -> (Range<usize>, usize) {
        (self.offsets[c]..self.offsets[c + 1], self.offsets[c] - c)
    }
    /// Each fiber's point range and first segment.
    pub fn iter(&self) -> impl Iterator<Item = (Range<usize>, usize)> + '_ {
        (0..self.count()).map(|c| self.fiber(c))
    }
    /// The fiber of each point (`N` values).
    pub fn fiber_of_points(&self) -> Vec<u32> {
        (0..self.count()).flat_map(|c| std::iter::repeat_n(c as u32, self.offsets[c + 1] - self.offsets[c])).collect()
    }

    /// `x` holds exactly these fibers' points.
    pub fn check(&self, x: &[f64]) -> Result<(), FiberError> {
        if x.len() != 3 * self.points() {
            return Err(FiberError::ChainLayout { len: x.len(), points: self.points(), fibers: self.count() });
        }
        Ok(())
    }

    /// Run `f` on each fiber's points, naming the fiber's global point and segment indices in
    /// any error.
    fn each<T>(&self, mut f: impl FnMut(Range<usize>, usize) -> Result<T, FiberError>) -> Result<Vec<T>, FiberError> {
        self.iter().map(|(pts, seg)| f(pts.clone(), seg).map_err(|e| e.shifted(pts.start, seg))).collect()
    }

    /// Energy (summed over the fibers) and forces of every fiber into `out`; `q_mid` holds the
    /// Q of all segments (`6 (N - C)` values).
    pub fn forces(&self, mech: &mut FiberMechanics, x: &[f64], q_mid: Option<&[f64]>, p: &FiberParams, out: &mut [f64]) -> Result<Energy, FiberError> {
        self.check(x)?;
        if out.len() != x.len() {
            return Err(FiberError::OutLayout { len: out.len(), points: self.points() });
        }
        if let Some(q) = q_mid {
            if q.len() != 6 * self.segments() {
                return Err(FiberError::QLayout { len: q.len(), segments: self.segments() });
            }
        }
        let parts = self.each(|pts, seg| {
            let q = q_mid.map(|q| &q[6 * seg..6 * (seg + pts.len() - 1)]);
            mech.forces(&x[3 * pts.start..3 * pts.end], q, p, &mut out[3 * pts.start..3 * pts.end])
        })?;
        Ok(parts.iter().fold(Energy::default(), |a, e| Energy { bending: a.bending + e.bending, stretching: a.stretching + e.stretching, alignment: a.alignment + e.alignment }))
    }

    /// Unit tangents of all segments (`3 (N - C)` values).
    pub fn tangents(&self, x: &[f64], out: &mut [f64]) -> Result<(), FiberError> {
        self.segment_wise(x, out, tangents)
    }

    /// Midpoints of all segments (`3 (N - C)` values).
    pub fn midpoints(&self, x: &[f64], out: &mut [f64]) -> Result<(), FiberError> {
        self.segment_wise(x, out, segment_midpoints)
    }

    fn segment_wise(&self, x: &[f64], out: &mut [f64], f: fn(&[f64], &mut [f64]) -> Result<(), FiberError>) -> Result<(), FiberError> {
        self.check(x)?;
        if out.len() != 3 * self.segments() {
            return Err(FiberError::OutLayout { len: out.len(), points: self.segments() });
        }
        self.each(|pts, seg| f(&x[3 * pts.start..3 * pts.end], &mut out[3 * seg..3 * (seg + pts.len() - 1)]))?;
        Ok(())
    }

    /// Stretch statistics over all segments of all fibers (the mean weighted by segments).
    pub fn stretch_stats(&self, x: &[f64], ds: f64) -> Result<StretchStats, FiberError> {
        self.check(x)?;
        let stats = self.each(|pts, _| Ok((stretch_stats(&x[3 * pts.start..3 * pts.end], ds)?, pts.len() - 1)))?;
        let mut all = StretchStats { min: f64::INFINITY, max: f64::NEG_INFINITY, mean: 0.0 };
        for (s, segments) in &stats {
            all.min = all.min.min(s.min);
            all.max = all.max.max(s.max);
            all.mean += s.mean * *segments as f64;
        }
        all.mean /= self.segments() as f64;
        Ok(all)
    }

    /// The largest change of any segment's stretch `|X_{i+1} − X_i|/ds − 1` from `before` to
    /// `after` (two states of these fibers): the local error the adaptive time step controls.
    /// Non-finite when a point is.
    pub fn max_stretch_change(&self, before: &[f64], after: &[f64], ds: f64) -> Result<f64, FiberError> {
        self.check(before)?;
        self.check(after)?;
        let length = |x: &[f64], i: usize| ((x[3 * i + 3] - x[3 * i]).powi(2) + (x[3 * i + 4] - x[3 * i + 1]).powi(2) + (x[3 * i + 5] - x[3 * i + 2]).powi(2)).sqrt();
        let mut worst = 0.0f64;
        for (pts, _) in self.iter() {
            for i in pts.start..pts.end - 1 {
                let change = (length(after, i) - length(before, i)).abs() / ds;
                if !change.is_finite() {
                    return Ok(f64::INFINITY);
                }
                worst = worst.max(change);
            }
        }
        Ok(worst)
    }

    /// [`ImplicitStep::advance`] for every fiber (their matrices are independent blocks).
    pub fn advance_implicit(&self, step: &mut ImplicitStep, x: &mut [f64], v: &[f64], p: &FiberParams, mobility: &LocalMobility, dt: f64) -> Result<(), FiberError> {
        self.check(x)?;
        if v.len() != x.len() {
            return Err(FiberError::OutLayout { len: v.len(), points: self.points() });
        }
        self.each(|pts, _| step.advance(&mut x[3 * pts.start..3 * pts.end], &v[3 * pts.start..3 * pts.end], p, mobility, dt))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanics::tests::bent_fiber;

    /// Two bent fibers of 17 and 11 points, far apart, and their chains.
    fn two_fibers() -> (Vec<f64>, Chains) {
        let (a, mut b) = (bent_fiber(17, 0.05, 1), bent_fiber(11, 0.05, 2));
        b.iter_mut().for_each(|v| *v += 3.0);
        ([a, b].concat(), Chains::from_points(&[17, 11]).unwrap())
    }

    #[test]
    fn forces_of_two_fibers_are_each_fibers_own() {
        let (x, chains) = two_fibers();
        let p = FiberParams { e: 0.2, k: 10.0, beta: 0.0, ds: 0.05 };
        let mut mech = FiberMechanics::new();
        let mut f = vec![0.0; x.len()];
        let e = chains.forces(&mut mech, &x, None, &p, &mut f).unwrap();
        let (mut fa, mut fb) = (vec![0.0; 51], vec![0.0; 33]);
        let ea = mech.forces(&x[..51], None, &p, &mut fa).unwrap();
        let eb = mech.forces(&x[51..], None, &p, &mut fb).unwrap();
        assert_eq!(f, [fa, fb].concat());
        assert_eq!((e.bending, e.stretching), (ea.bending + eb.bending, ea.stretching + eb.stretching));
    }

    #[test]
    fn stretch_change_is_the_largest_segment_change_and_skips_the_gap_between_fibers() {
        let (x, chains) = two_fibers();
        let ds = 0.05;
        let mut y = x.clone();
        // the second fiber moves rigidly (the gap to the first changes, no segment does) ...
        y[51..].iter_mut().for_each(|v| *v += 0.3);
        assert!(chains.max_stretch_change(&x, &y, ds).unwrap() < 1e-12);
        // ... then its last point moves 0.001 along its last segment: a change of 0.001 / ds
        let (a, b) = (&y[78..81], &y[81..84]);
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
        let dir: Vec<f64> = (0..3).map(|k| (b[k] - a[k]) / l).collect();
        (0..3).for_each(|k| y[81 + k] += 0.001 * dir[k]);
        let change = chains.max_stretch_change(&x, &y, ds).unwrap();
        assert!((change - 0.001 / ds).abs() < 1e-12, "{change}");
        y[0] = f64::NAN;
        assert_eq!(chains.max_stretch_change(&x, &y, ds).unwrap(), f64::INFINITY);
        assert!(chains.max_stretch_change(&x, &y[3..], ds).is_err());
    }

    #[test]
    fn segments_are_concatenated_per_fiber() {
        let (x, chains) = two_fibers();
        assert_eq!((chains.count(), chains.points(), chains.segments()), (2, 28, 26));
        let mut t = vec![0.0; 3 * 26];
        chains.tangents(&x, &mut t).unwrap();
        let mut tb = vec![0.0; 30];
        tangents(&x[51..], &mut tb).unwrap();
        assert_eq!(&t[48..], &tb[..]);
    }

    #[test]
    fn errors_name_global_indices_and_bad_offsets_are_refused() {
        let (mut x, chains) = two_fibers();
        x[3 * 20 + 1] = f64::NAN;
        let mut t = vec![0.0; 78];
        assert!(matches!(chains.tangents(&x, &mut t), Err(FiberError::NonFinitePoint { index: 20, .. })));
        assert!(matches!(Chains::from_offsets(vec![0, 5, 7]), Err(FiberError::TooFewPointsIn { fiber: 1, n: 2 })));
        assert!(Chains::from_offsets(vec![1, 5]).is_err());
        assert!(Chains::from_offsets(vec![0]).is_err());
        assert!(matches!(chains.check(&x[3..]), Err(FiberError::ChainLayout { .. })));
    }

    #[test]
    fn elastic_forces_of_several_fibers_have_zero_net_force_and_torque_each() {
        let p = FiberParams { e: 0.2, k: 5.0, beta: 0.0, ds: 0.05 };
        let x = [bent_fiber(40, p.ds, 1), bent_fiber(25, p.ds, 7).iter().map(|v| v - 1.0).collect(), bent_fiber(12, p.ds, 3)].concat();
        let chains = Chains::from_points(&[40, 25, 12]).unwrap();
        let mut f = vec![0.0; x.len()];
        chains.forces(&mut FiberMechanics::new(), &x, None, &p, &mut f).unwrap();
        let scale = f.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        assert!(scale > 1.0, "the fibers are bent and stretched: {scale}");
        for (pts, _) in chains.iter() {
            let (mut net, mut torque) = ([0.0; 3], [0.0; 3]);
            for m in pts {
                let (r, fm) = (&x[3 * m..3 * m + 3], &f[3 * m..3 * m + 3]);
                for i in 0..3 {
                    net[i] += fm[i];
                    torque[i] += r[(i + 1) % 3] * fm[(i + 2) % 3] - r[(i + 2) % 3] * fm[(i + 1) % 3];
                }
            }
            assert!(net.iter().chain(&torque).all(|v| v.abs() < 1e-11 * scale), "{net:?} {torque:?}");
        }
    }
}
