//! Errors of the fiber crate: messages name the argument, its value and what is allowed.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum FiberError {
    #[error("X: {len} coordinates is not a whole number of 3-vectors; expected shape (M + 1, 3)")]
    PointsLayout { len: usize },
    #[error("X: {n} points is not allowed; a fiber needs at least 3 points (M >= 2 segments)")]
    TooFewPoints { n: usize },
    #[error("X: point {index} is not finite ({value:?}); coordinates must be finite")]
    NonFinitePoint { index: usize, value: [f64; 3] },
    #[error("X: segment {index} has length {length:e}; consecutive points must be distinct")]
    DegenerateSegment { index: usize, length: f64 },
    #[error("{name} = {value} is not allowed; expected {allowed}")]
    Parameter { name: &'static str, value: f64, allowed: &'static str },
    #[error("Q_mid: {len} values do not match {segments} segments; expected shape (M, 6) = ({segments}, 6)")]
    QLayout { len: usize, segments: usize },
    #[error("Q_mid: segment {index} has a non-finite component; Q must be finite")]
    NonFiniteQ { index: usize },
    #[error("out: {len} values do not match {points} points; expected shape ({points}, 3)")]
    OutLayout { len: usize, points: usize },
    #[error("X: point {index} at distance {distance} from the centre is not inside the sphere of radius {radius}")]
    OutsideSphere { index: usize, distance: f64, radius: f64 },
    #[error("fiber offsets: {reason}")]
    ChainOffsets { reason: &'static str },
    #[error("fiber {fiber}: {n} points is not allowed; every fiber needs at least 3 points")]
    TooFewPointsIn { fiber: usize, n: usize },
    #[error("X: {len} coordinates do not match {fibers} fibers of {points} points in all; expected shape ({points}, 3)")]
    ChainLayout { len: usize, points: usize, fibers: usize },
    #[error("fiber scheme history: {len} values do not match {points} points; expected 6 × {points} + 1 (the last increment, the last velocity, the last step)")]
    HistoryLayout { len: usize, points: usize },
    #[error("random walk: radius = {radius} is not allowed for ds = {ds}; expected radius > 4 ds")]
    SphereTooSmall { radius: f64, ds: f64 },
}

impl FiberError {
    /// Whether the error is a numerical failure (as opposed to invalid input).
    pub fn is_numerical(&self) -> bool {
        matches!(self, FiberError::DegenerateSegment { .. })
    }

    /// The same error with point indices counted from `points` and segment indices from
    /// `segments`: for an error of one fiber of several stored in one slice.
    pub fn shifted(self, points: usize, segments: usize) -> Self {
        match self {
            FiberError::NonFinitePoint { index, value } => FiberError::NonFinitePoint { index: index + points, value },
            FiberError::OutsideSphere { index, distance, radius } => FiberError::OutsideSphere { index: index + points, distance, radius },
            FiberError::DegenerateSegment { index, length } => FiberError::DegenerateSegment { index: index + segments, length },
            FiberError::NonFiniteQ { index } => FiberError::NonFiniteQ { index: index + segments },
            other => other,
        }
    }
}
