//! gilo: Gaussian integral linear operators.
//!
//! This facade re-exports the workspace crates so that a library user can depend on one crate.
//! The `gilo` command-line tool lives in `crates/gilo-cli`.

pub use gilo_core as core;
