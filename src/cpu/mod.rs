//! The CPU reference path: the same numerics as the WGSL kernels, in Rust. `step.rs` is the
//! twin of kernels/step.wgsl's step, `solve.rs` of its banded solve, `run.rs` of its loop over
//! steps.

pub mod bending;
pub mod profile;
pub mod run;
pub mod solve;
pub mod step;
pub mod wide;
