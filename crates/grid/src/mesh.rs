//! The periodic box: sizes, spacing, node coordinates and index arithmetic.

use crate::GridError;

/// Symmetric tensor components stored in a `(6, n, n, n)` field, in this order.
pub const SYM_COMPONENTS: [(usize, usize); 6] = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];

/// Where a field's values sit on the MAC grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NodeKind {
    /// Cell centres: pressure, Q, scalars.
    Center,
    /// Faces normal to axis `d` (velocity component `d`).
    Face(usize),
}

impl NodeKind {
    /// Offset of node index 0 from the box corner along `axis`, in cells.
    #[inline]
    pub fn offset(self, axis: usize) -> f64 {
        match self {
            NodeKind::Face(d) if d == axis => 0.0,
            _ => 0.5,
        }
    }

    /// Parse the names used at the Python boundary.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "center" => Some(NodeKind::Center),
            "face_x" => Some(NodeKind::Face(0)),
            "face_y" => Some(NodeKind::Face(1)),
            "face_z" => Some(NodeKind::Face(2)),
            _ => None,
        }
    }
}

/// A cubic periodic box of side `length` centred at the origin with `n³` cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    n: usize,
    length: f64,
}

impl Grid {
    pub fn new(n: usize, length: f64) -> Result<Self, GridError> {
        if n < 8 {
            return Err(GridError::TooFewCells(n));
        }
        if n % 2 != 0 {
            return Err(GridError::OddCells(n));
        }
        if !(length.is_finite() && length > 0.0) {
            return Err(GridError::BadLength(length));
        }
        Ok(Grid { n, length })
    }
    #[inline]
    pub fn n(&self) -> usize {
        self.n
    }
    #[inline]
    pub fn length(&self) -> f64 {
        self.length
    }
    #[inline]
    pub fn h(&self) -> f64 {
        self.length / self.n as f64
    }
    /// Number of nodes of one field, `n³`.
    #[inline]
    pub fn size(&self) -> usize {
        self.n * self.n * self.n
    }
    /// Flat index of node `(i, j, k)` (already wrapped into `0..n`).
    #[inline]
    pub fn idx(&self, i: usize, j: usize, k: usize) -> usize {
        (i * self.n + j) * self.n + k
    }
    /// Coordinate of node index `i` along `axis` for nodes of `kind`.
    #[inline]
    pub fn coord(&self, kind: NodeKind, axis: usize, i: usize) -> f64 {
        -0.5 * self.length + (i as f64 + kind.offset(axis)) * self.h()
    }
    /// Shape `(n, n, n, 3)` coordinates of all nodes of `kind`, flattened in C order.
    pub fn nodes(&self, kind: NodeKind) -> Vec<f64> {
        let n = self.n;
        let mut out = Vec::with_capacity(3 * self.size());
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    out.push(self.coord(kind, 0, i));
                    out.push(self.coord(kind, 1, j));
                    out.push(self.coord(kind, 2, k));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_sizes() {
        assert_eq!(Grid::new(4, 1.0), Err(GridError::TooFewCells(4)));
        assert_eq!(Grid::new(9, 1.0), Err(GridError::OddCells(9)));
        assert!(matches!(Grid::new(8, -1.0), Err(GridError::BadLength(_))));
        assert!(matches!(Grid::new(8, f64::NAN), Err(GridError::BadLength(_))));
    }

    #[test]
    fn node_coordinates_follow_the_mac_convention() {
        let g = Grid::new(8, 2.0).unwrap();
        assert!((g.coord(NodeKind::Center, 0, 0) - (-1.0 + 0.125)).abs() < 1e-15);
        assert!((g.coord(NodeKind::Face(0), 0, 0) - (-1.0)).abs() < 1e-15);
        assert!((g.coord(NodeKind::Face(0), 1, 0) - (-1.0 + 0.125)).abs() < 1e-15);
    }
}
