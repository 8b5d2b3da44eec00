//! Host side of `kernels/step.wgsl`: ensembles of runs stepped on the device, one workgroup
//! per run, and the run's history fed to the same detectors as the CPU path.
//!
//! What lives where:
//! - on the device: the whole step (free update, Newton on the position constraints with the
//!   contact active set, the partitioned banded solve, the velocity stage, the forces), the
//!   step size, every per-node measurement of the diagnostics (the pressure fit on the main
//!   contact arc `P_C`, the hanging length `s_C`, the energy and the pull's power, the
//!   tension range, the curvature sums over the free side: `sum w kappa^6`, `kappa^8`, the
//!   peak, the straight tip, the tip's turning), the per-step bookkeeping of [`RunRecord`]
//!   ([`Book`]: step statistics, tension range, the energy ledger, the watch on the end of
//!   the snap) and the per-run stop (`t_end`, a failed step, the chain going slack, an energy
//!   gain, the run's events: there the host asks the fit, as the CPU loop does, and lets the
//!   run end or sends it on), at the step where the CPU path stops;
//! - one pipeline per [`StepVariant`]: runs are batched by what they ask for (gravity, series,
//!   the snap), and a batch's pipeline is compiled without the code its runs need not;
//! - the run's history ([`HistRecord`], 64 bytes per step: `P_C` and `s_C` while the
//!   lift-off watch is on, then the curvature sums) stays on the device. At the step where
//!   `P_C` first goes negative the device fits the lift-off (`lift_off_fit`, twin of
//!   [`crate::events::liftoff::LiftOffDetector::finish`]) and drops those entries; once the
//!   run has ended, `kernels/snap_fit.wgsl` fits the blow-up on the curvature entries
//!   ([`super::snap_fit`], twin of [`crate::events::snap::SnapDetector::finish`]);
//! - on the host: [`RunRecord`] (shared with the CPU path) turns the device's [`Book`] and
//!   [`super::snap_fit::SnapFit`] into the status and the summary. After each dispatch it
//!   reads each run's [`RunState`] and [`Book`] (328 bytes), and once per lifted run its
//!   `SnapFit` (1168 bytes); never node data, and no history while it fits the run's buffer.
//!   A history that outgrows its buffer ([`default_hist_cap`] entries, when it cannot take
//!   another dispatch) is read and emptied, and that run's fits are then made on the host
//!   from the entries read, with the CPU path's code (as are those of a fit that would pass
//!   the software adapter's loop limit);
//! - the series a scene asks for are recorded on the device (`record_series`, twin of
//!   [`crate::events::series::SeriesRecorder::observe`]) into a per-run buffer of f64 words
//!   that the host reads when half full and at the run's end ([`parse_series`]).

use super::snap_fit::FitParams;
use super::{GpuContext, GpuError};
use crate::cpu::solve::SingularBlock;
use crate::cpu::step::{StepError, starts_on_disk};
use crate::events::liftoff::{LiftOff, LiftOffRule};
use crate::events::series::{CollapseProfile, Recorded, scalar_series};
use crate::events::snap::{Sample, TIP_LENGTH};
use crate::math::Vec2;
use crate::scene::chain::{InitialChain, initial_chain};
use crate::scene::{Output, Scene, Scheme, Series, Stop};
use crate::summary::RunSummary;
use crate::summary::record::{RunRecord, Totals, energy_floor, falling_mass, rest_energy};
use bytemuck::{Pod, Zeroable};
use std::sync::atomic::Ordering::Relaxed;
use std::time::Instant;

/// Invocations per workgroup that the step kernel is compiled for (its override `WG`): 64, the
/// verified default, and 128 and 256 for batches of few runs ([`workgroup_size_rule`]).
pub const WORKGROUP_SIZES: [u32; 3] = [64, 128, 256];
/// The default workgroup size, and the one on a software adapter.
pub const WORKGROUP_SIZE: u32 = WORKGROUP_SIZES[0];
/// The most chunks of the partitioned solve (`MAX_CHUNKS` in the kernel): the reduced system's
/// arrays in workgroup memory are sized by it, not by the workgroup size.
pub const MAX_CHUNKS: usize = 64;
/// Invocations a GPU keeps resident, by the occupancy model of docs/gpu.md: an H100's 132 SMs
/// at 512 each (its 64 K registers per SM at 128 per invocation).
pub const RESIDENT_INVOCATIONS: usize = 132 * 512;
/// The fewest block rows per invocation that a larger workgroup must leave: below it a node
/// pass is mostly its fixed cost, and a larger workgroup shortens nothing.
pub const MIN_ROWS_PER_INVOCATION: usize = 8;

/// The workgroup size for a batch of `runs` runs whose largest has `n_rows` block rows, on a
/// hardware adapter (a software one takes [`WORKGROUP_SIZE`]): the largest of
/// [`WORKGROUP_SIZES`] with `runs x size` within [`RESIDENT_INVOCATIONS`] and at least
/// [`MIN_ROWS_PER_INVOCATION`] rows per invocation, else 64.
///
/// Why (docs/gpu.md, "Choosing the workgroup size"): bytes per node-step do not depend on the
/// workgroup size, so a batch that fills the device (4096 runs) is bound by memory whatever
/// it is, and 64 keeps the most runs resident to hide the solve's serial latency. A batch
/// that leaves the device idle is bound by each run's step time, whose node passes take
/// `n_rows / size` trips: there a larger workgroup puts the idle invocations to work.
pub fn workgroup_size_rule(runs: usize, n_rows: usize) -> u32 {
    WORKGROUP_SIZES
        .into_iter()
        .rev()
        .find(|&w| {
            runs * w as usize <= RESIDENT_INVOCATIONS
                && n_rows >= MIN_ROWS_PER_INVOCATION * w as usize
        })
        .unwrap_or(WORKGROUP_SIZE)
}
/// Steps each run takes per dispatch before the host reads the samples back.
pub const DEFAULT_STEPS_PER_DISPATCH: u32 = 64;
/// Largest device memory one batch of runs may take (bytes), whatever the adapter allows.
pub const MAX_BATCH_BYTES: u64 = 1 << 30;
/// Entries of each run's history buffer per segment per L (64 bytes each; one per step, two at
/// lift-off): the steps scale with the mesh, and a run at 500 segments per L to t = 1.5 takes
/// 1684 steps after lift-off (pi2 = 1/(2 pi), pi3 = 0). A history that outgrows its buffer is
/// read back and fitted on the host.
pub const HIST_ENTRIES_PER_SEGMENT: u32 = 4;
/// The fewest entries of a history buffer.
pub const MIN_HIST_CAP: u32 = 1024;

/// The history buffer's entries for a sweep of `scenes`.
pub fn default_hist_cap(scenes: &[Scene]) -> u32 {
    let spl = scenes
        .iter()
        .map(|s| s.segments_per_length)
        .max()
        .unwrap_or(0);
    spl.saturating_mul(HIST_ENTRIES_PER_SEGMENT)
        .max(MIN_HIST_CAP)
}

/// Run outcome codes of the kernel (`RunState.status`, `StepSample.error`).
pub mod code {
    /// Still stepping.
    pub const RUNNING: u32 = 0;
    /// Reached `t_end`.
    pub const REACHED_T_END: u32 = 1;
    /// Newton did not converge.
    pub const NEWTON_STALLED: u32 = 2;
    /// A singular pivot block.
    pub const SINGULAR: u32 = 3;
    /// A non-finite state.
    pub const NON_FINITE: u32 = 4;
    /// The step ran into the software adapter's loop limit.
    pub const LOOP_LIMIT: u32 = 6;
    /// Stopped after a step whose tension range ends the run (`compressed`;
    /// [`super::Book::event_value`]: the minimum tension).
    pub const STOPPED_COMPRESSED: u32 = 7;
    /// Stopped after an energy check found a gain ([`super::Book::event_value`]: the gain).
    pub const STOPPED_ENERGY_GAIN: u32 = 8;
    /// Stopped where the run's events may be over ([`crate::summary::record::RunRecord::events_candidate`];
    /// [`super::Book::event_time`]: the observation): the host decides, and the run ends or
    /// goes on.
    pub const STOPPED_AT_EVENTS: u32 = 9;
}

/// `StepParams::events` bits: the events the scene asks for and whether it ends at them.
pub mod events {
    /// `output.events` holds `"lift_off"`.
    pub const LIFT_OFF: u32 = 1;
    /// `output.events` holds `"snap"`: the snap's history is recorded and watched.
    pub const SNAP: u32 = 2;
    /// `numerics.stop = "events"`.
    pub const STOP: u32 = 4;
}

/// The specialisation of the step kernel a batch runs: its pipeline-overridable constants
/// `WITH_GRAVITY`, `WITH_SERIES`, `WITH_SNAP`, `WITH_BENDING` and `WITH_FRICTION`
/// (kernels/step.wgsl). A pipeline without one leaves that code out (the gravity terms, the
/// series' measurements and records, the curvature history after lift-off, the bending forces,
/// the pulley's friction); the run's own constants ([`StepParams`]) still choose
/// within it, so a pipeline with more than a run needs computes the same numbers, bit for bit
/// (tests/integration/gpu.rs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct StepVariant {
    /// Some run has gravity (`pi3 > 0`).
    pub gravity: bool,
    /// Some run asks for series.
    pub series: bool,
    /// Some run asks for the snap (its curvature history after lift-off).
    pub snap: bool,
    /// Some run has bending stiffness (`chain.bending > 0`).
    pub bending: bool,
    /// Some run has pulley friction (`contact.friction > 0`).
    pub friction: bool,
}

impl StepVariant {
    /// The pipeline with every part compiled in.
    pub const ALL: StepVariant = StepVariant {
        gravity: true,
        series: true,
        snap: true,
        bending: true,
        friction: true,
    };

    /// What a run with constants `p` needs.
    pub fn of(p: &StepParams) -> StepVariant {
        StepVariant {
            gravity: p.with_gravity != 0,
            series: p.series != 0,
            snap: p.events & events::SNAP != 0,
            bending: p.bending > 0.0,
            friction: p.friction > 0.0,
        }
    }

    /// What a run of `scene` needs (as [`StepVariant::of`] its constants).
    pub fn of_scene(scene: &Scene) -> StepVariant {
        StepVariant {
            gravity: scene.pi3 > 0.0,
            series: scene.output.any(),
            snap: scene.events.snap,
            bending: scene.bending > 0.0,
            friction: scene.friction > 0.0,
        }
    }

    /// The parts of either.
    pub fn union(self, o: StepVariant) -> StepVariant {
        StepVariant {
            gravity: self.gravity || o.gravity,
            series: self.series || o.series,
            snap: self.snap || o.snap,
            bending: self.bending || o.bending,
            friction: self.friction || o.friction,
        }
    }

    /// The pipeline constants, with the adapter's `COUNT_TRIPS` (kernels/common.wgsl), the
    /// context's `COUNT_TRAFFIC` (kernels/step.wgsl) and the workgroup size `wg` (`WG`).
    pub fn constants(
        &self,
        count_trips: bool,
        count_traffic: bool,
        wg: u32,
    ) -> [(&'static str, f64); 8] {
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        [
            ("WG", wg as f64),
            ("WITH_GRAVITY", b(self.gravity)),
            ("WITH_SERIES", b(self.series)),
            ("WITH_SNAP", b(self.snap)),
            ("WITH_BENDING", b(self.bending)),
            ("WITH_FRICTION", b(self.friction)),
            ("COUNT_TRIPS", b(count_trips)),
            ("COUNT_TRAFFIC", b(count_traffic)),
        ]
    }
}

/// `Book::sw_flags` bits: the watch on the end of the snap event ([`SnapWatch`]'s fields).
///
/// [`SnapWatch`]: crate::events::snap::SnapWatch
pub mod watch {
    /// The window end was seen (`sw_i_end`, `sw_t_end`, `sw_sum6_end`).
    pub const END: u32 = 1;
    /// The excursion above the window-end value has ended.
    pub const EXCURSION_OVER: u32 = 2;
    /// The peak reached the tip region (`sw_tip_sign`).
    pub const TIP: u32 = 4;
    /// The tip's turning changed sign since.
    pub const REVERSED: u32 = 8;
    /// The run goes on to `t_end` (no fit where the searches ended).
    pub const DECLINED: u32 = 16;
}

/// llvmpipe/lavapipe ends every loop of an invocation once all its loops have taken 65535
/// trips in one dispatch (`LAVAPIPE_LOOP_LIMIT` in the kernel). The budget of a dispatch there
/// is half of it: lavapipe counts more than `count_trip` does, by an amount that depends on
/// the kernel's code (measured: once the fast projection was added, a SHAKE run at 40 per L
/// went wrong in a dispatch of 97 steps counted below 65535 trips; with a budget of 20000, or
/// of half the limit, it matches the CPU node by node).
pub const SOFTWARE_TRIP_BUDGET: u32 = LAVAPIPE_LOOP_LIMIT / 2;

/// The loop limit of llvmpipe/lavapipe (trips per invocation and dispatch).
pub const LAVAPIPE_LOOP_LIMIT: u32 = 65535;

/// An upper bound on the loop trips one invocation takes in one step of a run with `n_rows`
/// block rows at `wg` invocations: 40 Newton iterations, 6 velocity passes and 6 passes of the
/// solve for the new state's constraint forces (`acceleration_forces`), each at most 5 strided
/// node loops, the three sweeps of its chunk and the serial reduced solve (2 trips per
/// separator) plus the reductions (6 trips each); the step's other loops are 14 strided loops
/// and about 300 fixed trips at 64 invocations (reductions, the arc combine over the 64
/// chunks, the fit), counted from the kernel's code, plus at more invocations the arc
/// combine's longer loop and the sums' folds (`reduce_sums`: 36 sums a step, once per block of
/// 64); with a margin of 25 %; then the tail the kernel allows after its loop-limit check
/// (`trips_left`: [`STEP_TAIL_TRIPS`], 4 strided loops, two passes over a history of
/// `hist_cap` entries). For the prescribed drive (no falling mass's clock).
pub fn worst_step_trips(n_rows: usize, hist_cap: u32, wg: u32) -> u32 {
    let (nc, b) = partition(n_rows);
    worst_step_trips_for(n_rows, nc, b, hist_cap, wg, TripTerms::default())
}

/// The terms of a run that add loop trips to its steps ([`worst_step_trips_for`]).
#[derive(Debug, Clone, Copy, Default)]
pub struct TripTerms {
    /// The lift-off fit is in a falling mass's clock.
    pub clock: bool,
    /// Bending stiffness.
    pub bending: bool,
    /// Pulley friction.
    pub friction: bool,
}

/// [`worst_step_trips`] for a solve partitioned into `nc` chunks of `b` rows, with the trips of
/// `terms`: with `clock` the tail adds [`CLOCK_FIT_TRIPS`] and [`CLOCK_TRIPS`] per history entry
/// of an invocation (the kernel's `trips_left`); with `bending` the step's start adds one
/// strided loop and a reduction (`stiffening_max`); with `friction` the position stage is
/// bounded for one solve (the kernel takes a further one only where the dispatch has room for
/// a whole worst-case step, and otherwise puts the step back for the next dispatch:
/// `position_stage_friction`), with its strided check and its locked stretches (`lock_islands`:
/// a strided loop, a reduction and a serial pass of at most `2 n + 1` trips); each of the three
/// forces holds its stuck nodes (three strided loops, one of them with `exp_f64` and `ln_f64`
/// per segment, at most 30 trips each; a reduction; and the serial pass that marks the stuck
/// stretches, at most `2 n` trips), the friction's power is a strided loop and a sum, and the
/// pressure fit takes `expm1_f64` (11 trips) per arc node.
pub fn worst_step_trips_for(
    n_rows: usize,
    nc: u32,
    b: u32,
    hist_cap: u32,
    wg: u32,
    terms: TripTerms,
) -> u32 {
    let wg = wg as u64;
    let l = (n_rows as u64).div_ceil(wg);
    // The reductions' trees: 20 trips a pass at 64 invocations, 4 more per doubling.
    let trees = 20 + 4 * (wg.ilog2() as u64 - 6);
    let per_pass = 5 * l + 3 * b as u64 + 2 * nc as u64 + trees;
    let blocks = wg / 64 - 1;
    let mut bound = (40 + 6 + 6) * per_pass + 14 * l + 336 + (wg - 64) + blocks * (36 + 8);
    if terms.bending {
        bound += l + trees;
    }
    if terms.friction {
        let n = n_rows as u64;
        // One solve, with its check and its locked stretches.
        bound += 2 * l + 2 * trees + 2 * n + 1 + l + trees;
        bound += 3 * (2 * n + 32 * l + trees) + l + trees + 2 * l + 12 * l;
    }
    let mut tail = STEP_TAIL_TRIPS as u64
        + TAIL_FOLD_TRIPS as u64 * blocks
        + 4 * l
        + 2 * (hist_cap as u64 / wg);
    if terms.clock {
        tail += CLOCK_FIT_TRIPS as u64 + CLOCK_TRIPS as u64 * (hist_cap as u64 / wg + 1);
    }
    (bound + bound / 4 + tail).min(u32::MAX as u64) as u32
}

/// Fixed loop trips of a step after its loop-limit check at 64 invocations (`STEP_TAIL_TRIPS`
/// in the kernel).
pub const STEP_TAIL_TRIPS: u32 = 240;
/// The trips the tail's sums add per further block of 64 invocations (`TAIL_FOLD_TRIPS`).
pub const TAIL_FOLD_TRIPS: u32 = 24;
/// The trips of one falling-mass clock (`pulled_clock` through `exp_f64`'s 11-trip power loop)
/// at one history entry of the lift-off fit (`CLOCK_TRIPS` in the kernel).
pub const CLOCK_TRIPS: u32 = 11;
/// The fixed trips the clock adds to the lift-off fit: `fit_clock(tx)`, the 4 Newton steps of
/// `pulled_clock_inverse` (each 1 + 2 x 11) and `pulled_clock_rate`, 114, with 14 to spare
/// (`CLOCK_FIT_TRIPS` in the kernel).
pub const CLOCK_FIT_TRIPS: u32 = 128;

/// Per-run constants. Mirrors `struct StepParams` in kernels/step.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct StepParams {
    /// Pulled end at rest (units of `L`).
    pub x_end0: [f64; 2],
    /// Segment length.
    pub ds: f64,
    /// Pulley radius `pi2`.
    pub radius: f64,
    /// Gravity `pi3`.
    pub gravity: f64,
    /// CFL number.
    pub cfl: f64,
    /// End time.
    pub t_end: f64,
    /// Tension bound used before the first step.
    pub tension_bound: f64,
    /// Angle between two arc nodes, `2 asin(ds / 2R)`.
    pub dtheta: f64,
    /// Energy at rest ([`crate::summary::record::rest_energy`]).
    pub e0: f64,
    /// First node of the run in the ensemble buffers.
    pub offset: u32,
    /// Nodes of the run.
    pub n_nodes: u32,
    /// Chunks of the partitioned solve.
    pub n_chunks: u32,
    /// Rows per chunk (interior rows plus its separator).
    pub chunk_rows: u32,
    /// Segments of the free side (`segments_per_length`).
    pub n_free: u32,
    /// Nodes of the tip region of the reversal.
    pub tip_nodes: u32,
    /// Nodes left out at each end of the contact arc.
    pub arc_skip: u32,
    /// 1 with gravity.
    pub with_gravity: u32,
    /// First sample of the run in the trace buffer.
    pub sample_offset: u32,
    /// Steps per dispatch.
    pub steps_per_dispatch: u32,
    /// Loop trips a dispatch may take per invocation ([`SOFTWARE_TRIP_BUDGET`] on a software
    /// adapter, `u32::MAX` elsewhere).
    pub trip_budget: u32,
    /// Loop trips of a worst-case step ([`worst_step_trips`]), at most `trip_budget`.
    pub worst_trips: u32,
    /// First entry of the run in the history buffer.
    pub hist_offset: u32,
    /// Entries of the run's history buffer (at least 2: a step writes at most two).
    pub hist_cap: u32,
    /// 1: write a [`StepSample`] per step (the node-by-node tests); 0: none.
    pub trace: u32,
    /// The events asked for and the stop ([`events`] bits).
    pub events: u32,
    /// Time between two scalar series samples.
    pub interval: f64,
    /// Time between two shape snapshots.
    pub shape_interval: f64,
    /// The series asked for: bit `k` for `Series::ALL[k]` ([`crate::scene::Output::mask`]).
    pub series: u32,
    /// First word of the run in the series buffer.
    pub series_offset: u32,
    /// Words of the run's series buffer.
    pub series_cap: u32,
    /// Most words one step writes ([`series_step_words`]).
    pub series_step_words: u32,
    /// The fixed step `numerics.dt` (units of `sqrt(L/a)`), or 0: the CFL rule.
    pub dt_fixed: f64,
    /// The step's scheme ([`scheme`]).
    pub scheme: u32,
    /// Padding to the WGSL struct's 16-byte alignment.
    pub _pad_scheme: u32,
    /// `pi1 = rho L / M` of a falling mass at the pulled end (`drive.mass_ratio`); 0: the end
    /// is prescribed.
    pub mass_ratio: f64,
    /// With a falling mass, the rate `k` of its one-body motion, the clock of the lift-off fit
    /// ([`crate::exact::FallingMass::clock_rate`]); unused otherwise.
    pub lo_clock: f64,
    /// Bending stiffness `B / (rho a L^3)` (`chain.bending`); 0: the ideal string.
    pub bending: f64,
    /// Coulomb friction coefficient of the pulley `mu` (`contact.friction`); 0: frictionless.
    pub friction: f64,
    /// The floor under the work the energy balance is relative to (units of `rho a L^2`;
    /// [`crate::summary::record::ENERGY_FLOOR_RTOL`], 0 without friction).
    pub energy_floor: f64,
    /// Padding to the WGSL struct's 16-byte alignment.
    pub _pad_friction: f64,
}
const _: () = assert!(std::mem::size_of::<StepParams>() == 240);

impl StepParams {
    /// Sets `worst_trips` from the run's rows, partition and history at `wg` invocations
    /// ([`worst_step_trips_for`]), at most `trip_budget`.
    pub fn bound_trips(&mut self, wg: u32) {
        self.worst_trips = worst_step_trips_for(
            self.n_nodes as usize - 1,
            self.n_chunks,
            self.chunk_rows,
            self.hist_cap,
            wg,
            TripTerms {
                clock: self.mass_ratio > 0.0,
                bending: self.bending > 0.0,
                friction: self.friction > 0.0,
            },
        )
        .min(self.trip_budget);
    }
}

/// `StepParams::scheme` (the kernel's `SCHEME_*`).
pub mod scheme {
    /// RATTLE with SHAKE (`Stepper::position_stage`, `Stepper::velocity_stage`).
    pub const SHAKE: u32 = 0;
    /// Fast projection (`Stepper::fast_projection`).
    pub const FAST_PROJECTION: u32 = 1;
}

/// Per-run state the kernel keeps between dispatches. Mirrors `struct RunState`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RunState {
    /// Time reached.
    pub t: f64,
    /// Last step.
    pub h_prev: f64,
    /// Largest tension of the last velocity stage.
    pub tension_max_vel: f64,
    /// Residual at a failure.
    pub fail_residual: f64,
    /// A [`code`].
    pub status: u32,
    /// 1 once a velocity stage has run.
    pub have_force_vel: u32,
    /// Steps taken.
    pub steps: u32,
    /// Lift-off watch: 0 watching, 1 lifted, 2 gave up (no arc).
    pub lo_state: u32,
    /// Steps taken by the last dispatch (trace samples written).
    pub samples_written: u32,
    /// Entries in the run's history buffer (the host empties it).
    pub hist_len: u32,
    /// 1 once the host has read (and emptied) part of the history while the run went on:
    /// the device then leaves the lift-off fit to the host.
    pub drained: u32,
    /// Words in the run's series buffer (the host empties it).
    pub series_len: u32,
}
const _: () = assert!(std::mem::size_of::<RunState>() == 64);

/// The run's bookkeeping on the device, twin of the per-step part of [`RunRecord`]. Mirrors
/// `struct Book`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Book {
    /// Smallest step (infinite before the first).
    pub dt_min: f64,
    /// Largest step.
    pub dt_max: f64,
    /// Largest relative length residual.
    pub max_res: f64,
    /// Smallest tension (infinite before the first step).
    pub t_min: f64,
    /// Largest tension up to a compression (minus infinity before the first step).
    pub t_max: f64,
    /// Work done by the pull (trapezoidal).
    pub work_in: f64,
    /// Time of the last power booked.
    pub p_last_t: f64,
    /// Last power booked.
    pub p_last: f64,
    /// Last energy balance checked (with `have_balance`).
    pub balance: f64,
    /// Time of the event that ended the run (compression or energy gain).
    pub event_time: f64,
    /// Its value: the minimum tension, or the gain.
    pub event_value: f64,
    /// Time `P_C` first went negative (with `lo_found` > 0).
    pub lo_tx: f64,
    /// Lift-off time (with `lo_found` = 2).
    pub lo_t: f64,
    /// Hanging length at lift-off.
    pub lo_s_c: f64,
    /// Start of the fit window.
    pub lo_window0: f64,
    /// End of the fit window.
    pub lo_window1: f64,
    /// `d P_C / dt` at the root.
    pub lo_dp_dt: f64,
    /// Newton iterations of all steps.
    pub newton_total: u32,
    /// Largest Newton iteration count of one step.
    pub newton_max: u32,
    /// 1 once a power was booked.
    pub have_power: u32,
    /// 1 once an energy balance was checked.
    pub have_balance: u32,
    /// The lift-off on the device: 0 not measured there, 1 `P_C` crossed zero without a root,
    /// 2 a root.
    pub lo_found: u32,
    /// Padding.
    pub _pad: u32,
    /// Time of the next scalar series sample.
    pub next_sample: f64,
    /// Time of the next shape snapshot.
    pub next_shape: f64,
    /// Collapse profiles taken.
    pub next_collapse: u32,
    /// Padding.
    pub _pad2: u32,
    /// Snap watch: time of the first curvature sample.
    pub sw_t_first: f64,
    /// Time of the window-end sample.
    pub sw_t_end: f64,
    /// `sum w kappa^6` there (`Kbar_6^5`: compared as `Kbar_6` is, monotone).
    pub sw_sum6_end: f64,
    /// Sign of the tip's turning once the peak is in the tip region.
    pub sw_tip_sign: f64,
    /// The run may not end at its events before this time (the host sets it).
    pub sw_not_before: f64,
    /// Curvature samples seen.
    pub sw_n: u32,
    /// Index of the window-end sample.
    pub sw_i_end: u32,
    /// [`watch`] bits.
    pub sw_flags: u32,
    /// Padding.
    pub _pad3: u32,
    /// Time of the first compression booked after lift-off (the run went on; negative: none).
    pub cmp_t: f64,
    /// The minimum tension then.
    pub cmp_min: f64,
    /// Length of the open tension window ([`crate::cpu::step::TENSION_WINDOW`]).
    pub w_dur: f64,
    /// With a fixed step: the largest `c dt / ds` so far ([`RunRecord::fixed_step_cfl`]).
    pub fc_max: f64,
    /// Its time (-1: none yet).
    pub fc_max_t: f64,
    /// When `c dt / ds` first passed [`crate::scene::CFL_STABLE_MAX`] (-1: it has not).
    pub fc_over: f64,
    /// The previous scalar series sample's time (-1: none yet), for `drive_accel`.
    pub drive_t: f64,
    /// The pulled end's downward speed then.
    pub drive_v: f64,
    /// Bytes read and written by the node and row planes in each phase ([`traffic`]), summed
    /// over the steps; zero unless the pipeline counts them
    /// ([`crate::gpu::GpuContext::set_traffic_counting`]).
    pub traffic: [f64; 2 * traffic::PHASES.len()],
    /// Work done by the pulley's friction on the chain (trapezoidal; never positive).
    pub fric_work: f64,
    /// The friction's power at `p_last_t`.
    pub fric_last: f64,
}
const _: () = assert!(std::mem::size_of::<Book>() == 512);

/// The phases of a step that the traffic count (`COUNT_TRAFFIC` in kernels/step.wgsl) books
/// bytes to: `Book::traffic[2 k]` is read and `[2 k + 1]` written in phase `PHASES[k]`.
pub mod traffic {
    /// The kernel's `PH_*` constants in order, with what each covers.
    pub const PHASES: [(&str, &str); 12] = [
        ("STEP_SIZE", "step size (rotation rate)"),
        ("WARM_START", "free update and warm start"),
        ("SHAKE_MAP", "SHAKE map (per Newton iterate)"),
        (
            "NEWTON_PASS",
            "active set, residuals, directions (per iterate)",
        ),
        ("ASSEMBLY", "the rows' node reads (assembled in the solve)"),
        ("SOLVE", "partitioned solve: factors, spikes, solution"),
        ("MULT", "multiplier update, position forces"),
        (
            "VELOCITY",
            "velocity stage (v_tilde, rhs, velocities, releases)",
        ),
        ("FORCES", "forces at t_n, tension window"),
        ("ACCEL", "acceleration forces (rhs, releases, f_next)"),
        (
            "OBSERVE",
            "observation (energy, arc, P_C, curvature, series)",
        ),
        ("SHIFT", "shift to the new state"),
    ];
}

impl Book {
    /// The lift-off the device measured: `Some((first negative time, result))`, or `None`
    /// where the host measures it from the history.
    pub fn lift_off(&self) -> Option<(f64, Option<LiftOff>)> {
        (self.lo_found != 0).then(|| {
            (
                self.lo_tx,
                (self.lo_found == 2).then_some(LiftOff {
                    t_lo: self.lo_t,
                    s_c_lo: self.lo_s_c,
                    window: (self.lo_window0, self.lo_window1),
                    dp_dt: self.lo_dp_dt,
                }),
            )
        })
    }
}

impl Book {
    /// The bookkeeping of a run before its first step.
    pub fn new() -> Self {
        Book {
            dt_min: f64::INFINITY,
            t_min: f64::INFINITY,
            t_max: f64::NEG_INFINITY,
            sw_not_before: f64::NEG_INFINITY,
            cmp_t: -1.0,
            fc_max_t: -1.0,
            fc_over: -1.0,
            drive_t: -1.0,
            ..Book::zeroed()
        }
    }
}

impl Default for Book {
    fn default() -> Self {
        Self::new()
    }
}

/// One entry of a run's history. Mirrors `struct HistRecord`; `kind` is one of
/// [`HIST_LO`], [`HIST_LO_NONE`], [`HIST_SNAP`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct HistRecord {
    /// Time of the observation.
    pub t: f64,
    /// `P_C`, or `sum w kappa^6`.
    pub v0: f64,
    /// `s_C`, or `sum w kappa^8`.
    pub v1: f64,
    /// `sum w kappa^6 sbar`.
    pub v2: f64,
    /// Largest turning angle.
    pub v3: f64,
    /// Straight tip length.
    pub v4: f64,
    /// Tip turning.
    pub v5: f64,
    /// Node of the largest turning angle.
    pub i_peak: u32,
    /// What the entry holds.
    pub kind: u32,
}
const _: () = assert!(std::mem::size_of::<HistRecord>() == 64);
/// Words of a scalar series record (tag, t, 9 values).
pub const SER_SCALAR_WORDS: u32 = 11;
/// Series record tags (the low 4 bits of the tag word).
pub const SER_SCALAR: u32 = 1;
/// A shape snapshot.
pub const SER_SHAPE: u32 = 2;
/// A collapse profile.
pub const SER_COLLAPSE: u32 = 3;

/// The lift-off watch's sample: `v0` = `P_C`, `v1` = `s_C`.
pub const HIST_LO: u32 = 1;
/// The lift-off watch found no arc to fit (it ends).
pub const HIST_LO_NONE: u32 = 2;
/// The snapping sample: the curvature sums.
pub const HIST_SNAP: u32 = 3;

/// One node's state and scratch, as the host builds and reads it: the kernel keeps the same
/// fields in planes ([`plane`]; [`to_planes`], [`from_planes`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuNode {
    /// Position, velocity, new position, free update, old and new tangent, old and new
    /// normal, multipliers, position-stage force and the one before, velocity-stage force,
    /// the forces the steps applied at t_n, new velocity, `(cos, sin)(j dtheta)` for the arc
    /// fit, the constraint forces of the state at t_n and of the state the step reached.
    pub vec: [[f64; 2]; 17],
    /// Turning angle (scratch), `h f_work.y` summed over the open tension window.
    pub scal: [f64; 2],
    /// Contact, active, new contact, slip (with friction: `Slip` of src/cpu/step.rs as the
    /// kernel's `SLIP_*`).
    pub flags: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuNode>() == 304);

/// The kernel's planes (structure of arrays, kernels/step.wgsl): component `c` of node field
/// `f` ([`field`]) of batch node `k` at `nodes[(2 f + c) stride + k]`, scalar `q` at
/// `nodes[q stride + k]`, flag `q` at `node_flags[q stride + k]`; the row planes hold each
/// 2x2 block as four planes. `stride`: the batch's node count.
pub mod plane {
    /// f64 planes of the nodes: 17 vector fields and 2 scalars.
    pub const NODE_PLANES: usize = 36;
    /// The turning angle's plane.
    pub const THETA_ABS: usize = 34;
    /// The tension window's sum's plane.
    pub const W_ACC: usize = 35;
    /// u32 planes: contact, active, new contact, slip (friction).
    pub const FLAG_PLANES: usize = 4;
    /// f64 planes of the block rows: the factors f, g and the spikes' F, G (four each), d,
    /// rhs and the spikes' D (two each).
    pub const ROW_PLANES: usize = 22;
    /// Device bytes per node of the node planes, the largest of the three plane buffers (the
    /// binding limit bounds it).
    pub const NODE_PLANE_BYTES: usize = 8 * NODE_PLANES;
    /// Device bytes per node of the three plane buffers.
    pub const BYTES_PER_NODE: usize = 8 * NODE_PLANES + 4 * FLAG_PLANES + 8 * ROW_PLANES;
}

/// `nodes` laid out as the kernel's node and flag planes.
pub fn to_planes(nodes: &[GpuNode]) -> (Vec<f64>, Vec<u32>) {
    let m = nodes.len();
    let mut planes = vec![0.0; plane::NODE_PLANES * m];
    let mut flags = vec![0u32; plane::FLAG_PLANES * m];
    for (k, nd) in nodes.iter().enumerate() {
        for (f, v) in nd.vec.iter().enumerate() {
            planes[2 * f * m + k] = v[0];
            planes[(2 * f + 1) * m + k] = v[1];
        }
        planes[plane::THETA_ABS * m + k] = nd.scal[0];
        planes[plane::W_ACC * m + k] = nd.scal[1];
        for q in 0..plane::FLAG_PLANES {
            flags[q * m + k] = nd.flags[q];
        }
    }
    (planes, flags)
}

/// The nodes of the kernel's planes (the inverse of [`to_planes`]).
pub fn from_planes(planes: &[f64], flags: &[u32]) -> Vec<GpuNode> {
    let m = flags.len() / plane::FLAG_PLANES;
    assert_eq!(planes.len(), plane::NODE_PLANES * m, "node and flag planes");
    (0..m)
        .map(|k| {
            let mut nd = GpuNode::zeroed();
            for (f, v) in nd.vec.iter_mut().enumerate() {
                *v = [planes[2 * f * m + k], planes[(2 * f + 1) * m + k]];
            }
            nd.scal = [
                planes[plane::THETA_ABS * m + k],
                planes[plane::W_ACC * m + k],
            ];
            for q in 0..plane::FLAG_PLANES {
                nd.flags[q] = flags[q * m + k];
            }
            nd
        })
        .collect()
}

/// Indices into [`GpuNode::vec`], the kernel's `N_*` field numbers.
pub mod field {
    /// Position.
    pub const X: usize = 0;
    /// Velocity.
    pub const V: usize = 1;
    /// Old tangent.
    pub const E_OLD: usize = 4;
    /// The position stage's forces.
    pub const F_POS: usize = 9;
    /// The position stage's forces of the step before.
    pub const F_POS_PREV: usize = 10;
    /// The forces the steps applied at t_n, `(mu, lambda)` ([`crate::cpu::step::Stepper::force_work`]).
    pub const F_WORK: usize = 12;
    /// `(cos, sin)(j dtheta)`.
    pub const ROT: usize = 14;
    /// The constraint forces of the current state ([`crate::cpu::step::Stepper::forces_now`]).
    pub const F_OBS: usize = 15;
}

/// What one step observed. Mirrors `struct StepSample`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct StepSample {
    /// Time of the observation (start of the step).
    pub t: f64,
    /// Step size.
    pub h: f64,
    /// Pressure at C (valid with [`SAMPLE_PC_VALID`]).
    pub p_c: f64,
    /// Hanging length.
    pub s_c: f64,
    /// Smallest mean tension of the tension window that closed here ([`SAMPLE_WINDOW`]).
    pub t_min: f64,
    /// Largest mean tension of that window.
    pub t_max: f64,
    /// Kinetic plus gravitational energy of the dynamic nodes.
    pub energy: f64,
    /// Power of the pull.
    pub power: f64,
    /// Power of the pulley's friction on the chain (0 without friction).
    pub fric_power: f64,
    /// Largest relative length residual.
    pub length_residual: f64,
    /// `sum w kappa^6`.
    pub sum6: f64,
    /// `sum w kappa^8`.
    pub sum8: f64,
    /// `sum w kappa^6 sbar`.
    pub sum_s: f64,
    /// Largest turning angle.
    pub theta_max: f64,
    /// Straight tip length.
    pub l_straight: f64,
    /// Tip turning.
    pub tip_turn: f64,
    /// Residual of a failed step.
    pub fail_residual: f64,
    /// Newton iterations.
    pub newton_iters: u32,
    /// Node of the largest turning angle.
    pub i_peak: u32,
    /// [`SAMPLE_PC_VALID`], [`SAMPLE_CURVATURE`].
    pub flags: u32,
    /// A [`code`] of a failed step, 0 otherwise.
    pub error: u32,
}
const _: () = assert!(std::mem::size_of::<StepSample>() == 152);
/// `p_c` holds a fitted pressure.
pub const SAMPLE_PC_VALID: u32 = 1;
/// The curvature fields were measured.
pub const SAMPLE_CURVATURE: u32 = 2;
/// `StepSample::flags`: a tension window closed (`t_min`, `t_max` are its range).
pub const SAMPLE_WINDOW: u32 = 4;

/// Chunks and rows per chunk of the partitioned solve of `n_rows` rows: about `sqrt(n)`
/// chunks (the serial reduced solve and each chunk's elimination then take about as long),
/// at most one per invocation, each chunk with at least one interior row.
pub fn partition(n_rows: usize) -> (u32, u32) {
    partition_into(n_rows, (n_rows as f64).sqrt() as usize)
}

/// [`partition`] into at most `chunks` chunks (1 to [`MAX_CHUNKS`]; fewer where a chunk
/// would have no interior row): the override `atwood bench --gpu --chunks` sweeps
/// ([`crate::gpu::GpuContext::set_chunks`]).
pub fn partition_into(n_rows: usize, chunks: usize) -> (u32, u32) {
    let mut nc = chunks.clamp(1, MAX_CHUNKS);
    loop {
        let b = (n_rows + 1).div_ceil(nc);
        if nc == 1 || (b >= 2 && (nc - 1) * b < n_rows) {
            return (nc as u32, b as u32);
        }
        nc -= 1;
    }
}

/// The initial device state of one run.
pub struct RunSetup {
    /// Per-run constants (offsets filled in by the batch).
    pub params: StepParams,
    /// Nodes at rest.
    pub nodes: Vec<GpuNode>,
    /// The chain they were built from.
    pub chain: InitialChain,
}

/// Builds the device state of `scene` at rest, as [`crate::cpu::step::Stepper::new`] does;
/// `trip_budget` is the adapter's loop budget per dispatch ([`SOFTWARE_TRIP_BUDGET`] or
/// `u32::MAX`). Offsets are 0, the history holds [`MIN_HIST_CAP`] entries, no trace.
pub fn setup(
    scene: &Scene,
    rule: LiftOffRule,
    steps_per_dispatch: u32,
    trip_budget: u32,
) -> RunSetup {
    let chain = initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .expect("Scene::validate keeps ds below the pulley diameter");
    let (x, ds, radius) = (&chain.x, chain.ds, scene.pi2);
    let n_nodes = x.len();
    let n = n_nodes - 1;
    let dtheta = 2.0 * (ds / (2.0 * radius)).asin();
    // The constraint forces at rest, as the CPU path starts with them.
    let at_rest = crate::cpu::step::Stepper::for_scene(scene, &chain);
    let mut nodes = vec![GpuNode::zeroed(); n_nodes];
    for (j, nd) in nodes.iter_mut().enumerate() {
        nd.vec[field::X] = [x[j].x, x[j].y];
        if j < n {
            let f = at_rest.force_obs[j];
            nd.vec[field::F_OBS] = [f.x, f.y];
        }
        let a = j as f64 * dtheta;
        nd.vec[field::ROT] = [a.cos(), a.sin()];
        if j < n {
            let d: Vec2 = x[j + 1] - x[j];
            let e = d / d.norm();
            nd.vec[field::E_OLD] = [e.x, e.y];
            nd.flags[0] = starts_on_disk(x[j], radius, ds) as u32;
            // With friction a contact starts stuck, and the warm start from the forces at rest.
            if scene.friction > 0.0 {
                nd.flags[3] = at_rest.slip(j) as u32;
                let f = at_rest.force_pos[j];
                nd.vec[field::F_POS] = [f.x, f.y];
                let f = at_rest.force_pos_prev[j];
                nd.vec[field::F_POS_PREV] = [f.x, f.y];
            }
        }
    }
    let (n_chunks, chunk_rows) = partition(n);
    let mut params = StepParams {
        x_end0: [x[n].x, x[n].y],
        ds,
        radius,
        gravity: scene.pi3,
        cfl: scene.cfl,
        t_end: scene.t_end,
        tension_bound: (1.0 + scene.pi3) * n as f64 * ds,
        dtheta,
        e0: rest_energy(&chain, scene.pi3, scene.bending),
        offset: 0,
        n_nodes: n_nodes as u32,
        n_chunks,
        chunk_rows,
        n_free: scene.segments_per_length,
        tip_nodes: ((TIP_LENGTH / ds).round() as u32).max(2),
        arc_skip: rule.arc_end_skip as u32,
        with_gravity: (scene.pi3 > 0.0) as u32,
        sample_offset: 0,
        steps_per_dispatch,
        trip_budget,
        // Set below, from the fields above (`bound_trips`).
        worst_trips: 0,
        hist_offset: 0,
        hist_cap: MIN_HIST_CAP,
        trace: 0,
        events: (scene.events.lift_off as u32 * events::LIFT_OFF)
            | (scene.events.snap as u32 * events::SNAP)
            | ((scene.stop == Stop::Events) as u32 * events::STOP),
        interval: scene.output.interval,
        shape_interval: scene.output.shape_interval,
        series: scene.output.mask() as u32,
        series_offset: 0,
        series_cap: 0,
        series_step_words: series_step_words(&scene.output, n_nodes, scene.segments_per_length),
        dt_fixed: scene.dt.unwrap_or(0.0),
        scheme: match scene.scheme {
            Scheme::Shake => scheme::SHAKE,
            Scheme::FastProjection => scheme::FAST_PROJECTION,
        },
        _pad_scheme: 0,
        mass_ratio: scene.mass_ratio,
        lo_clock: falling_mass(scene, chain.pulled_length).map_or(0.0, |f| f.clock_rate()),
        bending: scene.bending,
        friction: scene.friction,
        energy_floor: energy_floor(scene, &chain),
        _pad_friction: 0.0,
    };
    params.bound_trips(WORKGROUP_SIZE);
    RunSetup {
        params,
        nodes,
        chain,
    }
}

/// The most f64 words of series one step of a run with `n_nodes` nodes writes (see the
/// records in kernels/step.wgsl): a shape snapshot, a collapse profile and a scalar sample.
pub fn series_step_words(output: &Output, n_nodes: usize, n_free: u32) -> u32 {
    let mut w = 0;
    if output.wants(Series::Shape) {
        w += 2 + 2 * n_nodes as u32;
    }
    if output.wants(Series::Collapse) {
        w += 4 + n_free.min(n_nodes as u32 - 2);
    }
    if scalar_series().any(|s| output.wants(s)) {
        w += SER_SCALAR_WORDS;
    }
    w
}

/// Words of a run's series buffer: room for 8 steps' worst case, and at least 8192 words,
/// none without series.
pub fn series_cap(step_words: u32) -> u32 {
    if step_words == 0 {
        0
    } else {
        (8 * step_words).max(8192)
    }
}

/// Device bytes one run takes with `n_nodes` nodes and a history of `hist_cap` entries.
pub fn bytes_per_run(n_nodes: usize, hist_cap: u32) -> u64 {
    (n_nodes * plane::BYTES_PER_NODE) as u64
        + hist_cap as u64 * std::mem::size_of::<HistRecord>() as u64
        + (std::mem::size_of::<StepParams>()
            + std::mem::size_of::<RunState>()
            + std::mem::size_of::<Book>()) as u64
}

/// The CPU path's error for a failure `code` with residual `fail_residual`.
fn step_error(code: u32, fail_residual: f64) -> StepError {
    match code {
        code::NEWTON_STALLED => StepError::NewtonStalled {
            residual: fail_residual,
        },
        // The kernel does not report which block row was singular.
        code::SINGULAR => StepError::Singular(SingularBlock { row: 0 }),
        code::LOOP_LIMIT => StepError::DeviceLimit,
        _ => StepError::NonFinite,
    }
}

/// A run being stepped on the device: its record, fed with its history as it is read back,
/// and its series.
struct Live {
    rec: Option<RunRecord>,
    series: Option<Recorded>,
    ds: f64,
    n_nodes: usize,
    n_free: usize,
}

/// Appends the series records `words` (kernels/step.wgsl, `record_series`) of a run with
/// `n_nodes` nodes, `n_free` segments on the free side and segments of `ds` to `rec`, as the
/// CPU path's `SeriesRecorder` would have recorded them.
pub fn parse_series(words: &[f64], n_nodes: usize, n_free: usize, ds: f64, rec: &mut Recorded) {
    let mut i = 0;
    while i < words.len() {
        let tag = words[i] as u32;
        let t = words[i + 1];
        match tag & 15 {
            SER_SCALAR => {
                let v = &words[i + 2..i + SER_SCALAR_WORDS as usize];
                let c = Sample::from_sums([v[0], 0.0, v[1]], 0.0, 0, 0.0, 0.0);
                let arch = |x: f64| if tag >> 4 & 1 != 0 { x } else { f64::NAN };
                rec.t.push(t);
                for (series, values) in rec.scalars.iter_mut() {
                    values.push(match series {
                        Series::Kbar => c.k6,
                        Series::SMean => c.s_mean,
                        Series::VHang => v[2],
                        Series::VFreeEnd => v[3],
                        Series::DeltaS => arch(v[4]),
                        Series::ThetaStar => arch(v[5]),
                        Series::DeltaL => arch(v[6]),
                        Series::TensionMax => v[7],
                        Series::DriveAccel => {
                            if tag >> 5 & 1 != 0 {
                                v[8]
                            } else {
                                f64::NAN
                            }
                        }
                        Series::Shape | Series::Collapse => unreachable!("not scalar series"),
                    });
                }
                i += SER_SCALAR_WORDS as usize;
            }
            SER_SHAPE => {
                rec.shape_t.push(t);
                rec.shape_x.push(words[i + 2..i + 2 + 2 * n_nodes].to_vec());
                i += 2 + 2 * n_nodes;
            }
            _ => {
                // SER_COLLAPSE: then the angles of the free side's nodes.
                let ns = n_free.min(n_nodes - 2);
                let c = Sample::from_sums([words[i + 2], 0.0, words[i + 3]], 0.0, 0, 0.0, 0.0);
                let theta = &words[i + 4..i + 4 + ns];
                rec.collapse.push(CollapseProfile::new(t, &c, theta, ds));
                i += 4 + ns;
            }
        }
    }
}

impl Live {
    /// Feeds history entries to the record, as the CPU loop feeds its observations.
    fn feed(&mut self, hist: &[HistRecord]) {
        let rec = self.rec.as_mut().expect("live run");
        for e in hist {
            match e.kind {
                HIST_LO => rec.lo.observe_sample(e.t, Some(e.v0), e.v1),
                HIST_LO_NONE => rec.lo.observe_sample(e.t, None, e.v1),
                _ => rec.snap.record(
                    e.t,
                    Sample::from_sums([e.v0, e.v1, e.v2], e.v3, e.i_peak as usize, e.v4, e.v5),
                ),
            }
        }
    }

    /// The summary, from the device's bookkeeping once the whole history is fed.
    fn finish(&mut self, st: &RunState, b: &Book, wall_s: f64) -> RunSummary {
        let mut rec = self.rec.take().expect("live run");
        if let Some((tx, result)) = b.lift_off() {
            rec.lo.set_measured(tx, result);
        }
        rec.set_totals(&Totals {
            steps: st.steps as u64,
            dt_min: b.dt_min,
            dt_max: b.dt_max,
            newton_iters_max: b.newton_max as usize,
            newton_iters_total: b.newton_total as u64,
            max_length_residual: b.max_res,
            min_tension: b.t_min,
            max_tension: b.t_max,
            energy_balance: (b.have_balance != 0).then_some(b.balance),
            work: (b.work_in, b.fric_work),
            booked_compression: (b.cmp_t >= 0.0).then_some((b.cmp_t, b.cmp_min)),
            fixed_cfl_max: (b.fc_max_t >= 0.0).then_some((b.fc_max, b.fc_max_t)),
            fixed_cfl_over: (b.fc_over >= 0.0).then_some(b.fc_over),
        });
        match st.status {
            // At its events: the reason was set when the host let it end.
            code::REACHED_T_END | code::STOPPED_AT_EVENTS => {}
            code::STOPPED_COMPRESSED => rec.compressed(b.event_time, b.event_value),
            code::STOPPED_ENERGY_GAIN => rec.energy_gained(b.event_time, b.event_value),
            c => rec.step_failed(st.t, step_error(c, st.fail_residual)),
        }
        rec.finish(st.t, wall_s)
    }
}

impl GpuContext {
    /// The loop budget of one dispatch on this adapter (see [`SOFTWARE_TRIP_BUDGET`]).
    pub fn trip_budget(&self) -> u32 {
        if self.counts_trips() {
            SOFTWARE_TRIP_BUDGET
        } else {
            u32::MAX
        }
    }

    /// Runs `scenes` on the device, in batches sized from the adapter's limits; `on_done` gets
    /// each run's index and summary as it finishes. `wall_s` of a run is the wall time of its
    /// batch up to its end (the runs of a batch share the device).
    pub fn run_scenes(
        &self,
        scenes: &[Scene],
        steps_per_dispatch: u32,
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &dyn Fn() -> bool,
    ) -> Result<FitCounts, GpuError> {
        self.run_scenes_with(
            scenes,
            steps_per_dispatch,
            default_hist_cap(scenes),
            StepVariant::default(),
            on_done,
            stop,
        )
    }

    /// [`GpuContext::run_scenes`] with `hist_cap` history entries per run (at least 2), on
    /// pipelines with at least the parts of `at_least` (the tests and the economy benchmark
    /// compare specialised pipelines with the general one). Runs are batched by the
    /// [`StepVariant`] they need, so that a batch compiles in only what its runs ask for.
    pub fn run_scenes_with(
        &self,
        scenes: &[Scene],
        steps_per_dispatch: u32,
        hist_cap: u32,
        at_least: StepVariant,
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &dyn Fn() -> bool,
    ) -> Result<FitCounts, GpuError> {
        self.check_scenes(scenes, hist_cap)?;
        let variant_of = |sc: &Scene| at_least.union(StepVariant::of_scene(sc));
        let mut order: Vec<usize> = (0..scenes.len()).collect();
        order.sort_by_key(|&i| variant_of(&scenes[i]));
        let mut counts = FitCounts::default();
        let mut at = 0;
        while at < order.len() {
            let v = variant_of(&scenes[order[at]]);
            let n = order[at..]
                .iter()
                .take_while(|&&i| variant_of(&scenes[i]) == v)
                .count();
            let group = &order[at..at + n];
            let batching = Batching {
                steps_per_dispatch,
                dispatches_per_read: self.dispatches_per_read(),
                hist_cap: hist_cap.max(2),
                variant: v,
                wg: WORKGROUP_SIZE,
            };
            let c = self.run_group(scenes, group, batching, on_done, stop)?;
            counts.device += c.device;
            counts.host += c.host;
            at += n;
            if stop() {
                break;
            }
        }
        Ok(counts)
    }

    /// Whether the device runs every one of `scenes` with `hist_cap` history entries: one
    /// run's nodes, history and series must each fit one storage binding (both schemes and
    /// both step rules run on the device). Checked before anything runs (and before a sweep
    /// creates its outputs).
    pub fn check_scenes(&self, scenes: &[Scene], hist_cap: u32) -> Result<(), GpuError> {
        let binding = self.binding_limit();
        let hist_bytes = hist_cap.max(2) as u64 * std::mem::size_of::<HistRecord>() as u64;
        for sc in scenes {
            let n_nodes = node_count(sc);
            let node_bytes = (n_nodes * plane::NODE_PLANE_BYTES) as u64;
            let run_series = 8 * series_cap(series_step_words(
                &sc.output,
                n_nodes,
                sc.segments_per_length,
            )) as u64;
            if node_bytes > binding || hist_bytes > binding || run_series > binding {
                return Err(GpuError::TooLarge(format!(
                    "a run of {n_nodes} nodes needs {node_bytes} bytes of node storage, {hist_bytes} of history and {run_series} of series, above the adapter's {binding}-byte binding limit (one workgroup per run keeps a run's nodes in one binding); use --backend cpu"
                )));
            }
        }
        Ok(())
    }

    /// The largest storage binding (bytes) one buffer of a batch may take.
    fn binding_limit(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Compiles the pipelines that runs of `scenes` need (with at least the parts of
    /// `at_least`) now rather than at their first batch; returns how many were compiled
    /// (benchmarks time the runs without the compilation).
    /// The workgroup size is that of a batch holding every run of a variant (the batches of a
    /// sweep too large for one batch may take another, compiled at their first dispatch).
    pub fn prepare(&self, scenes: &[Scene], at_least: StepVariant) -> Result<usize, GpuError> {
        let mut groups: std::collections::BTreeMap<StepVariant, Vec<Scene>> = Default::default();
        for sc in scenes {
            let v = at_least.union(StepVariant::of_scene(sc));
            groups.entry(v).or_default().push(*sc);
        }
        for (&v, group) in &groups {
            self.step_pipeline(v, self.batch_workgroup_size(group))?;
        }
        Ok(groups.len())
    }

    /// The workgroup size of a batch of `scenes`: the one set
    /// ([`GpuContext::set_workgroup_size`]), else [`WORKGROUP_SIZE`] on a software adapter and
    /// [`workgroup_size_rule`] on a hardware one.
    pub fn batch_workgroup_size(&self, scenes: &[Scene]) -> u32 {
        if let Some(w) = self.workgroup_size() {
            return w;
        }
        if self.adapter.device_type == "Cpu" {
            return WORKGROUP_SIZE;
        }
        let rows = scenes
            .iter()
            .map(node_count)
            .max()
            .unwrap_or(1)
            .saturating_sub(1);
        workgroup_size_rule(scenes.len(), rows)
    }

    /// Runs `scenes[i]` for each `i` of `group`, all needing `batching.variant`, in batches
    /// sized from the adapter's limits.
    fn run_group(
        &self,
        all_scenes: &[Scene],
        group: &[usize],
        batching: Batching,
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &dyn Fn() -> bool,
    ) -> Result<FitCounts, GpuError> {
        let scenes: Vec<Scene> = group.iter().map(|&i| all_scenes[i]).collect();
        let hist_cap = batching.hist_cap;
        let limits = &self.limits;
        // Every run fits one binding alone (check_scenes): a batch holds at least one.
        let binding = self.binding_limit();
        let hist_bytes = hist_cap as u64 * std::mem::size_of::<HistRecord>() as u64;
        let mut start = 0;
        let mut counts = FitCounts::default();
        while start < scenes.len() {
            if stop() {
                return Ok(counts);
            }
            // Grow the batch while every buffer fits one binding and the batch the budget.
            let mut end = start;
            let (mut nodes, mut bytes, mut series) = (0u64, 0u64, 0u64);
            while end < scenes.len()
                && end - start < limits.max_compute_workgroups_per_dimension as usize
            {
                let sc = &scenes[end];
                let n_nodes = node_count(sc);
                let node_bytes = (nodes + n_nodes as u64) * plane::NODE_PLANE_BYTES as u64;
                let runs_hist_bytes = (end - start + 1) as u64 * hist_bytes;
                let run_series = 8 * series_cap(series_step_words(
                    &sc.output,
                    n_nodes,
                    sc.segments_per_length,
                )) as u64;
                let series_bytes = series + run_series;
                let b = bytes + bytes_per_run(n_nodes, hist_cap) + run_series;
                if end > start
                    && (node_bytes > binding
                        || runs_hist_bytes > binding
                        || series_bytes > binding
                        || b > MAX_BATCH_BYTES)
                {
                    break;
                }
                nodes += n_nodes as u64;
                series = series_bytes;
                bytes = b;
                end += 1;
            }
            let c = self.run_batch(
                &scenes[start..end],
                &group[start..end],
                batching,
                on_done,
                stop,
            )?;
            counts.device += c.device;
            counts.host += c.host;
            start = end;
        }
        Ok(counts)
    }

    /// Runs one batch of `scenes` (their indices in the caller's list: `indices`) to their ends:
    /// group after group of dispatches, the host reads each run's state (64 bytes); where a run
    /// ended or a buffer must be read, it reads the ended runs' bookkeeping, fits them, reads
    /// what must be read, lets the runs at their events end or go on, and reports the ended
    /// ones.
    ///
    /// Double-buffered ([`GpuContext::pipelined`]): the next group is queued before the state
    /// after the last one is read, so the device steps while the host reads and decides. Where
    /// the host has something to do, it first waits for the group in flight and acts on the
    /// newest state: what it writes back (a run sent on from its events, a buffer emptied) is
    /// never overtaken by a group that was queued before the decision. Runs that wait (at their
    /// events, or with a full buffer) do nothing in the groups they wait through, so the runs
    /// compute the same as with one group at a time.
    fn run_batch(
        &self,
        scenes: &[Scene],
        indices: &[usize],
        batching: Batching,
        on_done: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
        stop: &dyn Fn() -> bool,
    ) -> Result<FitCounts, GpuError> {
        let began = Instant::now();
        let batching = Batching {
            wg: self.batch_workgroup_size(scenes),
            ..batching
        };
        let mut batch = Batch::new(self, scenes, batching)?;
        let m = scenes.len();
        let per_read = batching.dispatches_per_read;
        let mut remaining = m;
        let mut counts = FitCounts::default();
        let mut flight = (m > 0).then(|| batch.bufs.submit(self, m, per_read, 0));
        while let Some(current) = flight.take() {
            if stop() {
                return Ok(counts);
            }
            let next = self
                .pipelined()
                .then(|| batch.bufs.submit(self, m, per_read, 1 - current.slot));
            let mut st = batch.bufs.collect(self, current)?;
            if !(0..m).any(|r| batch.host_is_due(r, &st[r])) {
                flight = Some(next.unwrap_or_else(|| batch.bufs.submit(self, m, per_read, 0)));
                continue;
            }
            if let Some(next) = next {
                st = batch.bufs.collect(self, next)?;
            }
            let ended: Vec<bool> = (0..m)
                .map(|r| batch.live[r].rec.is_some() && st[r].status != code::RUNNING)
                .collect();
            let books = batch.books_of_ended(self, &ended)?;
            let fits = batch.fit_on_device(self, &st, &books, &ended)?;
            let read = batch.read_back(self, &st, &ended, &fits.left_to_host)?;
            let goes_on = batch.decide_events(self, &st, &books, &ended);
            batch.empty_what_was_read(self, &st, &goes_on, &read);
            for r in (0..m).filter(|&r| ended[r] && !goes_on[r]) {
                if fits.fitted[r] {
                    counts.device += 1;
                } else if st[r].drained != 0 || fits.left_to_host[r] {
                    counts.host += 1;
                }
                let lv = &mut batch.live[r];
                let book = ended_book(&books, r);
                let summary = lv.finish(&st[r], book, began.elapsed().as_secs_f64());
                on_done(indices[r], summary, lv.series.take());
                remaining -= 1;
            }
            if remaining > 0 {
                flight = Some(batch.bufs.submit(self, m, per_read, 0));
            }
        }
        Ok(counts)
    }

    /// Applies the context's chunk count ([`GpuContext::set_chunks`]) to a run's partition.
    fn repartition(&self, p: &mut StepParams) {
        if let Some(k) = self.chunks() {
            (p.n_chunks, p.chunk_rows) = partition_into(p.n_nodes as usize - 1, k as usize);
        }
    }

    /// Steps one run `steps` times (or until it stops) and returns its nodes, its state and
    /// the trace of every step, for the node-by-node comparison with the CPU path.
    pub fn step_run(&self, scene: &Scene, steps: u32) -> Result<Stepped, GpuError> {
        self.step_run_with(scene, steps, &|_| {})
    }

    /// [`GpuContext::step_run`] with the run's constants changed by `edit` first (tests).
    pub fn step_run_with(
        &self,
        scene: &Scene,
        steps: u32,
        edit: &dyn Fn(&mut StepParams),
    ) -> Result<Stepped, GpuError> {
        let mut s = setup(scene, LiftOffRule::default(), steps, self.trip_budget());
        self.repartition(&mut s.params);
        edit(&mut s.params);
        s.params.trace = 1;
        // Room for the whole history: the run never waits for the host to empty it.
        s.params.hist_cap = 2 * steps + 2;
        let wg = self.batch_workgroup_size(std::slice::from_ref(scene));
        s.params.bound_trips(wg);
        s.params.series_cap = series_cap(s.params.series_step_words);
        let variant = StepVariant::of(&s.params);
        let bufs = StepBuffers::new(self, &[s.params], &s.nodes, steps as usize, variant, wg)?;
        let mut samples = Vec::new();
        loop {
            let (st, book) = bufs.dispatch(self, 1, 1)?;
            let st = st[0];
            let trace: Vec<StepSample> = self.read_whole(&bufs.samples)?;
            samples.extend_from_slice(&trace[..st.samples_written as usize]);
            let left = steps.saturating_sub(st.steps);
            if left == 0 || st.status != code::RUNNING || st.samples_written == 0 {
                return Ok(Stepped {
                    nodes: from_planes(
                        &self.read_whole::<f64>(&bufs.nodes)?,
                        &self.read_whole::<u32>(&bufs.node_flags)?,
                    ),
                    state: st,
                    book: book[0],
                    samples,
                });
            }
            // The next dispatch takes only the steps still to go.
            if s.params.steps_per_dispatch != left {
                s.params.steps_per_dispatch = left;
                self.queue
                    .write_buffer(&bufs.params, 0, bytemuck::bytes_of(&s.params));
            }
        }
    }
}

/// Runs whose fits were made on the device and on the host (from a history read back).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FitCounts {
    /// Fitted on the device.
    pub device: usize,
    /// Fitted on the host.
    pub host: usize,
}

/// How the runs of one batch are stepped: steps per dispatch, history entries per run (at
/// least 2: a step writes at most two), and the pipeline.
#[derive(Debug, Clone, Copy)]
struct Batching {
    steps_per_dispatch: u32,
    /// Dispatches queued between two readbacks ([`GpuContext::dispatches_per_read`]).
    dispatches_per_read: u32,
    hist_cap: u32,
    variant: StepVariant,
    /// Invocations per workgroup (set per batch: [`GpuContext::batch_workgroup_size`]).
    wg: u32,
}

/// The runs of one batch on the device: their constants, their host-side records and the
/// device buffers.
struct Batch {
    params: Vec<StepParams>,
    live: Vec<Live>,
    bufs: StepBuffers,
    batching: Batching,
}

/// Which runs of a dispatch were fitted on the device, and which are left to the host.
struct DeviceFits {
    fitted: Vec<bool>,
    left_to_host: Vec<bool>,
}

/// The runs whose history and whose series were read back after a dispatch.
struct ReadBack {
    history: Vec<usize>,
    series: Vec<usize>,
}

impl Batch {
    /// Sets every run of `scenes` up at rest and uploads the batch.
    fn new(ctx: &GpuContext, scenes: &[Scene], batching: Batching) -> Result<Batch, GpuError> {
        let rule = LiftOffRule::default();
        let Batching {
            steps_per_dispatch,
            hist_cap,
            variant,
            wg,
            ..
        } = batching;
        let m = scenes.len();
        let (mut params, mut nodes) = (Vec::with_capacity(m), Vec::new());
        let mut live = Vec::with_capacity(m);
        let mut series_words = 0u32;
        for (r, sc) in scenes.iter().enumerate() {
            let s = setup(sc, rule, steps_per_dispatch, ctx.trip_budget());
            let mut p = s.params;
            ctx.repartition(&mut p);
            p.offset = nodes.len() as u32;
            p.hist_offset = r as u32 * hist_cap;
            p.hist_cap = hist_cap;
            p.bound_trips(wg);
            p.series_offset = series_words;
            p.series_cap = series_cap(p.series_step_words);
            series_words += p.series_cap;
            params.push(p);
            nodes.extend_from_slice(&s.nodes);
            live.push(Live {
                rec: Some(RunRecord::new(sc, rule, &s.chain)),
                series: sc.output.any().then(|| Recorded::empty(&sc.output)),
                ds: s.chain.ds,
                n_nodes: s.nodes.len(),
                n_free: sc.segments_per_length as usize,
            });
        }
        let bufs = StepBuffers::new(ctx, &params, &nodes, 1, variant, wg)?;
        Ok(Batch {
            params,
            live,
            bufs,
            batching,
        })
    }

    /// Whether run `r`, in state `st`, needs the host: it ended (or stopped at its events), or
    /// its history or its series must be read.
    fn host_is_due(&self, r: usize, st: &RunState) -> bool {
        self.live[r].rec.is_some()
            && (st.status != code::RUNNING || self.history_due(r, st) || self.series_due(r, st))
    }

    /// Whether run `r`, going on, must have its history read: one more dispatch might not fit
    /// (two entries a step at most), as with one dispatch per readback. With several queued,
    /// a run whose history fills before the readback waits on the device (`may_step`) until it
    /// is read: nothing is lost, and the runs drained are nearly those of one per read.
    fn history_due(&self, r: usize, st: &RunState) -> bool {
        let (k, hist_cap) = (self.batching.steps_per_dispatch, self.batching.hist_cap);
        self.live[r].rec.is_some() && st.status == code::RUNNING && st.hist_len + 2 * k > hist_cap
    }

    /// Whether run `r`'s series must be read (its buffer is half full; at the run's end too).
    fn series_due(&self, r: usize, st: &RunState) -> bool {
        self.live[r].rec.is_some()
            && st.series_len > 0
            && (st.status != code::RUNNING || 2 * st.series_len > self.params[r].series_cap)
    }

    /// The bookkeeping of the runs that `ended` (read for those alone), `None` for the others.
    fn books_of_ended(
        &self,
        ctx: &GpuContext,
        ended: &[bool],
    ) -> Result<Vec<Option<Book>>, GpuError> {
        let which: Vec<usize> = (0..ended.len()).filter(|&r| ended[r]).collect();
        let mut out = vec![None; ended.len()];
        for (r, b) in which.iter().zip(self.bufs.books_of(ctx, &which)?) {
            out[*r] = Some(b);
        }
        Ok(out)
    }

    /// Fits the blow-up of the runs that ended with their whole history on the device (the
    /// lifted ones; the others need nothing more: no lift-off, no samples) with
    /// kernels/snap_fit.wgsl; a fit the device leaves to the host is made there from the
    /// history, read next.
    fn fit_on_device(
        &mut self,
        ctx: &GpuContext,
        st: &[RunState],
        books: &[Option<Book>],
        ended: &[bool],
    ) -> Result<DeviceFits, GpuError> {
        let m = st.len();
        // With bending the regularised peak is the host's (`SnapDetector::finish`; the fit
        // kernel has the string's blow-up only): such runs' histories are read back.
        let (on_device, on_host): (Vec<usize>, Vec<usize>) = (0..m)
            .filter(|&r| ended[r] && st[r].drained == 0 && ended_book(books, r).lo_found != 0)
            .partition(|&r| self.params[r].bending == 0.0);
        let fit_params: Vec<FitParams> = on_device
            .iter()
            .scan(0u32, |at, &r| {
                let p = FitParams {
                    hist_offset: self.params[r].hist_offset,
                    n: st[r].hist_len,
                    tip_nodes: self.params[r].tip_nodes,
                    scratch_offset: *at,
                    trip_budget: ctx.trip_budget(),
                    _pad0: 0,
                    _pad1: 0,
                    _pad2: 0,
                };
                *at += st[r].hist_len;
                Some(p)
            })
            .collect();
        let mut out = DeviceFits {
            fitted: vec![false; m],
            left_to_host: vec![false; m],
        };
        for r in on_host {
            out.left_to_host[r] = true;
        }
        for (&r, fit) in on_device
            .iter()
            .zip(ctx.snap_fits(&self.bufs.hist, &fit_params)?)
        {
            match fit.report() {
                Some(report) => {
                    out.fitted[r] = true;
                    let rec = self.live[r].rec.as_mut().expect("live run");
                    rec.snap.set_measured(report, fit.last_theta);
                }
                None => out.left_to_host[r] = true,
            }
        }
        Ok(out)
    }

    /// Reads the history of the runs that ended and whose fits are the host's, and of those
    /// whose buffer cannot take another dispatch (two entries per step at most); and the series
    /// of the runs that ended or whose buffer is half full. Feeds them to the runs' records.
    fn read_back(
        &mut self,
        ctx: &GpuContext,
        st: &[RunState],
        ended: &[bool],
        left_to_host: &[bool],
    ) -> Result<ReadBack, GpuError> {
        // A history read while the run goes on marks it drained, and its fits move to the host
        // (the same values to round-off): `history_due`.
        let history: Vec<usize> = (0..st.len())
            .filter(|&r| {
                (ended[r] && (st[r].drained != 0 || left_to_host[r])) || self.history_due(r, &st[r])
            })
            .collect();
        let series: Vec<usize> = (0..st.len())
            .filter(|&r| self.series_due(r, &st[r]))
            .collect();
        let pieces = |runs: &[usize], offset: fn(&StepParams) -> u32, len: fn(&RunState) -> u32| {
            runs.iter()
                .map(|&r| (offset(&self.params[r]), len(&st[r])))
                .collect::<Vec<(u32, u32)>>()
        };
        let series_pieces = pieces(&series, |p| p.series_offset, |s| s.series_len);
        let words = self
            .bufs
            .read_pieces::<f64>(ctx, &self.bufs.series, &series_pieces)?;
        let history_pieces = pieces(&history, |p| p.hist_offset, |s| s.hist_len);
        let entries = self
            .bufs
            .read_pieces::<HistRecord>(ctx, &self.bufs.hist, &history_pieces)?;
        for (&r, words) in series.iter().zip(words) {
            let lv = &mut self.live[r];
            let rec = lv.series.as_mut().expect("a run with series records");
            parse_series(&words, lv.n_nodes, lv.n_free, lv.ds, rec);
        }
        for (&r, hist) in history.iter().zip(entries) {
            self.live[r].feed(&hist);
        }
        Ok(ReadBack { history, series })
    }

    /// The runs stopped where their events may be over: the fit on the history so far decides
    /// whether they end, as on the CPU path ([`RunRecord::events_over`]); those that go on get
    /// the record's gate written back and run again. Returns which runs go on.
    fn decide_events(
        &mut self,
        ctx: &GpuContext,
        st: &[RunState],
        books: &[Option<Book>],
        ended: &[bool],
    ) -> Vec<bool> {
        let mut goes_on = vec![false; st.len()];
        for r in (0..st.len()).filter(|&r| ended[r] && st[r].status == code::STOPPED_AT_EVENTS) {
            let rec = self.live[r].rec.as_mut().expect("live run");
            let book = ended_book(books, r);
            // The lift-off measured on the device, as `Live::finish` takes it.
            if let Some((tx, result)) = book.lift_off() {
                rec.lo.set_measured(tx, result);
            }
            // At t_end the run ends whatever the fit says (as the CPU loop does).
            if rec.events_over(book.event_time) || st[r].t >= self.params[r].t_end {
                continue;
            }
            goes_on[r] = true;
            rec.snap.clear_measured();
            let (not_before, declined) = rec.events_gate();
            let bufs = &self.bufs;
            bufs.write_book(
                ctx,
                r,
                std::mem::offset_of!(Book, sw_not_before),
                bytemuck::bytes_of(&not_before),
            );
            if declined {
                bufs.write_book(
                    ctx,
                    r,
                    std::mem::offset_of!(Book, sw_flags),
                    bytemuck::bytes_of(&(book.sw_flags | watch::DECLINED)),
                );
            }
            bufs.write_state(
                ctx,
                r,
                std::mem::offset_of!(RunState, status),
                bytemuck::bytes_of(&code::RUNNING),
            );
        }
        goes_on
    }

    /// Empties on the device what was read of a run that goes on: its series, and its history,
    /// which is then marked as no longer whole there (the host keeps it).
    fn empty_what_was_read(
        &self,
        ctx: &GpuContext,
        st: &[RunState],
        goes_on: &[bool],
        read: &ReadBack,
    ) {
        let goes_on_at = |r: usize| st[r].status == code::RUNNING || goes_on[r];
        for &r in read.series.iter().filter(|&&r| goes_on_at(r)) {
            self.bufs.write_state(
                ctx,
                r,
                std::mem::offset_of!(RunState, series_len),
                bytemuck::bytes_of(&0u32),
            );
        }
        for &r in read.history.iter().filter(|&&r| goes_on_at(r)) {
            self.bufs.write_state(
                ctx,
                r,
                std::mem::offset_of!(RunState, hist_len),
                bytemuck::bytes_of(&[0u32, 1u32]),
            );
        }
    }
}

/// What [`GpuContext::step_run`] returns.
pub struct Stepped {
    /// The nodes at the end.
    pub nodes: Vec<GpuNode>,
    /// The run's state.
    pub state: RunState,
    /// Its bookkeeping.
    pub book: Book,
    /// The trace: one sample per step.
    pub samples: Vec<StepSample>,
}

/// The device buffers of a batch of runs, their bind group, and the two mappable copies of the
/// state that the groups of dispatches read back in turn.
struct StepBuffers {
    params: wgpu::Buffer,
    state: wgpu::Buffer,
    nodes: wgpu::Buffer,
    node_flags: wgpu::Buffer,
    samples: wgpu::Buffer,
    books: wgpu::Buffer,
    hist: wgpu::Buffer,
    series: wgpu::Buffer,
    /// One per group of dispatches in flight: a group's state is copied into one while the
    /// host reads the other.
    state_rb: [wgpu::Buffer; 2],
    /// The mappable buffer that series and history pieces are read through (kept and grown).
    pieces_rb: std::cell::RefCell<Option<wgpu::Buffer>>,
    bind: wgpu::BindGroup,
    pipeline: wgpu::ComputePipeline,
}

impl StepBuffers {
    /// Buffers for `params.len()` runs whose nodes lie back to back in `nodes`, with room for
    /// `trace` trace samples (1 where `StepParams::trace` is off) and the histories the
    /// params place.
    fn new(
        ctx: &GpuContext,
        params: &[StepParams],
        nodes: &[GpuNode],
        trace: usize,
        variant: StepVariant,
        wg: u32,
    ) -> Result<Self, GpuError> {
        let pipeline = ctx.step_pipeline(variant, wg)?;
        let m = params.len();
        let states = vec![RunState::zeroed(); m];
        let books = vec![Book::new(); m];
        let (planes, flags) = to_planes(nodes);
        let rows = vec![0f64; plane::ROW_PLANES * nodes.len()];
        let samples = vec![StepSample::zeroed(); trace.max(1)];
        let hist_len = params
            .iter()
            .map(|p| p.hist_offset as usize + p.hist_cap as usize)
            .max()
            .unwrap_or(1);
        let hist = vec![HistRecord::zeroed(); hist_len];
        let series_len = params
            .iter()
            .map(|p| p.series_offset as usize + p.series_cap as usize)
            .max()
            .unwrap_or(1)
            .max(1);
        let bufs = [
            ctx.storage_buffer("step params", bytemuck::cast_slice(params)),
            ctx.storage_buffer("run state", bytemuck::cast_slice(&states)),
            ctx.storage_buffer("node planes", bytemuck::cast_slice(&planes)),
            ctx.storage_buffer("row planes", bytemuck::cast_slice(&rows)),
            ctx.storage_buffer("trace samples", bytemuck::cast_slice(&samples)),
            ctx.storage_buffer("books", bytemuck::cast_slice(&books)),
            ctx.storage_buffer("history", bytemuck::cast_slice(&hist)),
            ctx.storage_buffer("series", bytemuck::cast_slice(&vec![0f64; series_len])),
            ctx.storage_buffer("node flags", bytemuck::cast_slice(&flags)),
        ];
        let bind = ctx.bind_group("step bindings", &pipeline, &bufs.each_ref());
        let [
            params,
            state,
            nodes,
            _rows,
            samples,
            books,
            hist,
            series,
            node_flags,
        ] = bufs;
        Ok(StepBuffers {
            state_rb: [0, 1].map(|_| ctx.readback_buffer("run state readback", state.size())),
            pieces_rb: Default::default(),
            params,
            state,
            nodes,
            node_flags,
            samples,
            books,
            hist,
            series,
            bind,
            pipeline,
        })
    }

    /// Writes `bytes` into run `r`'s state at byte `field` (before the next dispatch).
    fn write_state(&self, ctx: &GpuContext, r: usize, field: usize, bytes: &[u8]) {
        let offset = r * std::mem::size_of::<RunState>() + field;
        ctx.queue.write_buffer(&self.state, offset as u64, bytes);
    }

    /// Writes `bytes` into run `r`'s bookkeeping at byte `field` (before the next dispatch).
    fn write_book(&self, ctx: &GpuContext, r: usize, field: usize, bytes: &[u8]) {
        let offset = r * std::mem::size_of::<Book>() + field;
        ctx.queue.write_buffer(&self.books, offset as u64, bytes);
    }

    /// `dispatches` dispatches of `runs` workgroups in one submission, then a copy of every
    /// run's state into `state_rb[slot]`, mapped once the submission has run. A run that ends,
    /// stops at its events or fills a buffer in one of them does nothing in the next (the
    /// kernel checks its status and its room first): queuing changes when the host sees a run,
    /// not what the run computes.
    fn submit(&self, ctx: &GpuContext, runs: usize, dispatches: u32, slot: usize) -> InFlight {
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("step"),
            });
        for _ in 0..dispatches.max(1) {
            ctx.add_pass(&mut enc, "step", &self.pipeline, &self.bind, runs);
        }
        let rb = &self.state_rb[slot];
        enc.copy_buffer_to_buffer(&self.state, 0, rb, 0, self.state.size());
        let index = ctx.queue.submit([enc.finish()]);
        InFlight {
            slot,
            index,
            mapped: GpuContext::map(rb, rb.size()),
        }
    }

    /// Waits for the group `f` and returns every run's state after it.
    fn collect(&self, ctx: &GpuContext, f: InFlight) -> Result<Vec<RunState>, GpuError> {
        ctx.wait_for(f.index)?;
        let rb = &self.state_rb[f.slot];
        ctx.readbacks.states.fetch_add(1, Relaxed);
        GpuContext::take(rb, rb.size(), f.mapped)
    }

    /// The bookkeeping of the runs `which` (indices into the batch), in that order.
    fn books_of(&self, ctx: &GpuContext, which: &[usize]) -> Result<Vec<Book>, GpuError> {
        let pieces: Vec<(u32, u32)> = which.iter().map(|&r| (r as u32, 1)).collect();
        ctx.readbacks.books.fetch_add(which.len() as u64, Relaxed);
        Ok(self
            .read_pieces::<Book>(ctx, &self.books, &pieces)?
            .into_iter()
            .flatten()
            .collect())
    }

    /// One group of `dispatches` dispatches, waited for: the state and bookkeeping of the first
    /// `runs` runs after it (the node-by-node runs of [`GpuContext::step_run`]).
    fn dispatch(
        &self,
        ctx: &GpuContext,
        runs: usize,
        dispatches: u32,
    ) -> Result<(Vec<RunState>, Vec<Book>), GpuError> {
        let st = self.collect(ctx, self.submit(ctx, runs, dispatches, 0))?;
        let all: Vec<usize> = (0..runs).collect();
        Ok((st, self.books_of(ctx, &all)?))
    }

    /// The elements `[offset, offset + len)` of `buf` (of `T`s) for each `(offset, len)` piece.
    fn read_pieces<T: Pod>(
        &self,
        ctx: &GpuContext,
        buf: &wgpu::Buffer,
        pieces: &[(u32, u32)],
    ) -> Result<Vec<Vec<T>>, GpuError> {
        let size = std::mem::size_of::<T>() as u64;
        let total: u64 = pieces.iter().map(|p| p.1 as u64).sum();
        if total == 0 {
            return Ok(vec![Vec::new(); pieces.len()]);
        }
        // One mappable buffer for the batch, grown (to a power of two) when a read needs more.
        let mut kept = self.pieces_rb.borrow_mut();
        if kept.as_ref().is_none_or(|b| b.size() < total * size) {
            let grown = (total * size)
                .next_power_of_two()
                .min(ctx.limits.max_buffer_size)
                .max(total * size);
            *kept = Some(ctx.readback_buffer("pieces readback", grown));
        }
        let rb = kept.as_ref().expect("just made");
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        let mut at = 0;
        for &(offset, len) in pieces {
            if len > 0 {
                enc.copy_buffer_to_buffer(
                    buf,
                    offset as u64 * size,
                    rb,
                    at * size,
                    len as u64 * size,
                );
            }
            at += len as u64;
        }
        ctx.queue.submit([enc.finish()]);
        let all: Vec<T> = ctx.read_slice(rb, total * size)?;
        let mut out = Vec::with_capacity(pieces.len());
        let mut at = 0;
        for &(_, len) in pieces {
            out.push(all[at..at + len as usize].to_vec());
            at += len as usize;
        }
        Ok(out)
    }
}

/// The bookkeeping of run `r`, which ended (and so was read: `Batch::books_of_ended`).
fn ended_book(books: &[Option<Book>], r: usize) -> &Book {
    books[r].as_ref().expect("read for every ended run")
}

/// A group of dispatches submitted, and the mapping of its state copy.
struct InFlight {
    slot: usize,
    index: wgpu::SubmissionIndex,
    mapped: super::MapDone,
}

/// Nodes of a scene's chain.
pub fn node_count(scene: &Scene) -> usize {
    initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .map(|c| c.x.len())
        .unwrap_or(0)
}
