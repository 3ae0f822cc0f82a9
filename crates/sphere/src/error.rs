use thiserror::Error;

#[derive(Debug, Error)]
pub enum SphereError {
    #[error("{name} = {value} is not allowed: {allowed}")]
    Invalid { name: &'static str, value: String, allowed: String },
    #[error("the mobility matrix is not positive definite (Cholesky failed at pivot {pivot}); markers closer than the kernel width make it numerically singular: increase marker_spacing or add a Tikhonov shift")]
    NotPositiveDefinite { pivot: usize },
    #[error("the scene needs {} for its boundary matrices, more than the {available} bytes allowed: lower n or raise marker_spacing", bytes_text(*needed))]
    TooLarge { needed: u64, available: u64 },
    #[error("interrupted while forming the boundary matrices; nothing was cached")]
    Interrupted,
    #[error("cache file {path}: {reason}")]
    Cache { path: String, reason: String },
}

/// `needed` bytes as a number, or "more than 1.8e19 bytes" where the count saturated.
fn bytes_text(needed: u64) -> String {
    if needed == u64::MAX {
        format!("more than {:.1e} bytes", u64::MAX as f64)
    } else {
        format!("{needed} bytes")
    }
}
