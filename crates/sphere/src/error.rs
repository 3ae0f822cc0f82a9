use thiserror::Error;

#[derive(Debug, Error)]
pub enum SphereError {
    #[error("{name} = {value} is not allowed: {allowed}")]
    Invalid { name: &'static str, value: String, allowed: String },
    #[error("the mobility matrix is not positive definite (Cholesky failed at pivot {pivot}); markers closer than the kernel width make it numerically singular: increase marker_spacing or add a Tikhonov shift")]
    NotPositiveDefinite { pivot: usize },
    #[error("the scene needs {needed} bytes for its boundary matrices, more than the {available} allowed: lower n or raise marker_spacing")]
    TooLarge { needed: u64, available: u64 },
    #[error("interrupted while forming the boundary matrices; nothing was cached")]
    Interrupted,
    #[error("cache file {path}: {reason}")]
    Cache { path: String, reason: String },
}
