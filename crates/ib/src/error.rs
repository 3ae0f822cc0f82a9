use thiserror::Error;

/// Errors of the IB layer; every message names the offending argument and what is allowed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum IbError {
    #[error("kernel = {name:?} is not allowed; expected one of {allowed}")]
    UnknownKernel { name: String, allowed: String },
    #[error("kind = {0:?} is not allowed; expected \"center\", \"face_x\", \"face_y\", \"face_z\" or \"faces\"")]
    UnknownPlacement(String),
    #[error(
        "points: point {index} has a non-finite coordinate ({x}, {y}, {z}); all coordinates must be finite"
    )]
    NonFinitePoint { index: usize, x: f64, y: f64, z: f64 },
    #[error("{name}: {got} values is not allowed; expected {expected} ({what})")]
    Length { name: &'static str, got: usize, expected: usize, what: String },
    #[error("kind \"faces\" puts component d on the faces normal to d: it needs 3 components, got {0}")]
    StaggeredComponents(usize),
    #[error("components = 0 is not allowed: spread or interpolate at least one component")]
    NoComponents,
}
