//! Quasi-uniform markers on a sphere, with outward normals and equal area weights: the
//! Fibonacci lattice (equal-area by construction: one point per latitude band of equal area)
//! or the reflection-symmetric set of `crate::symmetric` (one octant's equal-area cells and
//! their 7 mirror images), chosen by [`MarkerSet`].

use crate::SphereError;

/// Area per marker in units of spacing², calibrated on the Fibonacci lattice (see `with_spacing`).
const SPACING_AREA: f64 = 1.07;

/// Marker positions, normals and area weights on the sphere `|x| = radius`.
#[derive(Clone, Debug)]
pub struct Markers {
    pub radius: f64,
    /// `3 N` coordinates, point-major.
    pub points: Vec<f64>,
    /// `3 N` outward unit normals.
    pub normals: Vec<f64>,
    /// Area of the sphere per marker, `4π R² / N`.
    pub area: f64,
    /// `Some(N₀)` for a reflection-symmetric set: marker `g N₀ + i` is octant marker `i`
    /// reflected by `g` (bit `a` of `g` set: coordinate `a` negated), `N = 8 N₀`. `None` for a
    /// set without that structure.
    pub octant: Option<usize>,
}

/// Which marker set a sphere uses (the scene option `domain.markers`). The default stays the
/// Fibonacci lattice: the symmetric set is as accurate in the interior but has 1.4-2.3 times the
/// slip between markers at the default spacing (docs/sphere.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MarkerSet {
    /// Invariant under the three axis reflections: the mobility matrices split into 8 blocks.
    Symmetric,
    /// The Fibonacci lattice: dense mobility matrices.
    #[default]
    Fibonacci,
}

impl MarkerSet {
    pub const NAMES: [&'static str; 2] = ["symmetric", "fibonacci"];

    pub fn name(self) -> &'static str {
        match self {
            MarkerSet::Symmetric => "symmetric",
            MarkerSet::Fibonacci => "fibonacci",
        }
    }

    /// The set named `name` (`"symmetric"` or `"fibonacci"`).
    pub fn parse(name: &str) -> Result<Self, SphereError> {
        match name {
            "symmetric" => Ok(MarkerSet::Symmetric),
            "fibonacci" => Ok(MarkerSet::Fibonacci),
            other => Err(SphereError::Invalid { name: "markers", value: format!("{other:?}"), allowed: "\"symmetric\" or \"fibonacci\"".into() }),
        }
    }

    /// The number of markers this set places for a target `count` (the symmetric set: the
    /// nearest multiple of 8, at least 8).
    pub fn count(self, count: usize) -> usize {
        match self {
            MarkerSet::Symmetric => 8 * (count.saturating_add(4) / 8).max(1),
            MarkerSet::Fibonacci => count,
        }
    }

    /// Place `count` markers (rounded by [`MarkerSet::count`]) on the sphere of `radius`.
    pub fn place(self, radius: f64, count: usize) -> Result<Markers, SphereError> {
        match self {
            MarkerSet::Symmetric => Markers::symmetric(radius, self.count(count) / 8),
            MarkerSet::Fibonacci => Markers::fibonacci(radius, count),
        }
    }

    /// The bytes forming and holding factors takes for a marker set whose dense factors take
    /// `dense` bytes: the symmetric set's blocks are 1/8 of them, and are assembled from the
    /// octant's columns, another 1/8.
    pub fn matrix_bytes(self, dense: u64) -> u64 {
        match self {
            MarkerSet::Symmetric => dense / 4,
            MarkerSet::Fibonacci => dense,
        }
    }
}


impl Markers {
    /// The Fibonacci lattice with `count` points.
    pub fn fibonacci(radius: f64, count: usize) -> Result<Self, SphereError> {
        check_radius(radius)?;
        if count < 4 {
            return Err(SphereError::Invalid { name: "marker count", value: count.to_string(), allowed: "at least 4".into() });
        }
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let mut normals = Vec::with_capacity(3 * count);
        for i in 0..count {
            let z = 1.0 - (2 * i + 1) as f64 / count as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            let n = [r * phi.cos(), r * phi.sin(), z];
            normals.extend_from_slice(&n);
        }
        Ok(Self::from_normals(radius, normals, None))
    }

    /// Markers at `radius` times the unit `normals` (`3 N`), with equal area weights.
    pub(crate) fn from_normals(radius: f64, normals: Vec<f64>, octant: Option<usize>) -> Self {
        let points = normals.iter().map(|c| radius * c).collect();
        let area = 4.0 * std::f64::consts::PI * radius * radius / (normals.len() / 3) as f64;
        Markers { radius, points, normals, area, octant }
    }

    /// The lattice whose mean nearest-neighbour distance is about `spacing` (same length unit
    /// as the radius). A Fibonacci lattice is less regular than a hexagonal one: with `N =
    /// area / (c spacing²)` its measured mean nearest-neighbour distance equals `spacing` for
    /// `c ≈ 1.07` (a perfect hexagonal lattice would have `c = √3/2`).
    pub fn with_spacing(radius: f64, spacing: f64) -> Result<Self, SphereError> {
        Self::fibonacci(radius, Self::count_for_spacing(radius, spacing)?)
    }

    /// How many markers [`Markers::with_spacing`] places: known before any allocation, so the
    /// memory their matrices need can be checked first.
    pub fn count_for_spacing(radius: f64, spacing: f64) -> Result<usize, SphereError> {
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(SphereError::Invalid { name: "marker_spacing", value: spacing.to_string(), allowed: "a positive finite length".into() });
        }
        let area = 4.0 * std::f64::consts::PI * radius * radius;
        let count = (area / (SPACING_AREA * spacing * spacing)).round().max(4.0);
        if !(count < usize::MAX as f64 / 64.0) {
            return Err(SphereError::Invalid { name: "marker_spacing", value: format!("{spacing:e}"), allowed: format!("a spacing that gives a countable number of markers on radius {radius}") });
        }
        Ok(count as usize)
    }

    pub fn len(&self) -> usize {
        self.points.len() / 3
    }

    /// Which set these markers are (a reflection-symmetric structure or none).
    pub fn set(&self) -> MarkerSet {
        match self.octant {
            Some(_) => MarkerSet::Symmetric,
            None => MarkerSet::Fibonacci,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Mean distance from each marker to its nearest neighbour (O(N²/2); for reports).
    pub fn mean_spacing(&self) -> f64 {
        let n = self.len();
        let p = &self.points;
        let mut total = 0.0;
        for i in 0..n {
            let mut best = f64::INFINITY;
            for j in 0..n {
                if i != j {
                    let d2 = (0..3).map(|c| (p[3 * i + c] - p[3 * j + c]).powi(2)).sum::<f64>();
                    best = best.min(d2);
                }
            }
            total += best.sqrt();
        }
        total / n as f64
    }
}

pub(crate) fn check_radius(radius: f64) -> Result<(), SphereError> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(SphereError::Invalid { name: "radius", value: radius.to_string(), allowed: "a positive finite number".into() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_lie_on_the_sphere_with_unit_normals_and_the_requested_spacing() {
        let m = Markers::with_spacing(1.0, 0.1).unwrap();
        for i in 0..m.len() {
            let r: f64 = (0..3).map(|c| m.points[3 * i + c].powi(2)).sum::<f64>().sqrt();
            assert!((r - 1.0).abs() < 1e-14);
            let dot: f64 = (0..3).map(|c| m.points[3 * i + c] * m.normals[3 * i + c]).sum();
            assert!((dot - 1.0).abs() < 1e-14);
        }
        let s = m.mean_spacing();
        assert!((s / 0.1 - 1.0).abs() < 0.03, "mean spacing {s}");
        assert!((m.area * m.len() as f64 - 4.0 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn quadrature_with_area_weights_integrates_low_order_polynomials() {
        // ∫ z² dA = 4π/3 on the unit sphere; ∫ x dA = 0
        let m = Markers::fibonacci(1.0, 2000).unwrap();
        let z2: f64 = (0..m.len()).map(|i| m.points[3 * i + 2].powi(2)).sum::<f64>() * m.area;
        let x: f64 = (0..m.len()).map(|i| m.points[3 * i]).sum::<f64>() * m.area;
        assert!((z2 - 4.0 * std::f64::consts::PI / 3.0).abs() < 1e-5);
        assert!(x.abs() < 1e-2);
    }
}
