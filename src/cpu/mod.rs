//! The CPU reference path: the same numerics as the WGSL kernels, in Rust.

pub mod solve;
pub mod step;
