//! Shared by the closure crate's integration tests.

pub mod npz;
