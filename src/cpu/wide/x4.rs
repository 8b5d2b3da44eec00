//! Four lanes: each lane value one AVX2 register (`#[target_feature(enable = "avx2")]`,
//! chosen at run time where the processor has AVX2). The width for processors without
//! AVX-512, and for lane groups of four runs or fewer.
//!
//! Measured on an AVX2 machine (AMD EPYC, 2026-12-18, docs/benchmarks.md): with eight lanes
//! (two AVX2 registers per value) the solve's live values spilled and eight side by side ran
//! at 1.2 to 1.5 times one system at a time; with four, 2.3 to 2.4 times.

width_module!($, 4, 32, "avx2", "avx2");
