//! A process-wide request to stop forming the sphere's matrices (Ctrl-C in Python).
//!
//! Formation is minutes of column solves at n = 64; the binding polls for Ctrl-C while it runs
//! and calls [`request`], the column loop checks [`requested`] before each column and the
//! formation returns [`crate::SphereError::Interrupted`] with nothing cached. The dense Cholesky
//! factorization that follows cannot stop midway: a request during it is honoured when it ends.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Ask every formation in progress to stop.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Withdraw the request (before a new long call).
pub fn clear() {
    REQUESTED.store(false, Ordering::Relaxed);
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}
