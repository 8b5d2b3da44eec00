//! Runs stepped side by side, one per SIMD lane (issue 16), at two widths chosen at run time:
//! [`x4`] (four lanes, AVX2) and [`x8`] (eight lanes, AVX-512). Each width module is the same
//! source, `lanes.rs` (the block-tridiagonal solve of `LANES` systems), `simd.rs` (the lane
//! values) and `lockstep.rs` (the step and the group loop), compiled once per width with its
//! own `LANES`, alignment and instructions (the `lane_aligned!` and `lane_isa!` of `x4.rs` and
//! `x8.rs`). Each lane is its run's single-run path bit for bit at either width (tested).
//!
//! This module holds what does not depend on the width: which runs the lanes take, which runs
//! share a group, which width this processor steps fastest, and [`run_group`] at a width.

use crate::scene::{Scene, Scheme};
use crate::summary::RunSummary;
use std::sync::atomic::AtomicBool;

/// The body of a width module (`x4.rs`, `x8.rs`): its `LANES`, `isa()`, the `lane_aligned!`
/// (each item on a register's boundary, `$align` bytes) and `lane_isa!` (an `unsafe fn`
/// compiled for the instructions `$enable`, to be called only where `isa()` holds) that its
/// files use, and the files, compiled for this width. (`$d` is a `$` for the inner macros.)
macro_rules! width_module {
    ($d:tt, $lanes:tt, $align:tt, $enable:tt, $($feature:tt),+) => {
        /// Lanes per group.
        pub const LANES: usize = $lanes;

        /// Whether this processor has the instructions these lanes are compiled for.
        pub fn isa() -> bool {
            #[cfg(target_arch = "x86_64")]
            {
                $(std::arch::is_x86_feature_detected!($feature))&&+
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                false
            }
        }

        macro_rules! lane_aligned {
            ($d($d i:item)*) => { $d( #[repr(C, align($align))] $d i )* };
        }

        macro_rules! lane_isa {
            ($d(#[$d m:meta])* $d v:vis unsafe fn $d($d rest:tt)*) => {
                #[cfg(target_arch = "x86_64")]
                #[target_feature(enable = $enable)]
                $d(#[$d m])* $d v unsafe fn $d($d rest)*
            };
        }

        #[allow(clippy::duplicate_mod)] // one source, compiled once per width
        #[path = "lanes.rs"]
        pub mod lanes;
        #[allow(clippy::duplicate_mod)]
        #[path = "lockstep.rs"]
        pub mod lockstep;
        #[allow(clippy::duplicate_mod)]
        #[path = "simd.rs"]
        pub mod simd;
    };
}

#[path = "x4.rs"]
pub mod x4;
#[path = "x8.rs"]
pub mod x8;

/// A lane group's width.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Width {
    /// Four lanes, one AVX2 register per value ([`x4`]).
    X4,
    /// Eight lanes, one AVX-512 register per value ([`x8`]).
    X8,
}

impl Width {
    /// Both widths, narrowest first.
    pub const ALL: [Width; 2] = [Width::X4, Width::X8];

    /// Runs stepped side by side.
    pub fn lanes(self) -> usize {
        match self {
            Width::X4 => x4::LANES,
            Width::X8 => x8::LANES,
        }
    }

    /// Whether this processor has the instructions the width is compiled for (without them it
    /// runs, with the same results, in SSE2 registers: slower than one run at a time).
    pub fn fits(self) -> bool {
        match self {
            Width::X4 => x4::isa(),
            Width::X8 => x8::isa(),
        }
    }

    /// The widths this processor has the instructions for, narrowest first.
    pub fn fitting() -> impl DoubleEndedIterator<Item = Width> {
        Width::ALL.into_iter().filter(|w| w.fits())
    }

    /// The widest width this processor has the instructions for: where lanes step faster
    /// than runs one at a time (measured, docs/benchmarks.md). `None` without AVX2: with
    /// SSE2 alone each lane value takes two registers and the lanes were slower.
    pub fn best() -> Option<Width> {
        Width::fitting().next_back()
    }

    /// For a group of `runs` runs at most this wide: the narrowest width that holds them all
    /// at once where the processor has it (no lane idles for want of a run), else `self`.
    pub fn for_runs(self, runs: usize) -> Width {
        Width::fitting()
            .filter(|w| w.lanes() <= self.lanes())
            .find(|w| runs <= w.lanes())
            .unwrap_or(self)
    }

    /// How many times as fast as one run alone a full group of this width steps a node of
    /// each of its runs: the low end of what `bench --sweep` measured on one core with the
    /// instructions (docs/benchmarks.md, "Eight lanes on AVX-512": 1.43 to 1.78 at four lanes,
    /// 1.48 to 2.24 at eight, groups of one chain), so that the planner puts runs in lanes only
    /// where the lanes pay.
    pub fn gain(self) -> f64 {
        match self {
            Width::X4 => 1.3,
            Width::X8 => 1.5,
        }
    }

    /// Its name in benchmarks and notices.
    pub fn name(self) -> &'static str {
        match self {
            Width::X4 => "4 lanes (AVX2)",
            Width::X8 => "8 lanes (AVX-512)",
        }
    }
}

/// Whether a scene can be stepped in lanes: the SHAKE scheme, no series (the lanes keep no
/// per-step recorder; such runs take the single-run path), the prescribed drive (the lanes
/// prescribe the pulled end; a falling mass takes the single-run path too), no bending (the
/// lanes have no bending passes), no friction (nor friction's) and a run that takes a step.
pub fn lanes_take(scene: &Scene) -> bool {
    scene.scheme == Scheme::Shake
        && !scene.output.any()
        && scene.mass_ratio == 0.0
        && scene.bending == 0.0
        && scene.friction == 0.0
        && scene.t_end > 0.0
}

/// The key of the lane groups a scene's run may join: runs with equal keys have one segment
/// length (`1 / segments_per_length`) and may share a group, whatever their chains' node
/// counts (a shorter chain is padded with decoupled rows, [`x8::lockstep::LaneStepper::load`]).
pub fn lane_key(scene: &Scene) -> u32 {
    scene.segments_per_length
}

/// A lane group may pad its chains by at most this much: its longest chain has at most this
/// many times the nodes of its shortest, so the node-steps it steps (the longest chain's nodes
/// in every lane) are at most this many times its runs' own. The lanes step a
/// node in 0.5 to 0.75 of the time one run alone takes (docs/benchmarks.md, "Chains of
/// different lengths in one group"), so a group padded by a quarter keeps most of that gain;
/// a run whose chain would pad the group more starts the next group.
pub const MAX_PADDING: f64 = 1.25;

/// The lockstep `run_group` of `width` ([`x4::lockstep::run_group`],
/// [`x8::lockstep::run_group`]): the runs `order` of `scenes`, all of one [`lane_key`] and
/// taken by [`lanes_take`], `width.lanes()` at a time.
pub fn run_group(
    width: Width,
    scenes: &[Scene],
    order: &[usize],
    stop: &AtomicBool,
    emit: &mut dyn FnMut(usize, RunSummary),
) {
    match width {
        Width::X4 => x4::lockstep::run_group(scenes, order, stop, emit),
        Width::X8 => x8::lockstep::run_group(scenes, order, stop, emit),
    }
}

/// Runs `$body` with `$m` naming the width module of `$w` ([`x4`] or [`x8`]): code written
/// once against `$m::lanes`, `$m::LANES`, ... for either width.
macro_rules! with_width {
    ($w:expr, $m:ident => $body:expr) => {
        match $w {
            $crate::cpu::wide::Width::X4 => {
                use $crate::cpu::wide::x4 as $m;
                $body
            }
            $crate::cpu::wide::Width::X8 => {
                use $crate::cpu::wide::x8 as $m;
                $body
            }
        }
    };
}
pub(crate) use with_width;
