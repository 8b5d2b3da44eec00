// Joined after kernels/common.wgsl (src/gpu/mod.rs, `KERNELS`): WG, PI, BIG, the history
// record and its kinds, `n_trips`, `is_finite` and `atan2_f64` are declared there.
//
// One step per loop trip (RATTLE with SHAKE, or fast projection: `StepParams.scheme`), up to
// `steps_per_dispatch` trips per dispatch, one workgroup per run. CPU twin: `Stepper::step`
// (src/cpu/step.rs) for the step, `run_scene_full` (src/cpu/run.rs) for the step size and the
// per-run stop, `LiftOffDetector::pressure_at_c`, `hanging_length` (src/events/liftoff.rs) and
// `SnapDetector::measure` (src/events/snap.rs) for the per-step observation, and `RunRecord`
// (src/summary/record.rs) for the per-step bookkeeping (`book_step`: step statistics, tension
// range, energy ledger, the run's history).
//
// The entry point `step` (at the end) reads as that loop: `may_step`, then the step
// (`next_dt`, `position_stage` with `warm_start`, `free_update`, `shake_map` and
// `newton_pass`, `velocity_stage` with `velocities_from_multipliers`, `forces_at_t_n`), the
// observation of the old state (`energy_of`, `main_arc`, `pressure_at_c`, `hanging_length`,
// `arch`, `observe_sample`, `measure`, `record_series`), its bookkeeping (`step_sample`,
// `book_step` with `snap_watch` and `events_candidate`, `lift_off_finish`) and the `shift`;
// the functions follow in that order, each named after its CPU twin and saying which it is.
// They keep the CPU's order and its formulas; the differences are where the work is split
// across the workgroup:
//
// - node loops are strided over the invocations, each reduction a tree in workgroup memory;
// - the banded solve is partitioned (`solve_partitioned`): chunk c (invocation c) assembles
//   and eliminates its rows down to its two separator rows, the reduced block-tridiagonal
//   system on the separators is solved in workgroup memory by invocation 0, then every chunk
//   back-substitutes. The CPU eliminates from both ends of the chain (its two-chunk case);
// - the nodes and rows are planes, one array per field component (structure of arrays);
// - Newton refactorises at every iterate (the CPU reuses its factorisation for chord steps
//   while the active set holds): both stop at the same round-off tolerance.
// - angles (psi0 of the contact arc, large turning angles) come from `atan2_f64`
//   (kernels/common.wgsl: no f64 transcendentals in SPIR-V);
// - every loop trip is counted (`n_trips`) so that a dispatch ends before lavapipe's loop
//   limit (LAVAPIPE_LOOP_LIMIT); functions have a single exit and loops no `continue`.
//
// Units: lengths in L, times in sqrt(L/a), forces in rho a L. f64 throughout (SHADER_F64).

// Named constants of the CPU path (src/cpu/step.rs, src/cpu/run.rs, src/summary/record.rs, src/events/snap.rs).
const NEWTON_EPS_FACTOR: f64 = 64.0lf;
const EPS: f64 = 2.220446049250313e-16lf;
const MAX_NEWTON_ITERS: u32 = 40u;
const FREEZE_ACTIVE_SET_AFTER: u32 = 16u;
const MAX_VELOCITY_PASSES: u32 = 6u;
const MAX_ROTATION_PER_STEP: f64 = 0.05lf;
const MAX_DT_GROWTH: f64 = 1.25lf;
const CFL_STABLE_MAX: f64 = 0.6lf; // src/scene/mod.rs
const COMPRESSION_RTOL: f64 = 1e-6lf;
const TENSION_WINDOW: f64 = 0.5lf;
const ENERGY_GAIN_RTOL: f64 = 0.02lf;
const ENERGY_CHECK_INTERVAL: u32 = 8u;
const LO_WINDOW: f64 = 0.5lf;
const MIN_LO_FIT_SAMPLES: u32 = 8u;
const SINHC_SERIES_BELOW: f64 = 0.1lf;
const CLOCK_NEWTON_ITERS: u32 = 4u;
const SERIES_BELOW: f64 = 0.05lf;
const STRAIGHT_FRACTION: f64 = 0.1lf;
const MIN_EXTRA_FIT_NODES: u32 = 2u;
// llvmpipe/lavapipe (Mesa's software Vulkan) stops every loop of an invocation once all its
// loops together have taken 65535 trips in one dispatch (its loop limiter, a guard against
// infinite loops): the rest of the dispatch then runs each loop once, silently (measured: a
// run at 200 segments per L went wrong at the 18th step of a dispatch with 8 invocations, and
// always at the same step; with at most 8 steps per dispatch it matched the CPU for 300 steps).
// So every loop trip is counted (`n_trips`), a dispatch takes no step that could push the count
// past `StepParams.trip_budget` in the worst case (40 Newton iterations, 6 velocity passes), and
// a step that ends above it is reported as failed. The host sets the budget from the adapter:
// 65535 on a software adapter; elsewhere none, and the pipelines are compiled without the
// count and its checks (COUNT_TRIPS = false, kernels/common.wgsl).
const LAVAPIPE_LOOP_LIMIT: u32 = 65535u;
// Fixed loop trips of a step after its loop-limit check (see `trips_left`), at 64 invocations,
// and the trips its sums' folds add per further block of 64 (`reduce_sums`).
const STEP_TAIL_TRIPS: u32 = 240u;
// With a falling mass the lift-off fit's clock (`fit_clock`) costs CLOCK_TRIPS per history entry
// and CLOCK_FIT_TRIPS in all besides (src/gpu/step.rs says how they are counted).
const CLOCK_TRIPS: u32 = 11u;
const CLOCK_FIT_TRIPS: u32 = 128u;
const TAIL_FOLD_TRIPS: u32 = 24u;

// `StepParams.scheme` (src/gpu/step.rs, `scheme`): RATTLE with SHAKE, or fast projection.
const SCHEME_SHAKE: u32 = 0u;
const SCHEME_FAST_PROJECTION: u32 = 1u;

// A step put back: with friction, a further solve of its position stage might not fit the
// dispatch's loop budget; the dispatch ends before the step, which the next one takes from its
// start (`position_stage_friction`). Never a run's status.
const STEP_DEFERRED: u32 = 100u;
// Step outcome codes (`RunState.status`, `StepSample.error`); mirrored in src/gpu/step.rs.
const RUNNING: u32 = 0u;
const REACHED_T_END: u32 = 1u;
const ERR_NEWTON_STALLED: u32 = 2u;
const ERR_SINGULAR: u32 = 3u;
const ERR_NON_FINITE: u32 = 4u;
const ERR_LOOP_LIMIT: u32 = 6u;
// The chain went slack (`Book.event_value`: the minimum tension).
const STOPPED_COMPRESSED: u32 = 7u;
// The energy grew beyond the work done (`Book.event_value`: the relative gain).
const STOPPED_ENERGY_GAIN: u32 = 8u;
// Stopped where the run's events may be over (`Book.event_time`: the observation); the host
// decides whether the run ends or goes on (src/gpu/step.rs, `code::STOPPED_AT_EVENTS`).
const STOPPED_AT_EVENTS: u32 = 9u;
// `StepParams.events` bits (src/gpu/step.rs, `events`).
const EV_LIFT_OFF: u32 = 1u;
const EV_SNAP: u32 = 2u;
const EV_STOP: u32 = 4u;
// `Book.sw_flags` bits (src/gpu/step.rs, `watch`).
const SW_END: u32 = 1u;
const SW_EXCURSION_OVER: u32 = 2u;
const SW_TIP: u32 = 4u;
const SW_REVERSED: u32 = 8u;
const SW_DECLINED: u32 = 16u;

// Lift-off watch (`RunState.lo_state`).
const LO_WATCHING: u32 = 0u;
const LO_LIFTED: u32 = 1u;
const LO_GAVE_UP: u32 = 2u;

// Pipeline constants (src/gpu/step.rs, `StepVariant`): a batch whose runs have no gravity, ask
// for no series or do not ask for the snap runs a pipeline compiled without that code. The
// run's own constants still choose within a pipeline that has it.
override WITH_GRAVITY: bool = true;
override WITH_SERIES: bool = true;
override WITH_SNAP: bool = true;
// Pipelines for batches without bending (`chain.bending = 0`) leave the bending forces out.
override WITH_BENDING: bool = true;
// Pipelines for batches without pulley friction (`contact.friction = 0`) leave it out.
override WITH_FRICTION: bool = true;

// The traffic count (`atwood bench --gpu --traffic`; the model in docs/gpu.md): a pipeline
// compiled with COUNT_TRAFFIC adds the bytes each node and row plane accessor reads and writes
// to the current phase's count (`phase`), and at the end of every step to the run's
// `Book.traffic` (read and written per phase, in bytes). Off in every other pipeline.
override COUNT_TRAFFIC: bool = false;
const PH_STEP_SIZE: u32 = 0u;
const PH_WARM_START: u32 = 1u;
const PH_SHAKE_MAP: u32 = 2u;
const PH_NEWTON_PASS: u32 = 3u;
const PH_ASSEMBLY: u32 = 4u;
const PH_SOLVE: u32 = 5u;
const PH_MULT: u32 = 6u;
const PH_VELOCITY: u32 = 7u;
const PH_FORCES: u32 = 8u;
const PH_ACCEL: u32 = 9u;
const PH_OBSERVE: u32 = 10u;
const PH_SHIFT: u32 = 11u;
const N_PHASES: u32 = 12u;
var<private> phase: u32;
var<workgroup> wg_traffic: array<atomic<u32>, 24>;

fn traffic_read(bytes: u32) {
    if COUNT_TRAFFIC {
        atomicAdd(&wg_traffic[2u * phase], bytes);
    }
}

fn traffic_write(bytes: u32) {
    if COUNT_TRAFFIC {
        atomicAdd(&wg_traffic[2u * phase + 1u], bytes);
    }
}

// Adds this step's counts to the run's book and clears them (a step moves a few thousand bytes
// per node: a u32 count holds a step of up to about 500 000 nodes at the reference scene's
// solves, fewer for a step that takes many Newton iterations). Uniform control flow.
fn traffic_flush(lid: u32, r: u32) {
    if COUNT_TRAFFIC {
        wbar();
        if lid < 2u * N_PHASES {
            books[r].traffic[lid] += f64(atomicExchange(&wg_traffic[lid], 0u));
        }
        wbar();
    }
}

// Mirrors `StepParams` in src/gpu/step.rs (240 bytes).
struct StepParams {
    x_end0: vec2<f64>,
    ds: f64,
    radius: f64,
    gravity: f64,
    cfl: f64,
    t_end: f64,
    tension_bound: f64,
    dtheta: f64,
    e0: f64,
    offset: u32,
    n_nodes: u32,
    n_chunks: u32,
    chunk_rows: u32,
    n_free: u32,
    tip_nodes: u32,
    arc_skip: u32,
    with_gravity: u32,
    sample_offset: u32,
    steps_per_dispatch: u32,
    trip_budget: u32,
    worst_trips: u32,
    hist_offset: u32,
    hist_cap: u32,
    trace: u32,
    events: u32,
    interval: f64,
    shape_interval: f64,
    series: u32,
    series_offset: u32,
    series_cap: u32,
    series_step_words: u32,
    dt_fixed: f64,
    scheme: u32,
    _pad_scheme: u32,
    mass_ratio: f64,
    lo_clock: f64,
    bending: f64,
    friction: f64,
    energy_floor: f64,
    _pad_friction: f64,
}

// Mirrors `RunState` in src/gpu/step.rs (64 bytes).
struct RunState {
    t: f64,
    h_prev: f64,
    tension_max_vel: f64,
    fail_residual: f64,
    status: u32,
    have_force_vel: u32,
    steps: u32,
    lo_state: u32,
    samples_written: u32,
    hist_len: u32,
    drained: u32,
    series_len: u32,
}

// Mirrors `Book` in src/gpu/step.rs (512 bytes): the run's bookkeeping, twin of the per-step
// part of `RunRecord` (src/summary/record.rs), and the lift-off measured on the device (`lo_found`: 0 not
// measured here, 1 P_C crossed zero at `lo_tx` but gave no root, 2 a root `lo_t`). Read back
// after every dispatch.
struct Book {
    dt_min: f64,
    dt_max: f64,
    max_res: f64,
    t_min: f64,
    t_max: f64,
    work_in: f64,
    p_last_t: f64,
    p_last: f64,
    balance: f64,
    event_time: f64,
    event_value: f64,
    lo_tx: f64,
    lo_t: f64,
    lo_s_c: f64,
    lo_window0: f64,
    lo_window1: f64,
    lo_dp_dt: f64,
    newton_total: u32,
    newton_max: u32,
    have_power: u32,
    have_balance: u32,
    lo_found: u32,
    _pad: u32,
    next_sample: f64,
    next_shape: f64,
    next_collapse: u32,
    _pad2: u32,
    sw_t_first: f64,
    sw_t_end: f64,
    sw_sum6_end: f64,
    sw_tip_sign: f64,
    sw_not_before: f64,
    sw_n: u32,
    sw_i_end: u32,
    sw_flags: u32,
    _pad3: u32,
    cmp_t: f64,
    cmp_min: f64,
    w_dur: f64,
    fc_max: f64,
    fc_max_t: f64,
    fc_over: f64,
    drive_t: f64,
    drive_v: f64,
    traffic: array<f64, 24>,
    fric_work: f64,
    fric_last: f64,
}

// The series a scene asks for (`StepParams.series`: bit k for `Series::ALL[k]`, src/scene/mod.rs)
// and the records of the series buffer (f64 words, read back as they fill; twin of
// `SeriesRecorder::observe`, src/events/series.rs). A record starts with its tag:
// SER_SCALAR + 16 (1 where the arch was found): t, sum w kappa^6, sum w kappa^6 sbar, v_hang,
// v_free_end, Delta s, theta*, Delta L, T_max, the drive's acceleration (11 words; unrequested
// values 0);
// SER_SHAPE: t, then x, y of every node (2 + 2 n_nodes words);
// SER_COLLAPSE: t, sum w kappa^6, sum w kappa^6 sbar, then |theta_i| of the free side's nodes
// (4 + n_free words). The host turns sums into Kbar and <sbar> as the CPU path does.
const SERIES_KBAR: u32 = 1u;
const SERIES_S_MEAN: u32 = 2u;
const SERIES_V_HANG: u32 = 4u;
const SERIES_V_FREE_END: u32 = 8u;
const SERIES_DELTA_S: u32 = 16u;
const SERIES_THETA_STAR: u32 = 32u;
const SERIES_DELTA_L: u32 = 64u;
const SERIES_TENSION_MAX: u32 = 128u;
const SERIES_SHAPE: u32 = 256u;
const SERIES_COLLAPSE: u32 = 512u;
const SERIES_DRIVE_ACCEL: u32 = 1024u;
const SERIES_SCALARS: u32 = 1279u;
const SERIES_CURVATURE: u32 = 519u;
const SER_SCALAR: u32 = 1u;
const SER_SHAPE: u32 = 2u;
const SER_COLLAPSE: u32 = 3u;
const SER_SCALAR_WORDS: u32 = 11u;

// The nodes and the block rows in structure-of-arrays form: one plane of `stride` values per
// field component (`stride`: the batch's node count), so that the invocations of a node loop,
// which take consecutive nodes, read and write consecutive addresses, and a phase loads only the
// fields it uses. Node k of the batch (k = the run's offset + the node's index) has component c
// of its field f in `nodes[(2 f + c) stride + k]`; its flags in `node_flags[q stride + k]`; its block
// row in `rows`, each 2x2 block as four planes in WGSL's column order. Mirrors `plane` in
// src/gpu/step.rs (`GpuNode` is the host's node-by-node view of the same state).
//
// Vector fields (two planes each):
// x, v: position, velocity; x_new, x_tilde: the new position, the free update (v_tilde in the
// velocity stage); e_old, e_new, n_old, n_new: the segment and contact directions at x_n and at
// the iterate; mult: the multipliers (mu, lambda); f_pos, f_pos_prev: the position stage's forces
// and the step's before; f_vel: the velocity stage's; f_work: the forces the steps applied at t_n
// (the pull's power, the pressure fit, the tension window); v_new: the new velocity; rot:
// (cos, sin)(j dtheta) for the arc fit; f_obs: the constraint forces of the state at t_n from
// its constraint accelerations (the series' largest tension); f_next: those of the state the
// step reached, f_obs after the shift.
const N_X: u32 = 0u;
const N_V: u32 = 1u;
const N_X_NEW: u32 = 2u;
const N_X_TILDE: u32 = 3u;
const N_E_OLD: u32 = 4u;
const N_E_NEW: u32 = 5u;
const N_N_OLD: u32 = 6u;
const N_N_NEW: u32 = 7u;
const N_MULT: u32 = 8u;
const N_F_POS: u32 = 9u;
const N_F_POS_PREV: u32 = 10u;
const N_F_VEL: u32 = 11u;
const N_F_WORK: u32 = 12u;
const N_V_NEW: u32 = 13u;
const N_ROT: u32 = 14u;
const N_F_OBS: u32 = 15u;
const N_F_NEXT: u32 = 16u;
// Scalar planes: the turning angle (scratch), and h f_work.y summed over the open tension window.
const S_THETA_ABS: u32 = 34u;
const S_W_ACC: u32 = 35u;
const NODE_PLANES: u32 = 36u;
// Flag planes: the contact at t_n, the active contact of the iterate, the contact at t_{n+1}.
const F_CONTACT: u32 = 0u;
const F_ACTIVE: u32 = 1u;
const F_CONTACT_NEW: u32 = 2u;
// With friction: how the node's friction is decided in this step (`Slip`, src/cpu/step.rs;
// SLIP_*); 0 (SLIP_MOTION) and never read without friction.
const F_SLIP: u32 = 3u;
const FLAG_PLANES: u32 = 4u;
// `F_SLIP` values, mirrored in src/cpu/step.rs (`Slip`): sliding the way it moves, a stuck node
// tried forward, then backward, and stuck.
const SLIP_MOTION: u32 = 0u;
const SLIP_FORWARD: u32 = 1u;
const SLIP_BACKWARD: u32 = 2u;
const SLIP_STUCK: u32 = 3u;
// Bit of `F_SLIP` beside its SLIP_* value while a step runs: the node was stuck at the step's
// start (so that a step put back for the next dispatch starts again from the same slips: see
// `position_stage_friction`); cleared by `shift`.
const SLIP_HELD_AT_START: u32 = 4u;
// Row blocks (four planes each) and vectors (two each): the partitioned factorisation of the
// constraint system (f, g, d), the spikes of each chunk's first and last rows (sf, sg, sd: see
// `solve_partitioned`), and the right-hand side (rhs in, solution out). The system's own blocks
// are not stored (`assemble_row`).
const R_F: u32 = 0u;
const R_G: u32 = 1u;
const R_SF: u32 = 2u;
const R_SG: u32 = 3u;
const R_D: u32 = 8u;
const R_RHS: u32 = 9u;
const R_SD: u32 = 10u;
const ROW_PLANES: u32 = 22u;

// The plane stride: set from the flag planes' length at the entry point.
var<private> stride: u32;

// Node field f of node k.
fn node2(f: u32, k: u32) -> vec2<f64> {
    let q = 2u * f * stride + k;
    traffic_read(16u);
    return vec2<f64>(nodes[q], nodes[q + stride]);
}

// Its first and second components alone.
fn node_x(f: u32, k: u32) -> f64 {
    traffic_read(8u);
    return nodes[2u * f * stride + k];
}

fn node_y(f: u32, k: u32) -> f64 {
    traffic_read(8u);
    return nodes[(2u * f + 1u) * stride + k];
}

fn set_node2(f: u32, k: u32, v: vec2<f64>) {
    let q = 2u * f * stride + k;
    traffic_write(16u);
    nodes[q] = v.x;
    nodes[q + stride] = v.y;
}

// Scalar plane q of node k.
fn node1(q: u32, k: u32) -> f64 {
    traffic_read(8u);
    return nodes[q * stride + k];
}

fn set_node1(q: u32, k: u32, v: f64) {
    traffic_write(8u);
    nodes[q * stride + k] = v;
}

// Flag plane q of node k.
fn flag(q: u32, k: u32) -> u32 {
    traffic_read(4u);
    return node_flags[q * stride + k];
}

fn set_flag(q: u32, k: u32, v: u32) {
    traffic_write(4u);
    node_flags[q * stride + k] = v;
}

// Row block m of row k.
fn row_m(m: u32, k: u32) -> mat2x2<f64> {
    let q = 4u * m * stride + k;
    traffic_read(32u);
    return mat2x2<f64>(
        vec2<f64>(rows[q], rows[q + stride]),
        vec2<f64>(rows[q + 2u * stride], rows[q + 3u * stride]),
    );
}

fn set_row_m(m: u32, k: u32, a: mat2x2<f64>) {
    let q = 4u * m * stride + k;
    traffic_write(32u);
    rows[q] = a[0].x;
    rows[q + stride] = a[0].y;
    rows[q + 2u * stride] = a[1].x;
    rows[q + 3u * stride] = a[1].y;
}

// Row vector v of row k (R_D, R_RHS, R_SD: planes 2 v, 2 v + 1).
fn row2(v: u32, k: u32) -> vec2<f64> {
    let q = 2u * v * stride + k;
    traffic_read(16u);
    return vec2<f64>(rows[q], rows[q + stride]);
}

fn set_row2(v: u32, k: u32, a: vec2<f64>) {
    let q = 2u * v * stride + k;
    traffic_write(16u);
    rows[q] = a.x;
    rows[q + stride] = a.y;
}

// Mirrors `StepSample` in src/gpu/step.rs (152 bytes): what one step observed at t_obs.
struct StepSample {
    t: f64,
    h: f64,
    p_c: f64,
    s_c: f64,
    t_min: f64,
    t_max: f64,
    energy: f64,
    power: f64,
    fric_power: f64,
    length_residual: f64,
    sum6: f64,
    sum8: f64,
    sum_s: f64,
    theta_max: f64,
    l_straight: f64,
    tip_turn: f64,
    fail_residual: f64,
    newton_iters: u32,
    i_peak: u32,
    flags: u32,
    error: u32,
}

const SAMPLE_PC_VALID: u32 = 1u;
const SAMPLE_CURVATURE: u32 = 2u;
const SAMPLE_WINDOW: u32 = 4u;

@group(0) @binding(0) var<storage, read> params: array<StepParams>;
@group(0) @binding(1) var<storage, read_write> state: array<RunState>;
@group(0) @binding(2) var<storage, read_write> nodes: array<f64>;
@group(0) @binding(3) var<storage, read_write> rows: array<f64>;
// Written only with `StepParams.trace` (the node-by-node tests); one element otherwise.
@group(0) @binding(4) var<storage, read_write> samples: array<StepSample>;
@group(0) @binding(5) var<storage, read_write> books: array<Book>;
@group(0) @binding(6) var<storage, read_write> hist: array<HistRecord>;
@group(0) @binding(7) var<storage, read_write> series: array<f64>;
@group(0) @binding(8) var<storage, read_write> node_flags: array<u32>;

// Rows of red_sum, and the most chunks of the partitioned solve (`MAX_CHUNKS` on the host):
// fixed, so that the workgroup memory stays under 32 KiB at 256 invocations.
const SUM_ROWS: u32 = 64u;
const MAX_CHUNKS: u32 = 64u;

// Reductions. Each invocation puts what it sums in `sums`; `reduce_sums` leaves the totals in
// red_sum[0].
var<workgroup> red_a: array<vec2<f64>, WG>;
var<workgroup> red_sum: array<array<f64, 16>, SUM_ROWS>;
var<private> sums: array<f64, 16>;
var<workgroup> wg_flags: atomic<u32>;
var<workgroup> wg_index: atomic<u32>;
var<workgroup> wg_decision: u32;
// Main contact arc: per-chunk summaries (prefix run, suffix run, best start, best length).
var<workgroup> arc_chunks: array<vec4<u32>, WG>;
var<workgroup> wg_arc: vec2<u32>;
// The main contact arc [start, end) (empty: start = end).
var<workgroup> wg_arc_raw: vec2<u32>;
// The lift-off root (t_lo, 1 where found) for every invocation.
var<workgroup> wg_lo: vec2<f64>;
// Reduced system on the separators (at most MAX_CHUNKS - 1 rows) and its solution.
var<workgroup> red_lower: array<mat2x2<f64>, MAX_CHUNKS>;
var<workgroup> red_diag: array<mat2x2<f64>, MAX_CHUNKS>;
var<workgroup> red_upper: array<mat2x2<f64>, MAX_CHUNKS>;
var<workgroup> red_rhs: array<vec2<f64>, MAX_CHUNKS>;

const FLAG_CHANGED: u32 = 1u;
const FLAG_NON_FINITE: u32 = 2u;
const FLAG_SINGULAR: u32 = 4u;

// Workgroup helpers (no CPU twin): a control barrier, and one that also makes this
// invocation's storage writes visible to the others.
fn wbar() {
    workgroupBarrier();
}

fn sync() {
    storageBarrier();
    wbar();
}

// nalgebra's Mat2::new(a00, a01, a10, a11) (row-major arguments); WGSL matrices are columns.
fn m2(a00: f64, a01: f64, a10: f64, a11: f64) -> mat2x2<f64> {
    return mat2x2<f64>(vec2<f64>(a00, a10), vec2<f64>(a01, a11));
}

// The zero block.
fn zero2() -> mat2x2<f64> {
    return m2(0.0lf, 0.0lf, 0.0lf, 0.0lf);
}

// Inverse of a 2x2 block (the CPU's `try_inverse` of a pivot block, src/cpu/solve.rs); sets
// FLAG_SINGULAR for a zero determinant.
fn inv2(a: mat2x2<f64>) -> mat2x2<f64> {
    let det = a[0][0] * a[1][1] - a[1][0] * a[0][1];
    var r = 0.0lf;
    if abs(det) > 0.0lf {
        r = 1.0lf / det;
    } else {
        atomicOr(&wg_flags, FLAG_SINGULAR);
    }
    return m2(a[1][1] * r, -a[1][0] * r, -a[0][1] * r, a[0][0] * r);
}

// The z component of a x b (`d.x * dv.y - d.y * dv.x` in `Stepper::rotation_rate_max`).
fn cross2(a: vec2<f64>, b: vec2<f64>) -> f64 {
    return a.x * b.y - a.y * b.x;
}

// Twin of `unit` (src/cpu/step.rs).
fn unit(d: vec2<f64>) -> vec2<f64> {
    return d / length(d);
}

// Twin of `turning_angle_chain` (src/events/snap.rs).
fn turning_angle_chain(a: vec2<f64>, b: vec2<f64>, len2: f64) -> f64 {
    let c = cross2(a, b);
    let s = c / len2;
    var th = 0.0lf;
    if abs(s) < SERIES_BELOW && dot(a, b) > 0.0lf {
        let s2 = s * s;
        th = s * (1.0lf + s2 * (1.0lf / 6.0lf + s2 * (3.0lf / 40.0lf + s2 * (5.0lf / 112.0lf + s2 * (35.0lf / 1152.0lf)))));
    } else {
        th = atan2_f64(c, dot(a, b));
    }
    return th;
}

// The componentwise maximum of `v` over the workgroup, for every invocation (a tree in red_a).
fn reduce_max2(lid: u32, v: vec2<f64>) -> vec2<f64> {
    red_a[lid] = v;
    wbar();
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        count_trip();
        if lid < s {
            red_a[lid] = max(red_a[lid], red_a[lid + s]);
        }
        wbar();
    }
    let r = red_a[0];
    wbar();
    return r;
}

// min(a, b) = -max(-a, -b) exactly (negation is exact).
fn reduce_min2(lid: u32, v: vec2<f64>) -> vec2<f64> {
    return -reduce_max2(lid, -v);
}

// Sums the first `m` entries of every invocation's `sums` into red_sum[0]: the first SUM_ROWS
// invocations store theirs, those past them add theirs to row lid % SUM_ROWS one block of
// SUM_ROWS at a time (none at 64 invocations), then a tree over the rows.
fn reduce_sums(lid: u32, m: u32) {
    // Every reader of the last totals is done.
    wbar();
    if lid < SUM_ROWS {
        for (var k = 0u; k < m; k++) {
            count_trip();
            red_sum[lid][k] = sums[k];
        }
    }
    wbar();
    for (var j = 1u; j < WG / SUM_ROWS; j++) {
        count_trip();
        if lid / SUM_ROWS == j {
            for (var k = 0u; k < m; k++) {
                count_trip();
                red_sum[lid - j * SUM_ROWS][k] += sums[k];
            }
        }
        wbar();
    }
    for (var s = SUM_ROWS / 2u; s > 0u; s >>= 1u) {
        count_trip();
        if lid < s {
            for (var k = 0u; k < m; k++) {
                count_trip();
                red_sum[lid][k] += red_sum[lid + s][k];
            }
        }
        wbar();
    }
}

// The pulled end's inverse mass and free downward acceleration (`end_node` of the run's
// params, set at the top of `step`): 0 and 1 for the prescribed drive.
var<private> end_w: f64;
var<private> end_a: f64;

// Twin of `end_node` (src/cpu/step.rs): the pulled end with a falling mass pi1 = mass_ratio,
// as (inverse mass 1 / (1/pi1 + ds/2), free downward acceleration (1/pi1 + g ds/2) / (1/pi1 +
// ds/2)); (0, 1) for the prescribed drive (mass_ratio = 0).
fn end_node(mass_ratio: f64, ds: f64, gravity: f64) -> vec2<f64> {
    var out = vec2<f64>(0.0lf, 1.0lf);
    if mass_ratio > 0.0lf {
        let half = 0.5lf * ds * mass_ratio;
        out = vec2<f64>(mass_ratio / (1.0lf + half), (1.0lf + gravity * half) / (1.0lf + half));
    }
    return out;
}

// Whether the pulled end carries a falling mass (twin of `Stepper::end_is_free`).
fn end_is_free(p: StepParams) -> bool {
    return p.mass_ratio > 0.0lf;
}

// Twin of `Stepper::inv_mass` (src/cpu/step.rs): 1 / node_mass, the end's (`end_w`: 0 when
// prescribed) at the pulled end (node n).
fn inv_mass(i: u32, n: u32, ds: f64) -> f64 {
    let w = select(1.0lf / ds, 1.0lf / (0.5lf * ds), i == 0u);
    return select(w, end_w, i == n);
}

// Twin of `node_mass` (src/cpu/step.rs): ds, half of it at the free end (node 0).
fn node_mass(i: u32, ds: f64) -> f64 {
    return select(ds, 0.5lf * ds, i == 0u);
}

// Whether the run has bending stiffness (`Stepper::bending > 0`, src/cpu/step.rs).
fn bent(p: StepParams) -> bool {
    return WITH_BENDING && p.bending > 0.0lf;
}

// Twin of `angle_gradient` (src/cpu/bending.rs): the discrete curvature k = 2 (a x b) / (ds^2 +
// a . b) of the angle between segments a and b, and dk/da, dk/db. Where the chain folds back
// (ds^2 + a . b <= 0) the CPU step fails non-finite; here the curvature is made infinite
// (1 / 0 at run time), so that the positions it moves are, and the step fails the same way.
struct AngleGradient {
    k: f64,
    dk_da: vec2<f64>,
    dk_db: vec2<f64>,
}

fn angle_gradient(a: vec2<f64>, b: vec2<f64>, ds2: f64) -> AngleGradient {
    let den = ds2 + dot(a, b);
    var inv = 2.0lf / den;
    if !(den > 0.0lf) {
        inv = 1.0lf / (den - den);
    }
    let k = cross2(a, b) * inv;
    let half_k = 0.5lf * k;
    return AngleGradient(
        k,
        inv * (vec2<f64>(b.y, -b.x) - half_k * b),
        inv * (vec2<f64>(-a.y, a.x) - half_k * a),
    );
}

// The angle at node j (joining segments j-1 and j) of the configuration in node field f.
fn angle_at(f: u32, o: u32, j: u32, ds2: f64) -> AngleGradient {
    let x0 = node2(f, o + j);
    return angle_gradient(x0 - node2(f, o + j - 1u), node2(f, o + j + 1u) - x0, ds2);
}

// Twin of `bending_forces` (src/cpu/bending.rs) for node i (0..=n, n the pulled end) of the
// configuration in node field f: the CPU's pass over the angles adds each angle's three terms to
// its nodes; here a node gathers the terms of its three angles (j = i - 1, i, i + 1, those that
// exist: 1 <= j <= n - 1), in the CPU's order, so that the sums are the same.
fn bending_force(f: u32, o: u32, i: u32, n: u32, p: StepParams) -> vec2<f64> {
    let ds2 = p.ds * p.ds;
    let c = p.bending / p.ds;
    var force = vec2<f64>(0.0lf, 0.0lf);
    if i >= 2u {
        let g = angle_at(f, o, i - 1u, ds2);
        force -= (c * g.k) * g.dk_db;
    }
    if i >= 1u && i + 1u <= n {
        let g = angle_at(f, o, i, ds2);
        force -= (c * g.k) * (g.dk_da - g.dk_db);
    }
    if i + 2u <= n {
        let g = angle_at(f, o, i + 1u, ds2);
        force += (c * g.k) * g.dk_da;
    }
    return force;
}

// Twin of one term of `bending_energy` (src/cpu/bending.rs): B / (2 ds) k_j^2 of the angle at
// node j (1..n-1) of the configuration in node field f (infinite where it folds back).
fn bending_energy_at(f: u32, o: u32, j: u32, p: StepParams) -> f64 {
    let x0 = node2(f, o + j);
    let a = x0 - node2(f, o + j - 1u);
    let b = node2(f, o + j + 1u) - x0;
    let den = p.ds * p.ds + dot(a, b);
    var k = 2.0lf * cross2(a, b) / den;
    if !(den > 0.0lf) {
        k = 1.0lf / (den - den);
    }
    return 0.5lf * p.bending / p.ds * (k * k);
}

// Twin of `stiffening` (src/cpu/bending.rs): (1 + k^2/4) (1 + 3 k^2/4), how much stiffer an
// angle of curvature k is than a straight one.
fn stiffening(k: f64) -> f64 {
    let k2 = k * k;
    return (1.0lf + 0.25lf * k2) * (1.0lf + 0.75lf * k2);
}

// Twin of `wave_speed_squared` (src/cpu/bending.rs): the step rule's squared wave speed, the
// tension t_max plus the bending wave's 4 B S / ds^2 with S the state's largest stiffening
// (t_max exactly without bending).
fn wave_speed_squared(t_max: f64, p: StepParams, s: f64) -> f64 {
    var c2 = t_max;
    if bent(p) {
        c2 = t_max + 4.0lf * p.bending * s / (p.ds * p.ds);
    }
    return c2;
}

// The largest stiffening of the angles of the configuration in node field f (1 without
// bending; `Stepper::bend_stiffening`, which the CPU keeps from the bending pass of the state).
// The same value on every invocation.
fn stiffening_max(lid: u32, p: StepParams, f: u32) -> f64 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    var s_loc = 1.0lf;
    if bent(p) {
        for (var j = lid + 1u; j < n; j += WG) {
            count_trip();
            s_loc = max(s_loc, stiffening(angle_at(f, o, j, p.ds * p.ds).k));
        }
    }
    return reduce_max2(lid, vec2<f64>(s_loc, 0.0lf)).x;
}

// The run's pulley friction mu (`StepParams.friction`; 0 in pipelines without friction), set at
// the top of `step`.
var<private> mu_run: f64;

// Whether the run has pulley friction (`Stepper::friction > 0`, src/cpu/step.rs), for a branch
// around a barrier: from the run's params, uniform in WGSL's analysis.
fn friction_on(p: StepParams) -> bool {
    return WITH_FRICTION && p.friction > 0.0lf;
}

// The same, from the private copy, for the node helpers that take no params (never a branch
// around a barrier: WGSL counts a private load as non-uniform).
fn rubbing() -> bool {
    return WITH_FRICTION && mu_run > 0.0lf;
}

// Twin of `tangent` (src/cpu/step.rs): the disk's unit tangent at the unit normal n, turned
// clockwise (the slide from the free side over the top to the pulled side).
fn tangent(nrm: vec2<f64>) -> vec2<f64> {
    return vec2<f64>(nrm.y, -nrm.x);
}

// Twin of `Slip::sign`: the sliding direction s of a node's slip (0 when stuck), from its
// tangential velocity v_t where it slides the way it moves.
fn slip_sign(slip: u32, v_t: f64) -> f64 {
    var s = 0.0lf;
    if slip == SLIP_MOTION {
        s = select(1.0lf, -1.0lf, v_t < 0.0lf);
    } else if slip == SLIP_FORWARD {
        s = 1.0lf;
    } else if slip == SLIP_BACKWARD {
        s = -1.0lf;
    }
    return s;
}

// Twin of `Slip::next`: a slide from motion that ran against its friction sticks; a stuck
// node's forward trial turns backward, then sticks.
fn slip_next(slip: u32) -> u32 {
    return select(SLIP_STUCK, SLIP_BACKWARD, slip == SLIP_FORWARD);
}

// Twin of `Stepper::pinned` of batch node k (not the pulled end): stuck to the pulley in this
// step, held where it is (inverse mass 0, no contact row). False without friction.
fn pinned(k: u32) -> bool {
    return rubbing() && slip_of(k) == SLIP_STUCK;
}

// The SLIP_* value of batch node k (without SLIP_HELD_AT_START).
fn slip_of(k: u32) -> u32 {
    return flag(F_SLIP, k) & 3u;
}

// Sets it, keeping SLIP_HELD_AT_START.
fn set_slip(k: u32, slip: u32) {
    set_flag(F_SLIP, k, (flag(F_SLIP, k) & SLIP_HELD_AT_START) | slip);
}

// Twin of `Stepper::fric` of batch node k, as `Stepper::friction_modes` sets it: the factor
// -mu s of its Coulomb force along the tangent, s from its slip and its tangential velocity at
// x_n (computed where it is read: x and v stay x_n's through the step). 0 without friction.
fn fric_of(k: u32) -> f64 {
    var f = 0.0lf;
    if rubbing() {
        let v_t = dot(node2(N_V, k), tangent(unit(node2(N_X, k))));
        f = -mu_run * slip_sign(slip_of(k), v_t);
    }
    return f;
}

// Twin of `contact_column` (src/cpu/step.rs): the direction of node x's contact force per unit
// normal force, the normal x / |x| and with friction the Coulomb part `fric` along the tangent.
fn contact_column(x: vec2<f64>, fric: f64) -> vec2<f64> {
    return column_at(unit(x), fric);
}

// Twin of `column_at` (src/cpu/step.rs): the contact column at the unit normal nrm, nrm + fric t
// with friction (nrm without).
fn column_at(nrm: vec2<f64>, fric: f64) -> vec2<f64> {
    var c = nrm;
    if rubbing() {
        c = nrm + fric * tangent(nrm);
    }
    return c;
}

// The contact column of batch node k at x_new, from its row direction n_new (`Stepper::n_col`
// of the velocity stage and the constraint accelerations): n_new itself without friction.
fn n_col_new(k: u32) -> vec2<f64> {
    return column_at(node2(N_N_NEW, k), fric_of(k));
}

// Twin of `Stepper::w_eff`: the step's inverse mass of node i of the run at offset o, 0 where
// the node is stuck (`inv_mass` without friction).
fn w_step(o: u32, i: u32, n: u32, ds: f64) -> f64 {
    var w = inv_mass(i, n, ds);
    if i < n && pinned(o + i) {
        w = 0.0lf;
    }
    return w;
}

// e^z - 1 (Rust's `exp_m1`), the friction's term in the arc's pressure law: below ln(2) / 2 in
// magnitude by `exp_f64`'s series without its leading 1 (`exp_series_m1`: no cancellation,
// within a few ulp), elsewhere exp_f64(z) - 1.
fn expm1_f64(z: f64) -> f64 {
    var out = 0.0lf;
    if abs(z) < 0.5lf * LN2 {
        out = exp_series_m1(z);
    } else {
        out = exp_f64(z) - 1.0lf;
    }
    return out;
}

// One block row of the constraint system, as `assemble_row` builds it.
struct BlockRow {
    lower: mat2x2<f64>,
    diag: mat2x2<f64>,
    upper: mat2x2<f64>,
}

// The column directions of node k (its segment's e and, where its contact is active, n) at
// x_n where `cols_old`, at x_new otherwise; zeros past the last segment. Read once per row as a
// chunk's rows are walked (`solve_partitioned` carries them from row to row).
struct Cols {
    e: vec2<f64>,
    nrm: vec2<f64>,
    on: bool,
}

fn cols_of(o: u32, k: u32, n: u32, cols_old: bool) -> Cols {
    let outer = phase;
    phase = PH_ASSEMBLY;
    var c = Cols(vec2<f64>(0.0lf, 0.0lf), vec2<f64>(0.0lf, 0.0lf), false);
    if k < n {
        c.e = col_e(o, k, cols_old);
        c.on = flag(F_ACTIVE, o + k) != 0u;
        if c.on {
            // SHAKE's columns at x_n carry their friction from the warm start (n_old); at
            // x_new it joins the normal here.
            if cols_old {
                c.nrm = node2(N_N_OLD, o + k);
            } else {
                c.nrm = n_col_new(o + k);
            }
        }
    }
    phase = outer;
    return c;
}

// The column direction e of segment k alone (the `e_prev` of the row after it), as assembly
// traffic.
fn col_e(o: u32, k: u32, cols_old: bool) -> vec2<f64> {
    let outer = phase;
    phase = PH_ASSEMBLY;
    let e = node2(select(N_E_NEW, N_E_OLD, cols_old), o + k);
    phase = outer;
    return e;
}

// Twin of `assemble` (src/cpu/step.rs) for row i, built where the solve reads it (the blocks are
// not stored: the node planes they come from are fewer bytes), from the column directions of
// nodes i - 1 (its e, `e_prev`; zero at i = 0), i (`here`) and i + 1 (`next`). `cols_old`
// selects the columns: the old configuration's (SHAKE) or the current one's (velocity stage);
// the rows are always at x_new (the same as the columns without `cols_old`). An inactive
// contact gets the decoupled row `mu_i = value` in full (the CPU keeps only what its scalar
// path reads). Its node loads count as assembly traffic.
fn assemble_row(o: u32, i: u32, n: u32, ds: f64, cols_old: bool, e_prev: vec2<f64>, here: Cols, next: Cols) -> BlockRow {
    let outer = phase;
    phase = PH_ASSEMBLY;
    let w = w_step(o, i, n, ds);
    let w1 = w_step(o, i + 1u, n, ds);
    var er = here.e;
    var nr = here.nrm;
    if cols_old {
        er = node2(N_E_NEW, o + i);
    }
    // The normal row only where the contact is active (with friction the column at x_new is
    // not the row).
    if (cols_old || rubbing()) && here.on {
        nr = node2(N_N_NEW, o + i);
    }
    let e_col_i = here.e;
    let n_col_i = here.nrm;
    let l11 = w * dot(er, e_prev);
    // Both ends held (two stuck nodes, friction only): the row is `lambda_i = rhs`.
    var d11 = -(w + w1) * dot(er, e_col_i);
    if w + w1 == 0.0lf {
        d11 = 1.0lf;
    }
    var u10 = 0.0lf;
    var u11 = 0.0lf;
    if i + 1u < n {
        if next.on {
            u10 = w1 * dot(er, next.nrm);
        }
        u11 = w1 * dot(er, next.e);
    }
    var out = BlockRow(
        m2(0.0lf, 0.0lf, 0.0lf, l11),
        m2(1.0lf, 0.0lf, 0.0lf, d11),
        m2(0.0lf, 0.0lf, u10, u11),
    );
    if here.on {
        out.lower = m2(0.0lf, -w * dot(nr, e_prev), 0.0lf, l11);
        out.diag = m2(w * dot(nr, n_col_i), w * dot(nr, e_col_i), -w * dot(er, n_col_i), d11);
    }
    phase = outer;
    return out;
}

// Rows of chunk c: interior [c B, end), left separator c B - 1 (c > 0), right separator
// (c + 1) B - 1 (c < nc - 1). The host chooses nc and B so that every chunk has interior rows.
fn chunk_end(c: u32, nc: u32, b: u32, n: u32) -> u32 {
    return select((c + 1u) * b - 1u, n, c + 1u == nc);
}

// Twin of `assemble` then `BlockTridiagonal::solve` (src/cpu/step.rs, src/cpu/solve.rs): solves
// the block-tridiagonal system of the rows with their columns at x_new (at x_n where `cols_old`),
// the rhs in R_RHS in and the solution out. Partitioned: see the header; invocations `lid < nc`
// own a chunk each, and each row is assembled where it is eliminated (`assemble_row`). Returns,
// on every invocation, whether a pivot was singular (FLAG_SINGULAR, cleared first; the other
// flags are left as they are).
fn solve_partitioned(lid: u32, p: StepParams, cols_old: bool) -> bool {
    if lid == 0u {
        atomicAnd(&wg_flags, ~FLAG_SINGULAR);
    }
    // No pivot may flag before the clear.
    wbar();
    let outer = phase;
    phase = PH_SOLVE;
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let nc = p.n_chunks;
    let b = p.chunk_rows;
    // Phase A: forward elimination of each chunk's interior rows, carrying the left separator's
    // column: u_i + f_i u_{i+1} + g_i u_left = d_i (f, g, d stored). Then backward, in registers,
    // to the spikes u_i = D_i + G_i u_left + F_i u_right of the chunk's first and last rows
    // (stored in the spike planes for phase B).
    if lid < nc {
        let a0 = lid * b;
        let a1 = chunk_end(lid, nc, b, n);
        // The row before's f, g, d, carried in registers.
        var pf = zero2();
        var pg = zero2();
        var pd = vec2<f64>(0.0lf, 0.0lf);
        // The column directions of the rows before, at and after i.
        var e_prev = vec2<f64>(0.0lf, 0.0lf);
        if a0 > 0u {
            e_prev = col_e(o, a0 - 1u, cols_old);
        }
        var here = cols_of(o, a0, n, cols_old);
        for (var i = a0; i < a1; i++) {
            count_trip();
            let next = cols_of(o, i + 1u, n, cols_old);
            let br = assemble_row(o, i, n, p.ds, cols_old, e_prev, here, next);
            e_prev = here.e;
            here = next;
            let rhs = row2(R_RHS, o + i);
            var piv = br.diag;
            var gt = zero2();
            var r = rhs;
            if i == a0 {
                if lid > 0u {
                    gt = br.lower;
                }
            } else {
                piv = br.diag - br.lower * pf;
                gt = (br.lower * pg) * -1.0lf;
                r = rhs - br.lower * pd;
            }
            let pinv = inv2(piv);
            pf = pinv * br.upper;
            pg = pinv * gt;
            pd = pinv * r;
            set_row_m(R_F, o + i, pf);
            set_row_m(R_G, o + i, pg);
            set_row2(R_D, o + i, pd);
        }
        // The last row's spike, then backward to the first row's.
        let last = a1 - 1u;
        var sf = pf * -1.0lf;
        var sg = pg * -1.0lf;
        var sd = pd;
        set_row_m(R_SF, o + last, sf);
        set_row_m(R_SG, o + last, sg);
        set_row2(R_SD, o + last, sd);
        for (var k = last; k > a0; k--) {
            count_trip();
            let i = k - 1u;
            let rf = row_m(R_F, o + i);
            sd = row2(R_D, o + i) - rf * sd;
            sg = row_m(R_G, o + i) * -1.0lf - rf * sg;
            sf = (rf * sf) * -1.0lf;
        }
        if last > a0 {
            set_row_m(R_SF, o + a0, sf);
            set_row_m(R_SG, o + a0, sg);
            set_row2(R_SD, o + a0, sd);
        }
    }
    sync();
    // Phase B: the reduced row of separator c (between chunks c and c + 1), from the spikes of
    // the rows beside it.
    let ns = nc - 1u;
    if lid < ns {
        let s = (lid + 1u) * b - 1u;
        let e_prev = col_e(o, s - 1u, cols_old);
        let br = assemble_row(o, s, n, p.ds, cols_old, e_prev, cols_of(o, s, n, cols_old), cols_of(o, s + 1u, n, cols_old));
        let k = o + s;
        red_lower[lid] = br.lower * row_m(R_SG, k - 1u);
        red_diag[lid] = br.diag + br.lower * row_m(R_SF, k - 1u) + br.upper * row_m(R_SG, k + 1u);
        red_upper[lid] = br.upper * row_m(R_SF, k + 1u);
        red_rhs[lid] = row2(R_RHS, k) - br.lower * row2(R_SD, k - 1u) - br.upper * row2(R_SD, k + 1u);
    }
    wbar();
    // Phase C: block Thomas on the reduced system by one invocation (upper blocks become the
    // eliminated factors in place, rhs the forward-substituted values).
    if lid == 0u && ns > 0u {
        for (var k = 0u; k < ns; k++) {
            count_trip();
            var piv = red_diag[k];
            var r = red_rhs[k];
            if k > 0u {
                piv = red_diag[k] - red_lower[k] * red_upper[k - 1u];
                r = red_rhs[k] - red_lower[k] * red_rhs[k - 1u];
            }
            let pinv = inv2(piv);
            red_upper[k] = pinv * red_upper[k];
            red_rhs[k] = pinv * r;
        }
        for (var k = ns - 1u; k > 0u; k--) {
            count_trip();
            red_rhs[k - 1u] = red_rhs[k - 1u] - red_upper[k - 1u] * red_rhs[k];
        }
    }
    wbar();
    // Phase D: back-substitution in every chunk from its separators' values,
    // u_i = d_i - f_i u_{i+1} - g_i u_left.
    if lid < nc {
        let a0 = lid * b;
        let a1 = chunk_end(lid, nc, b, n);
        var u_left = vec2<f64>(0.0lf, 0.0lf);
        var u = vec2<f64>(0.0lf, 0.0lf);
        if lid > 0u {
            u_left = red_rhs[lid - 1u];
        }
        if lid + 1u < nc {
            u = red_rhs[lid];
            set_row2(R_RHS, o + a1, u);
        }
        for (var k = a1; k > a0; k--) {
            count_trip();
            let i = k - 1u;
            u = row2(R_D, o + i) - row_m(R_F, o + i) * u - row_m(R_G, o + i) * u_left;
            set_row2(R_RHS, o + i, u);
        }
    }
    sync();
    phase = outer;
    return decide(lid, atomicLoad(&wg_flags) & FLAG_SINGULAR) != 0u;
}

// lid 0 decides, every invocation reads the decision as a uniform value.
fn decide(lid: u32, value: u32) -> u32 {
    wbar();
    if lid == 0u {
        wg_decision = value;
    }
    let v = workgroupUniformLoad(&wg_decision);
    // No invocation may see the next decision's write before every one has read this one.
    wbar();
    return v;
}

// ---------------------------------------------------------------------------------------------
// The phases of one step, in the CPU's order. Every function below that takes `lid` is called
// by all invocations of the workgroup from uniform control flow (most hold barriers); those
// without `lid` hold none: `x_end_at`, `v_end_at` and `free_update` run on every invocation,
// the others on invocation 0.

// What `position_stage` returns: the step's outcome so far, and for its sample the Newton
// iterations, the largest relative length residual reached and the last residual (the failure's
// residual).
struct PositionStage {
    outcome: u32,
    iters: u32,
    length_residual: f64,
    residual: f64,
}

// What `forces_at_t_n` returns: the tension range at t_n (min, max), the largest tension of this
// velocity stage (the next step size follows it), and ERR_NON_FINITE where a force is not finite.
struct Forces {
    t_range: vec2<f64>,
    t_max_vel: f64,
    outcome: u32,
}

// What `pressure_at_c` returns: P_C (on invocation 0) and whether the arc had enough nodes to fit.
struct PressureAtC {
    p_c: f64,
    valid: bool,
}

// What `measure` returns (twin of the `Sample` it makes, src/events/snap.rs): the curvature sums
// sum w kappa^6, sum w kappa^8, sum w kappa^6 sbar, the largest turning angle and its node, the
// straight part's length and the tip's turning.
struct Curvature {
    sum6: f64,
    sum8: f64,
    sum_s: f64,
    theta_max: f64,
    l_straight: f64,
    tip_turn: f64,
    i_peak: u32,
}

// Twin of `Stepper::x_end` (src/cpu/step.rs): the pulled end at time t.
fn x_end_at(p: StepParams, t: f64) -> vec2<f64> {
    return p.x_end0 - vec2<f64>(0.0lf, 0.5lf * t * t);
}

// Twin of `Stepper::v_end`: the pulled end's velocity at time t.
fn v_end_at(t: f64) -> vec2<f64> {
    return vec2<f64>(0.0lf, -t);
}

// Whether the run takes another step in this dispatch: twin of the `while` of `run_scene_full`
// (src/cpu/run.rs; the run has not ended: its status is still RUNNING), with the dispatch's own
// limits: its share of steps, room in the history for this step's two entries and in the series
// buffer for its records (the host reads them back and empties them), and the loop-trip budget.
// The first step of a dispatch always runs; later ones only if a worst-case step still fits the
// budget (the host clamps worst_trips to the budget; a step that ends above it fails in
// `loop_limit_reached`). The count of the busiest invocation decides. Uniform.
fn may_step(lid: u32, r: u32, p: StepParams, written: u32) -> bool {
    var go = 1u;
    if lid == 0u {
        let st = state[r];
        if st.status != RUNNING || written >= p.steps_per_dispatch || st.hist_len + 2u > p.hist_cap {
            go = 0u;
        }
        if st.series_len + p.series_step_words > p.series_cap {
            go = 0u;
        }
    }
    if COUNT_TRIPS {
        let trips = u32(reduce_max2(lid, vec2<f64>(f64(n_trips), 0.0lf)).x);
        if written > 0u && trips > p.trip_budget - p.worst_trips {
            go = 0u;
        }
    }
    return decide(lid, go) != 0u;
}

// Twin of `next_dt` (src/cpu/run.rs), with `Stepper::rotation_rate_max` (src/cpu/step.rs): the
// tension-following CFL step, the rotation limit, the growth limit, and no sliver of a last step
// before t_end. `st0`: the run's state at the step's start. The same value on every invocation.
fn next_dt(lid: u32, p: StepParams, st0: RunState, s: f64) -> f64 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let ds = p.ds;
    var w_loc = 0.0lf;
    for (var k = lid; k < n; k += WG) {
        count_trip();
        let dx = node2(N_X, o + k + 1u) - node2(N_X, o + k);
        let dv = node2(N_V, o + k + 1u) - node2(N_V, o + k);
        w_loc = max(w_loc, abs(cross2(dx, dv)));
    }
    let w_max = reduce_max2(lid, vec2<f64>(w_loc, 0.0lf)).x / (ds * ds);
    var t_max = p.tension_bound;
    if st0.have_force_vel != 0u {
        t_max = st0.tension_max_vel;
    }
    t_max = max(t_max, 1e-300lf);
    var h = p.cfl * ds / sqrt(wave_speed_squared(t_max, p, s));
    if w_max > 0.0lf {
        h = min(h, MAX_ROTATION_PER_STEP / w_max);
    }
    if st0.steps > 0u {
        h = min(h, MAX_DT_GROWTH * st0.h_prev);
    }
    // A fixed step (`numerics.dt`) takes neither the CFL rule nor its limits (computed above
    // all the same: the reduction is uniform control flow).
    if p.dt_fixed > 0.0lf {
        h = p.dt_fixed;
    }
    let left = p.t_end - st0.t;
    if h >= left || left - h < 1e-3lf * h {
        h = left;
    }
    return h;
}

// Twin of `RunRecord::fixed_step_cfl` (src/summary/record.rs), as `run_scene_full` calls it
// before a fixed step `h` from t0: the CFL number c h / ds with the latest largest tension (the
// bound before the first step), its largest value and when it first passed CFL_STABLE_MAX.
fn book_fixed_step(r: u32, p: StepParams, st0: RunState, h: f64, s: f64) {
    var t_max = p.tension_bound;
    if st0.have_force_vel != 0u {
        t_max = st0.tension_max_vel;
    }
    let c = h * sqrt(wave_speed_squared(max(t_max, 0.0lf), p, s)) / p.ds;
    if books[r].fc_max_t < 0.0lf || c > books[r].fc_max {
        books[r].fc_max = c;
        books[r].fc_max_t = st0.t;
    }
    if c > CFL_STABLE_MAX && books[r].fc_over < 0.0lf {
        books[r].fc_over = st0.t;
    }
}

// Twin of `free_update_node` (src/cpu/step.rs): the free (unconstrained) part of the SHAKE
// position stage for one node, x + h v + h^2/2 g with g = (0, -gravity) (`gvec`).
fn free_update(x: vec2<f64>, v: vec2<f64>, h: f64, gvec: vec2<f64>) -> vec2<f64> {
    var xt = x + h * v;
    if WITH_GRAVITY {
        xt += 0.5lf * h * h * gvec;
    }
    return xt;
}

// The start of `Stepper::position_stage`: the free update of every node (into x_tilde), the warm
// start from the previous steps' forces extrapolated linearly in time and the previous active
// set (contact forces only where contact is active), and the pulled end at t1. Returns the
// largest |x_tilde| (at least the radius), the scale of the Newton tolerance.
fn warm_start(lid: u32, p: StepParams, st0: RunState, h: f64, t1: f64) -> f64 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let gvec = vec2<f64>(0.0lf, -p.gravity);
    let x_end = x_end_at(p, t1);
    let scale = 0.5lf * h * h;
    var ratio = 0.0lf;
    if st0.h_prev > 0.0lf {
        ratio = h / st0.h_prev;
    }
    // The pulled end: prescribed at t1, or its free update (held in x_tilde[n]).
    var x_end_t = x_end;
    if end_is_free(p) {
        x_end_t = node2(N_X, o + n) + h * node2(N_V, o + n) + 0.5lf * h * h * vec2<f64>(0.0lf, -end_a);
    }
    var x2_loc = dot(x_end_t, x_end_t);
    // With bending, x_tilde += h^2/2 M^-1 F_bend(x_n) (`Stepper::add_bending`).
    if bent(p) && end_is_free(p) {
        x_end_t += (scale * end_w) * bending_force(N_X, o, n, n, p);
        x2_loc = max(x2_loc, dot(x_end_t, x_end_t));
    }
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let x = node2(N_X, o + i);
        var xt = free_update(x, node2(N_V, o + i), h, gvec);
        x2_loc = max(x2_loc, dot(xt, xt));
        if bent(p) {
            xt += (scale * inv_mass(i, n, p.ds)) * bending_force(N_X, o, i, n, p);
            x2_loc = max(x2_loc, dot(xt, xt));
        }
        // A stuck node stays where it is (after every force of the free update), and has no
        // contact row.
        let held = pinned(o + i);
        if held {
            xt = x;
        }
        set_node2(N_X_TILDE, o + i, xt);
        let f = node2(N_F_POS, o + i);
        var m = scale * (f + ratio * (f - node2(N_F_POS_PREV, o + i)));
        // With friction the stage may be solved again from the same warm start: the forces
        // move on once it is consistent (`position_stage_friction`).
        if !rubbing() {
            set_node2(N_F_POS_PREV, o + i, f);
        }
        let act = select(flag(F_CONTACT, o + i), 0u, held);
        set_flag(F_ACTIVE, o + i, act);
        if act != 0u {
            set_node2(N_N_OLD, o + i, contact_column(x, fric_of(o + i)));
        } else {
            m.x = 0.0lf;
        }
        set_node2(N_MULT, o + i, m);
    }
    let x_scale = max(sqrt(reduce_max2(lid, vec2<f64>(x2_loc, 0.0lf)).x), p.radius);
    if lid == 0u {
        if end_is_free(p) {
            set_node2(N_X_TILDE, o + n, x_end_t);
        } else {
            set_node2(N_X_NEW, o + n, x_end);
        }
    }
    sync();
    return x_scale;
}

// `x_tilde + M^-1 G^T mult` for every dynamic node, x_i = x_tilde_i + w_i (lambda_i e_i -
// lambda_{i-1} e_{i-1} + mu_i n_i): the SHAKE map at the top of each Newton iteration of
// `Stepper::position_stage` (`at_old`: the columns at x_n, e_old and n_old, into x_new), and the
// velocities of `Stepper::velocities_from_multipliers` (the columns at x_{n+1}, e_new and n_new,
// into v_new).
fn from_multipliers(lid: u32, p: StepParams, at_old: bool) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let mult = node2(N_MULT, o + i);
        let f_len = mult.y * node2(select(N_E_NEW, N_E_OLD, at_old), o + i);
        // mu n only where the contact is active (mu = 0 elsewhere).
        var f_con = vec2<f64>(0.0lf, 0.0lf);
        if flag(F_ACTIVE, o + i) != 0u {
            if at_old {
                f_con = mult.x * node2(N_N_OLD, o + i);
            } else {
                f_con = mult.x * n_col_new(o + i);
            }
        }
        var f_prev = vec2<f64>(0.0lf, 0.0lf);
        if i > 0u {
            let e_prev = node2(select(N_E_NEW, N_E_OLD, at_old), o + i - 1u);
            f_prev = node_y(N_MULT, o + i - 1u) * e_prev;
        }
        let moved = node2(N_X_TILDE, o + i) + w_step(o, i, n, p.ds) * (f_len + f_con - f_prev);
        set_node2(select(N_V_NEW, N_X_NEW, at_old), o + i, moved);
    }
    // A falling mass at the pulled end: only the last segment's tension acts on it.
    if end_is_free(p) && lid == 0u {
        let e_last = node2(select(N_E_NEW, N_E_OLD, at_old), o + n - 1u);
        let moved = node2(N_X_TILDE, o + n) - end_w * node_y(N_MULT, o + n - 1u) * e_last;
        set_node2(select(N_V_NEW, N_X_NEW, at_old), o + n, moved);
    }
}

// The SHAKE map of `Stepper::position_stage`: positions from the multipliers.
fn shake_map(lid: u32, p: StepParams) {
    from_multipliers(lid, p, true);
}

// The rest of a Newton iteration's pass in `Stepper::position_stage` (with `projection`: the
// residual pass of `Stepper::fast_projection`): the primal-dual active set (active while
// q_mu - m gap > 0; frozen with `freeze`), the residuals of the lengths and the active contacts
// as the right-hand side, and the row directions of the Jacobian at this iterate (e_new, n_new).
// Sets FLAG_CHANGED and FLAG_NON_FINITE in wg_flags; returns the largest |length residual| and
// |gap| of the workgroup.
fn newton_pass(lid: u32, p: StepParams, freeze: bool, projection: bool) -> vec2<f64> {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let ds = p.ds;
    let rad = p.radius;
    let r2 = rad * rad;
    let inv_ds = 1.0lf / ds;
    let inv_r = 1.0lf / rad;
    let ds2 = ds * ds;
    let half_inv_ds = 0.5lf / ds;
    var res_len = 0.0lf;
    var res_con = 0.0lf;
    var finite = true;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let xi = node2(N_X_NEW, o + i);
        let x_next = node2(N_X_NEW, o + i + 1u);
        let rho2 = dot(xi, xi);
        // mu is 0 on an inactive contact away from the disk (the warm start and the update that
        // followed its release set it to 0): only nodes in or near contact read it.
        var con_res = 0.0lf;
        var act = flag(F_ACTIVE, o + i);
        // A stuck node is held on the disk, outside the active set.
        if act != 0u || (rho2 < r2 && !pinned(o + i)) {
            let mu = node_x(N_MULT, o + i);
            con_res = mu;
            let rho = sqrt(rho2);
            let gap = rho - rad;
            let want = mu - node_mass(i, ds) * gap > 0.0lf;
            // Once frozen, the projection may still release a contact (never take one on): it
            // has no velocity stage to release a pulling one, and releases alone cannot cycle.
            if (!freeze || (projection && !want)) && want != (act != 0u) {
                // SHAKE's columns are at x_n: a contact taken on gets its normal there.
                if want && !projection {
                    set_node2(N_N_OLD, o + i, contact_column(node2(N_X, o + i), fric_of(o + i)));
                }
                act = select(0u, 1u, want);
                set_flag(F_ACTIVE, o + i, act);
                atomicOr(&wg_flags, FLAG_CHANGED);
            }
            if act != 0u {
                set_node2(N_N_NEW, o + i, xi * inv_r);
                con_res = gap;
                res_con = max(res_con, abs(gap));
            }
        }
        let d = x_next - xi;
        set_node2(N_E_NEW, o + i, d * inv_ds);
        // The squared form (|d|^2 - ds^2) / (2 ds), whose gradient is the row d / ds: twin of
        // `length_residual` (src/cpu/step.rs).
        let len_res = (dot(d, d) - ds2) * half_inv_ds;
        res_len = max(res_len, abs(len_res));
        finite = finite && is_finite(len_res) && is_finite(con_res);
        set_row2(R_RHS, o + i, -vec2<f64>(con_res, len_res));
    }
    if !finite {
        atomicOr(&wg_flags, FLAG_NON_FINITE);
    }
    return reduce_max2(lid, vec2<f64>(res_len, res_con));
}

// A Newton iteration's multiplier update (both schemes): mult += d at node k; an inactive
// contact's mu is 0, as the CPU's scalar path leaves it (the decoupled 2x2 row gives
// -mu (d / d), which may miss by an ulp).
fn add_to_mult(k: u32, d: vec2<f64>, on: bool) {
    var m = node2(N_MULT, k) + d;
    if !on {
        m.x = 0.0lf;
    }
    set_node2(N_MULT, k, m);
}

// What a Newton iteration of either scheme does after its pass: 1 where a residual is not
// finite, 2 where the active set held and the residual is within `tol` (converged), 0 to go on.
// The same on every invocation.
fn newton_decision(lid: u32, residual: f64, tol: f64) -> u32 {
    let flags = atomicLoad(&wg_flags);
    var what = 0u;
    if (flags & FLAG_NON_FINITE) != 0u || !is_finite(residual) {
        what = 1u;
    } else if (flags & FLAG_CHANGED) == 0u && residual <= tol {
        what = 2u;
    }
    return decide(lid, what);
}

// Twin of `Stepper::position_stage` (src/cpu/step.rs): SHAKE, Newton on the length and contact
// constraints from the free update and the warm start, up to MAX_NEWTON_ITERS iterations, to the
// round-off tolerance; converged, the position stage's forces f_pos. Newton refactorises at
// every iterate (the CPU reuses its factorisation for chord steps while the active set holds).
fn position_stage(lid: u32, p: StepParams, st0: RunState, h: f64, t1: f64) -> PositionStage {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let inv_ds = 1.0lf / p.ds;
    let scale = 0.5lf * h * h;
    phase = PH_WARM_START;
    let x_scale = warm_start(lid, p, st0, h, t1);
    let tol = NEWTON_EPS_FACTOR * EPS * x_scale / p.ds;
    var out = PositionStage(RUNNING, 0u, 0.0lf, BIG);
    for (var iter = 0u; iter < MAX_NEWTON_ITERS; iter++) {
        count_trip();
        if lid == 0u {
            atomicStore(&wg_flags, 0u);
        }
        phase = PH_SHAKE_MAP;
        shake_map(lid, p);
        sync();
        phase = PH_NEWTON_PASS;
        let res = newton_pass(lid, p, iter >= FREEZE_ACTIVE_SET_AFTER, false);
        out.residual = max(res.x, res.y) * inv_ds;
        let dec = newton_decision(lid, out.residual, tol);
        if dec == 1u {
            out.outcome = ERR_NON_FINITE;
            break;
        }
        if dec == 2u {
            out.iters = iter;
            out.length_residual = res.x * inv_ds;
            // With friction the forces wait for the stage to be consistent
            // (`position_stage_friction`).
            if !rubbing() {
                phase = PH_MULT;
                for (var i = lid; i < n; i += WG) {
                    count_trip();
                    set_node2(N_F_POS, o + i, node2(N_MULT, o + i) / scale);
                }
            }
            break;
        }
        sync();
        if solve_partitioned(lid, p, true) {
            out.outcome = ERR_SINGULAR;
            break;
        }
        phase = PH_MULT;
        for (var i = lid; i < n; i += WG) {
            count_trip();
            add_to_mult(o + i, row2(R_RHS, o + i), flag(F_ACTIVE, o + i) != 0u);
        }
        sync();
        if iter + 1u == MAX_NEWTON_ITERS {
            out.outcome = ERR_NEWTON_STALLED;
        }
    }
    return out;
}

// Twin of `Stepper::position_stage_friction` (src/cpu/step.rs): SHAKE's position stage with
// Coulomb friction on the pulley. Each contact slides with its friction opposing its assumed
// direction, or sticks; after each solve a sliding contact that was on the disk at x_n and whose
// displacement along the tangent opposes its direction moves its slip on (`slip_next`), and the
// stage is solved again from the same warm start. At most 2 n + 1 solves (each moves at least one
// node's slip on, and each node's at most twice); the last is consistent. Then the forces move on
// (f_pos_prev from f_pos, f_pos from the multipliers, the stuck nodes' from `hold_stuck`).
//
// On a software adapter the host bounds a step's loop trips for one solve (`TripTerms`): a further
// solve is taken where the dispatch still has room for a whole worst-case step, or where the step
// is the dispatch's first; otherwise the step is put back (STEP_DEFERRED, its slips as they were
// at its start) and the next dispatch takes it from its start: the same step, the same numbers.
fn position_stage_friction(lid: u32, p: StepParams, st0: RunState, h: f64, t1: f64, written: u32) -> PositionStage {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    // A node stuck at the step's start tries forward; the others slide the way they move.
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let stuck = flag(F_CONTACT, o + i) != 0u && slip_of(o + i) == SLIP_STUCK;
        set_flag(F_SLIP, o + i, select(SLIP_MOTION, SLIP_FORWARD | SLIP_HELD_AT_START, stuck));
    }
    sync();
    var out = PositionStage(RUNNING, 0u, 0.0lf, BIG);
    for (var attempt = 0u; attempt <= 2u * n; attempt++) {
        count_trip();
        if COUNT_TRIPS && attempt > 0u && written > 0u {
            let trips = u32(reduce_max2(lid, vec2<f64>(f64(n_trips), 0.0lf)).x);
            if decide(lid, select(0u, 1u, trips > p.trip_budget - p.worst_trips)) != 0u {
                out.outcome = STEP_DEFERRED;
                for (var i = lid; i < n; i += WG) {
                    count_trip();
                    let held = (flag(F_SLIP, o + i) & SLIP_HELD_AT_START) != 0u;
                    set_flag(F_SLIP, o + i, select(SLIP_MOTION, SLIP_STUCK, held));
                }
                sync();
                break;
            }
        }
        lock_islands(lid, p);
        out = position_stage(lid, p, st0, h, t1);
        if out.outcome != RUNNING {
            break;
        }
        phase = PH_NEWTON_PASS;
        sync();
        if lid == 0u {
            atomicStore(&wg_flags, 0u);
        }
        sync();
        for (var i = lid; i < n; i += WG) {
            count_trip();
            let k = o + i;
            if flag(F_CONTACT, k) != 0u && flag(F_ACTIVE, k) != 0u && !pinned(k) {
                let x = node2(N_X, k);
                let along = dot(node2(N_X_NEW, k) - x, tangent(unit(x)));
                // fric = -mu s: a slide in direction s moves along s.
                if fric_of(k) * along > 0.0lf {
                    set_slip(k, slip_next(slip_of(k)));
                    atomicOr(&wg_flags, FLAG_CHANGED);
                }
            }
        }
        sync();
        if decide(lid, atomicLoad(&wg_flags) & FLAG_CHANGED) == 0u {
            break;
        }
    }
    if out.outcome == RUNNING {
        phase = PH_MULT;
        let scale = 0.5lf * h * h;
        for (var i = lid; i < n; i += WG) {
            count_trip();
            set_node2(N_F_POS_PREV, o + i, node2(N_F_POS, o + i));
            set_node2(N_F_POS, o + i, node2(N_MULT, o + i) / scale);
        }
        sync();
        hold_stuck(lid, p, N_F_POS, false);
    }
    return out;
}

// Twin of `lock_islands` (src/cpu/step.rs), as `Stepper::friction_modes` calls it before each
// solve: every stretch of sliding contacts held at both ends by stuck nodes sticks (its nodes on
// the disk are bound by one constraint more than their coordinates). On invocation 0 over the
// span of the nodes on the disk, at most 2 (last - first + 1) + 1 loop trips.
fn lock_islands(lid: u32, p: StepParams) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let span = span_of(lid, p, false);
    if lid == 0u && span.y >= 0.0lf {
        // The start of the current stretch of sliding contacts, and whether a stuck node
        // precedes it.
        var start = 0u;
        var held_left = false;
        for (var i = u32(span.x); i <= u32(span.y) + 1u && i <= n; i++) {
            count_trip();
            var sliding = false;
            var stuck = false;
            if i < n && flag(F_CONTACT, o + i) != 0u {
                stuck = slip_of(o + i) == SLIP_STUCK;
                sliding = !stuck;
            }
            let before = i > 0u && flag(F_CONTACT, o + i - 1u) != 0u
                && slip_of(o + i - 1u) != SLIP_STUCK;
            if sliding && !before {
                start = i;
                held_left = i > 0u && slip_of(o + i - 1u) == SLIP_STUCK;
            }
            // A stretch start..i ends here: stuck on both sides, it sticks.
            if !sliding && before && stuck && held_left {
                for (var k = start; k < i; k++) {
                    count_trip();
                    set_slip(o + k, SLIP_STUCK);
                }
            }
        }
    }
    sync();
}

// The first and last of the run's nodes 0..n that are on the disk at x_n (`stuck`: that are
// stuck in this step), as (first, last); last < 0 where there is none. The same on every
// invocation.
fn span_of(lid: u32, p: StepParams, stuck: bool) -> vec2<f64> {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    var first = BIG;
    var last = -BIG;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        var here = false;
        if stuck {
            here = pinned(o + i);
        } else {
            here = flag(F_CONTACT, o + i) != 0u;
        }
        if here {
            first = min(first, f64(i));
            last = max(last, f64(i));
        }
    }
    let span = reduce_max2(lid, vec2<f64>(-first, last));
    return vec2<f64>(-span.x, span.y);
}

// Twin of `Stepper::hold_stuck` (src/cpu/step.rs): the forces of the stuck nodes in node field f
// (rows 0..n), at x_n with the tangents e_old (`at_new`: at x_new with e_new): each stuck
// stretch's tensions (`stuck_stretch_tensions`: its ends marked on invocation 0 over the span the
// stuck nodes take, `mark_stuck_stretches`; then each segment's tension, `stuck_stretch_tension`),
// then each stuck node's contact force, the reaction that holds it (`stuck_reaction`).
fn hold_stuck(lid: u32, p: StepParams, f: u32, at_new: bool) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let span = span_of(lid, p, true);
    if lid == 0u && span.y >= 0.0lf {
        mark_stuck_stretches(o, u32(span.x), u32(span.y), n);
    }
    sync();
    for (var k = lid; k + 1u < n; k += WG) {
        count_trip();
        if pinned(o + k) && pinned(o + k + 1u) {
            set_node1(2u * f + 1u, o + k, stuck_stretch_tension(o, f, k));
        }
    }
    sync();
    for (var i = lid; i < n; i += WG) {
        count_trip();
        if pinned(o + i) {
            set_node1(2u * f, o + i, stuck_reaction(p, f, i, n, at_new));
        }
    }
    sync();
}

// The stretches of `stuck_stretch_tensions` (src/cpu/step.rs) among the stuck nodes first..=last
// of the run at offset o: each segment between two stuck nodes gets the first and last stuck
// node of its stretch (in x_tilde, which no stage reads after its forces). Invocation 0; at most
// 2 (last - first + 1) loop trips.
fn mark_stuck_stretches(o: u32, first: u32, last: u32, n: u32) {
    var i0 = first;
    for (var i = first; i <= last; i++) {
        count_trip();
        let here = pinned(o + i);
        if here && (i == first || !pinned(o + i - 1u)) {
            i0 = i;
        }
        // Segments i0..i join two stuck nodes; i0 - 1 and i bound the stretch.
        if here && (i + 1u >= n || !pinned(o + i + 1u)) {
            for (var k = i0; k < i; k++) {
                count_trip();
                set_node2(N_X_TILDE, o + k, vec2<f64>(f64(i0), f64(i)));
            }
        }
    }
}

// Twin of one segment of `stuck_stretch_tensions` (src/cpu/step.rs): the tension (`.y` of node
// field f) of segment k between two stuck nodes, geometric between the tensions of the segments
// that bound its stretch (`mark_stuck_stretches`), linear where one is not positive; `exp_f64` and
// `ln_f64` for the CPU's `powf`. The bounding segments are not in a stretch: no segment reads
// another's result.
fn stuck_stretch_tension(o: u32, f: u32, k: u32) -> f64 {
    let ends = node2(N_X_TILDE, o + k);
    let i0 = u32(ends.x);
    let i1 = u32(ends.y);
    var left = 0.0lf;
    if i0 > 0u {
        left = node_y(f, o + i0 - 1u);
    }
    let right = node_y(f, o + i1);
    let m = f64(i1 - i0 + 1u);
    let u = f64(k - i0 + 1u) / m;
    var t = left + (right - left) * u;
    if left > 0.0lf && right > 0.0lf {
        t = left * exp_f64(u * ln_f64(right / left));
    }
    return t;
}

// Twin of `Stepper::stuck_reaction` (src/cpu/step.rs): the reaction on stuck node i (of the run
// at offset p.offset) that holds it at rest against the tensions in node field f on either side,
// gravity and, with bending, the bending force of the state (`at_new`: of x_new), along its
// normal: its contact force.
fn stuck_reaction(p: StepParams, f: u32, i: u32, n: u32, at_new: bool) -> f64 {
    let o = p.offset;
    let e_f = select(N_E_OLD, N_E_NEW, at_new);
    let x_f = select(N_X, N_X_NEW, at_new);
    var force = node_y(f, o + i) * node2(e_f, o + i);
    if i > 0u {
        force -= node_y(f, o + i - 1u) * node2(e_f, o + i - 1u);
    }
    if bent(p) {
        force += bending_force(x_f, o, i, n, p);
    }
    let weight = vec2<f64>(0.0lf, -p.gravity * node_mass(i, p.ds));
    return -dot(unit(node2(x_f, o + i)), force + weight);
}

// Twin of `Stepper::friction_power` (src/cpu/step.rs): the power of the friction forces the step
// applied at t_n on the chain, sum_i mu_i fric_i (v_i . t_i) over the sliding contacts (mu_i of
// f_work). The same value on every invocation (a tree sum: the CPU's sum in another order).
fn friction_power(lid: u32, p: StepParams) -> f64 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    var pw = 0.0lf;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let k = o + i;
        if flag(F_CONTACT, k) != 0u && !pinned(k) {
            let t = tangent(unit(node2(N_X, k)));
            pw += node_x(N_F_WORK, k) * fric_of(k) * dot(node2(N_V, k), t);
        }
    }
    sums[0] = pw;
    reduce_sums(lid, 1u);
    let out = red_sum[0][0];
    wbar();
    return out;
}

// Twin of `Stepper::velocities_from_multipliers` (src/cpu/step.rs): velocities v_new from
// mult = h/2 Lambda, starting from v_tilde (held in x_tilde); the pulled end's is `v_end`, or
// with a falling mass its own (`from_multipliers`).
fn velocities_from_multipliers(lid: u32, p: StepParams, v_end: vec2<f64>) {
    from_multipliers(lid, p, false);
    if lid == 0u && !end_is_free(p) {
        set_node2(N_V_NEW, p.offset + p.n_nodes - 1u, v_end);
    }
}

// Twin of `Stepper::velocity_stage` (src/cpu/step.rs) up to its forces (`forces_at_t_n`):
// RATTLE's velocity stage, v_tilde = (x_new - x) / h + h/2 g (held in x_tilde), then up to
// MAX_VELOCITY_PASSES solves with rows and columns at x_{n+1}, a contact that pulls released
// between passes. It starts from the position stage's active set, which `contact_new` keeps as
// the contact at t_{n+1} (the CPU's copy in `Stepper::step`). Returns RUNNING or ERR_SINGULAR.
fn velocity_stage(lid: u32, p: StepParams, h: f64, t1: f64) -> u32 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let gvec = vec2<f64>(0.0lf, -p.gravity);
    let v_end = v_end_at(t1);
    var outcome = RUNNING;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        // A stuck node is in contact, outside the active set.
        let held = pinned(o + i);
        set_flag(F_CONTACT_NEW, o + i, select(flag(F_ACTIVE, o + i), 1u, held));
        var vt = (node2(N_X_NEW, o + i) - node2(N_X, o + i)) * (1.0lf / h);
        if WITH_GRAVITY {
            vt += 0.5lf * h * gvec;
        }
        // With bending, v_tilde += h/2 M^-1 F_bend(x_{n+1}).
        if bent(p) {
            vt += (0.5lf * h * inv_mass(i, n, p.ds)) * bending_force(N_X_NEW, o, i, n, p);
        }
        // A stuck node is at rest.
        if held {
            vt = vec2<f64>(0.0lf, 0.0lf);
        }
        set_node2(N_X_TILDE, o + i, vt);
    }
    // The pulled end's v_tilde: its prescribed velocity, or its own with its free acceleration.
    if lid == 0u {
        var vt_end = v_end;
        if end_is_free(p) {
            vt_end = (node2(N_X_NEW, o + n) - node2(N_X, o + n)) * (1.0lf / h)
                + 0.5lf * h * vec2<f64>(0.0lf, -end_a);
            if bent(p) {
                vt_end += (0.5lf * h * end_w) * bending_force(N_X_NEW, o, n, n, p);
            }
        }
        set_node2(N_X_TILDE, o + n, vt_end);
    }
    sync();
    for (var vpass = 0u; vpass < MAX_VELOCITY_PASSES; vpass++) {
        count_trip();
        for (var i = lid; i < n; i += WG) {
            count_trip();
            let vt = node2(N_X_TILDE, o + i);
            let v_next = node2(N_X_TILDE, o + i + 1u);
            var r_con = 0.0lf;
            if flag(F_ACTIVE, o + i) != 0u {
                r_con = dot(node2(N_N_NEW, o + i), vt);
            }
            set_row2(R_RHS, o + i, -vec2<f64>(r_con, dot(node2(N_E_NEW, o + i), v_next - vt)));
        }
        sync();
        if lid == 0u {
            atomicStore(&wg_flags, 0u);
        }
        if solve_partitioned(lid, p, false) {
            outcome = ERR_SINGULAR;
            break;
        }
        for (var i = lid; i < n; i += WG) {
            count_trip();
            set_node2(N_MULT, o + i, row2(R_RHS, o + i));
        }
        sync();
        velocities_from_multipliers(lid, p, v_end);
        if vpass + 1u == MAX_VELOCITY_PASSES {
            break;
        }
        sync();
        // A contact may only push: release pulling ones.
        for (var i = lid; i < n; i += WG) {
            count_trip();
            if flag(F_ACTIVE, o + i) != 0u && node_x(N_MULT, o + i) < 0.0lf {
                set_flag(F_ACTIVE, o + i, 0u);
                atomicOr(&wg_flags, FLAG_CHANGED);
            }
        }
        sync();
        if decide(lid, atomicLoad(&wg_flags) & FLAG_CHANGED) == 0u {
            break;
        }
    }
    sync();
    return outcome;
}

// Twin of `Stepper::fast_projection` (src/cpu/step.rs) up to its forces (`forces_at_t_n`): the
// symplectic Euler free step into x_new, then Newton on the length and contact constraints with
// rows and columns at the iterate (`newton_pass` with `projection`), each iterate moving the
// positions by its multipliers' increments (`projection_move`); the velocities from the
// positions. The pushes an active contact made are summed in x_tilde (the CPU's `push`: no
// velocity stage reads it here).
fn fast_projection(lid: u32, p: StepParams, h: f64, t1: f64) -> PositionStage {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let gvec = vec2<f64>(0.0lf, -p.gravity);
    var x_end = x_end_at(p, t1);
    if end_is_free(p) {
        x_end = node2(N_X, o + n) + h * (node2(N_V, o + n) + h * vec2<f64>(0.0lf, -end_a));
    }
    phase = PH_WARM_START;
    var x2_loc = dot(x_end, x_end);
    // With bending, x* += h^2 M^-1 F_bend(x_n) (`Stepper::add_bending`).
    if bent(p) && end_is_free(p) {
        x_end += (h * h * end_w) * bending_force(N_X, o, n, n, p);
        x2_loc = max(x2_loc, dot(x_end, x_end));
    }
    for (var i = lid; i < n; i += WG) {
        count_trip();
        // Symplectic Euler: the velocity first, then the position with it.
        var vs = node2(N_V, o + i);
        if WITH_GRAVITY {
            vs += h * gvec;
        }
        var xs = node2(N_X, o + i) + h * vs;
        x2_loc = max(x2_loc, dot(xs, xs));
        if bent(p) {
            xs += (h * h * inv_mass(i, n, p.ds)) * bending_force(N_X, o, i, n, p);
            x2_loc = max(x2_loc, dot(xs, xs));
        }
        set_node2(N_X_NEW, o + i, xs);
        set_node2(N_MULT, o + i, vec2<f64>(0.0lf, 0.0lf));
        set_node2(N_X_TILDE, o + i, vec2<f64>(0.0lf, 0.0lf));
        set_flag(F_ACTIVE, o + i, flag(F_CONTACT, o + i));
    }
    let x_scale = max(sqrt(reduce_max2(lid, vec2<f64>(x2_loc, 0.0lf)).x), p.radius);
    if lid == 0u {
        set_node2(N_X_NEW, o + n, x_end);
    }
    sync();
    let inv_ds = 1.0lf / p.ds;
    let tol = NEWTON_EPS_FACTOR * EPS * x_scale / p.ds;
    var out = PositionStage(RUNNING, 0u, 0.0lf, BIG);
    for (var iter = 0u; iter < MAX_NEWTON_ITERS; iter++) {
        count_trip();
        if lid == 0u {
            atomicStore(&wg_flags, 0u);
        }
        wbar();
        phase = PH_NEWTON_PASS;
        let res = newton_pass(lid, p, iter >= FREEZE_ACTIVE_SET_AFTER, true);
        out.residual = max(res.x, res.y) * inv_ds;
        let dec = newton_decision(lid, out.residual, tol);
        if dec == 1u {
            out.outcome = ERR_NON_FINITE;
            break;
        }
        if dec == 2u {
            out.iters = iter;
            out.length_residual = res.x * inv_ds;
            break;
        }
        sync();
        if solve_partitioned(lid, p, false) {
            out.outcome = ERR_SINGULAR;
            break;
        }
        phase = PH_MULT;
        projection_move(lid, p);
        sync();
        if iter + 1u == MAX_NEWTON_ITERS {
            out.outcome = ERR_NEWTON_STALLED;
        }
    }
    if out.outcome == RUNNING {
        phase = PH_VELOCITY;
        let inv_h = 1.0lf / h;
        for (var i = lid; i < n; i += WG) {
            count_trip();
            set_node2(N_V_NEW, o + i, (node2(N_X_NEW, o + i) - node2(N_X, o + i)) * inv_h);
            set_flag(F_CONTACT_NEW, o + i, flag(F_ACTIVE, o + i));
        }
        if lid == 0u {
            if end_is_free(p) {
                set_node2(N_V_NEW, o + n, (node2(N_X_NEW, o + n) - node2(N_X, o + n)) * inv_h);
            } else {
                set_node2(N_V_NEW, o + n, v_end_at(t1));
            }
        }
    }
    sync();
    return out;
}

// The move of a Newton iteration of `Stepper::fast_projection`: x_i += w_i (dlambda_i e_i -
// dlambda_{i-1} e_{i-1} + dmu_i n_i), the multipliers summed; an inactive contact's pushes are
// taken back (its summed multiplier is 0 again: its row was decoupled).
fn projection_move(lid: u32, p: StepParams) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let dl = row2(R_RHS, o + i);
        let f_len = dl.y * node2(N_E_NEW, o + i);
        var f_prev = vec2<f64>(0.0lf, 0.0lf);
        if i > 0u {
            f_prev = row2(R_RHS, o + i - 1u).y * node2(N_E_NEW, o + i - 1u);
        }
        let w = inv_mass(i, n, p.ds);
        var x = node2(N_X_NEW, o + i) + w * (f_len - f_prev);
        let on = flag(F_ACTIVE, o + i) != 0u;
        if on {
            let push = w * dl.x * node2(N_N_NEW, o + i);
            x += push;
            set_node2(N_X_TILDE, o + i, node2(N_X_TILDE, o + i) + push);
        } else {
            let push = node2(N_X_TILDE, o + i);
            if push.x != 0.0lf || push.y != 0.0lf {
                x -= push;
                set_node2(N_X_TILDE, o + i, vec2<f64>(0.0lf, 0.0lf));
            }
        }
        set_node2(N_X_NEW, o + i, x);
        add_to_mult(o + i, dl, on);
    }
    // A falling mass at the pulled end: moved by the last segment's increment alone.
    if end_is_free(p) && lid == 0u {
        let f_prev = row2(R_RHS, o + n - 1u).y * node2(N_E_NEW, o + n - 1u);
        set_node2(N_X_NEW, o + n, node2(N_X_NEW, o + n) - end_w * f_prev);
    }
}

// The end of `Stepper::velocity_stage` (src/cpu/step.rs): the forces the steps applied at t_n
// (f_work, the mean of the last velocity stage's and this position stage's; the position stage's
// alone at the first step), this velocity stage's forces f_vel = mult / (h/2), and the tension
// range at t_n of the state's constraint forces f_obs. With fast projection, the end of
// `Stepper::fast_projection`: f_vel = mult / h^2 (the summed multipliers, at t_{n+1}), and f_work
// the previous step's (this one's at the first step).
fn forces_at_t_n(lid: u32, p: StepParams, st0: RunState, h: f64) -> Forces {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let fast = p.scheme == SCHEME_FAST_PROJECTION;
    var inv_scale = 1.0lf / (0.5lf * h);
    if fast {
        inv_scale = 1.0lf / (h * h);
    }
    var finite = true;
    var tmin = BIG;
    var tmax = -BIG;
    var t_max_vel = 0.0lf;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let f = node2(N_MULT, o + i) * inv_scale;
        var f_work = f;
        if fast {
            if st0.have_force_vel != 0u {
                f_work = node2(N_F_VEL, o + i);
            }
        } else {
            let f_pos = node2(N_F_POS, o + i);
            f_work = f_pos;
            if st0.have_force_vel != 0u {
                f_work = 0.5lf * (node2(N_F_VEL, o + i) + f_pos);
            }
        }
        set_node2(N_F_WORK, o + i, f_work);
        let t_obs = node_y(N_F_OBS, o + i);
        tmin = min(tmin, t_obs);
        tmax = max(tmax, t_obs);
        finite = finite && is_finite(f.x) && is_finite(f.y);
        t_max_vel = max(t_max_vel, f.y);
        set_node2(N_F_VEL, o + i, f);
    }
    let mn = reduce_min2(lid, vec2<f64>(tmin, select(-1.0lf, 1.0lf, finite)));
    let mx = reduce_max2(lid, vec2<f64>(tmax, t_max_vel));
    var out = Forces(vec2<f64>(mn.x, mx.x), mx.y, RUNNING);
    if decide(lid, select(0u, 1u, mn.y < 0.0lf)) != 0u {
        out.outcome = ERR_NON_FINITE;
    }
    sync();
    if friction_on(p) && out.outcome == RUNNING {
        hold_stuck(lid, p, N_F_VEL, true);
    }
    return out;
}

// Twin of `Stepper::tension_window` (src/cpu/step.rs): books the forces the steps applied at t_n
// over the step h into the tension window, and closes it once it is TENSION_WINDOW ds long.
// Returns (smallest, largest mean tension of the window, 1) where it closed, (BIG, -BIG, 0)
// where it stays open.
fn tension_window(lid: u32, r: u32, p: StepParams, h: f64) -> vec3<f64> {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let dur = books[r].w_dur + h;
    let close = dur >= TENSION_WINDOW * p.ds;
    let inv_dur = 1.0lf / dur;
    var tmin = BIG;
    var tmax = -BIG;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let a = node1(S_W_ACC, o + i) + h * node_y(N_F_WORK, o + i);
        if close {
            tmin = min(tmin, a * inv_dur);
            tmax = max(tmax, a * inv_dur);
            set_node1(S_W_ACC, o + i, 0.0lf);
        } else {
            set_node1(S_W_ACC, o + i, a);
        }
    }
    let mx = reduce_max2(lid, vec2<f64>(-tmin, tmax));
    if lid == 0u {
        books[r].w_dur = select(dur, 0.0lf, close);
    }
    return vec3<f64>(-mx.x, mx.y, select(0.0lf, 1.0lf, close));
}

// Twin of `Stepper::acceleration_forces` (src/cpu/step.rs) at the state the step reached: the
// multipliers for which its constraint accelerations vanish (the length constraints
// e . (a_{k+1} - a_k) = -(|dv|^2 - (e . dv)^2) / ds, the active contacts
// n . a = -(|v|^2 - (n . v)^2) / R, gravity on the dynamic nodes and the pulled end's prescribed
// acceleration) into f_next, rows and columns at x_new. The contacts are the velocity stage's
// last active set; a contact that would pull is released and the system solved again, pass by
// pass as in the velocity stage (the CPU reuses the velocity stage's factorisation for the first
// pass; the kernel assembles and solves each).
fn acceleration_forces(lid: u32, p: StepParams) -> u32 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let inv_ds = 1.0lf / p.ds;
    let inv_r = 1.0lf / p.radius;
    var g = vec2<f64>(0.0lf, 0.0lf);
    if WITH_GRAVITY {
        g = vec2<f64>(0.0lf, -p.gravity);
    }
    let a_end = vec2<f64>(0.0lf, -end_a);
    var outcome = RUNNING;
    for (var apass = 0u; apass < MAX_VELOCITY_PASSES; apass++) {
        count_trip();
        for (var i = lid; i < n; i += WG) {
            count_trip();
            let v = node2(N_V_NEW, o + i);
            let e = node2(N_E_NEW, o + i);
            let dv = node2(N_V_NEW, o + i + 1u) - v;
            let e_dv = dot(e, dv);
            let a_next = select(g, a_end, i + 1u == n);
            let r_len = (dot(dv, dv) - e_dv * e_dv) * inv_ds + dot(e, a_next - g);
            var r_con = 0.0lf;
            if flag(F_ACTIVE, o + i) != 0u {
                let nrm = node2(N_X_NEW, o + i) * inv_r;
                set_node2(N_N_NEW, o + i, nrm);
                let n_v = dot(nrm, v);
                r_con = (dot(v, v) - n_v * n_v) * inv_r + dot(nrm, g);
            }
            var rhs = -vec2<f64>(r_con, r_len);
            // The bending accelerations M^-1 F_bend join a0 (the prescribed end's inverse mass
            // is 0; a stuck node's is 0 too).
            if bent(p) {
                let a_here = w_step(o, i, n, p.ds) * bending_force(N_X_NEW, o, i, n, p);
                let a_next = w_step(o, i + 1u, n, p.ds) * bending_force(N_X_NEW, o, i + 1u, n, p);
                var con = 0.0lf;
                if flag(F_ACTIVE, o + i) != 0u {
                    con = dot(node2(N_N_NEW, o + i), a_here);
                }
                rhs -= vec2<f64>(con, dot(e, a_next - a_here));
            }
            // A stuck node does not accelerate: its a0 is 0, not g (the rows above took g).
            if rubbing() {
                if pinned(o + i) {
                    rhs.y -= dot(e, g);
                }
                if i + 1u < n && pinned(o + i + 1u) {
                    rhs.y += dot(e, g);
                }
            }
            set_row2(R_RHS, o + i, rhs);
        }
        sync();
        if lid == 0u {
            atomicStore(&wg_flags, 0u);
        }
        if solve_partitioned(lid, p, false) {
            outcome = ERR_SINGULAR;
            break;
        }
        if apass + 1u == MAX_VELOCITY_PASSES {
            break;
        }
        // A contact may only push: release pulling ones.
        for (var i = lid; i < n; i += WG) {
            count_trip();
            if flag(F_ACTIVE, o + i) != 0u && row2(R_RHS, o + i).x < 0.0lf {
                set_flag(F_ACTIVE, o + i, 0u);
                atomicOr(&wg_flags, FLAG_CHANGED);
            }
        }
        sync();
        if decide(lid, atomicLoad(&wg_flags) & FLAG_CHANGED) == 0u {
            break;
        }
    }
    if outcome == RUNNING {
        var finite = true;
        for (var i = lid; i < n; i += WG) {
            count_trip();
            let f = row2(R_RHS, o + i);
            finite = finite && is_finite(f.x) && is_finite(f.y);
            set_node2(N_F_NEXT, o + i, f);
        }
        let fin = reduce_min2(lid, vec2<f64>(select(-1.0lf, 1.0lf, finite), 0.0lf));
        if decide(lid, select(0u, 1u, fin.x < 0.0lf)) != 0u {
            outcome = ERR_NON_FINITE;
        }
    }
    sync();
    if friction_on(p) && outcome == RUNNING {
        hold_stuck(lid, p, N_F_NEXT, true);
    }
    return outcome;
}

// Twin of `RunRecord::step_failed` (src/summary/record.rs) for a failed stage: the CPU breaks before
// observing, so the run ends at t0 with the failure `outcome` and its residual (the trace's
// sample, `written` of this dispatch, carries only the failure). Invocation 0.
fn step_failed(r: u32, p: StepParams, written: u32, t0: f64, h: f64, outcome: u32, residual: f64) {
    if p.trace != 0u {
        let k = p.sample_offset + written;
        samples[k].t = t0;
        samples[k].h = h;
        samples[k].error = outcome;
        samples[k].fail_residual = residual;
        samples[k].flags = 0u;
    }
    state[r].status = outcome;
    state[r].fail_residual = residual;
}

// Twin of `energy_of` (src/cpu/run.rs): the kinetic and gravitational energy of the dynamic nodes at
// the observation (the pulled end is the drive's, prescribed or the falling mass). The same loop marks in wg_index the first segment j (from the free end) with
// y_j < 0 <= y_{j+1}, the crossing `hanging_length` and `arch` start from (0xffffffff: none).
fn energy_of(lid: u32, p: StepParams) -> f64 {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    if lid == 0u {
        atomicStore(&wg_index, 0xffffffffu);
    }
    wbar();
    var energy = 0.0lf;
    for (var i = lid; i < n; i += WG) {
        count_trip();
        let v = node2(N_V, o + i);
        let y = node_y(N_X, o + i);
        var e = 0.5lf * dot(v, v);
        if WITH_GRAVITY {
            e += p.gravity * y;
        }
        energy += node_mass(i, p.ds) * e;
        // With bending, the bending energy of the angle at node i.
        if bent(p) && i >= 1u {
            energy += bending_energy_at(N_X, o, i, p);
        }
        if y < 0.0lf && node_y(N_X, o + i + 1u) >= 0.0lf {
            atomicMin(&wg_index, i);
        }
    }
    sums[0] = energy;
    reduce_sums(lid, 1u);
    return red_sum[0][0];
}

// Twin of `main_arc` and `main_arc_interior` (src/events/liftoff.rs): the longest run of nodes in
// contact (the first on a tie). Each invocation summarises its chunk of cs nodes (prefix run,
// suffix run, longest run inside: arc_chunks), invocation 0 combines the summaries in order of
// their start. Leaves the arc [start, end) in wg_arc_raw and returns its interior without
// `arc_skip` nodes at each end (wg_arc; empty: start >= end).
fn main_arc(lid: u32, p: StepParams) -> vec2<u32> {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let cs = (n + WG - 1u) / WG;
    let a0 = min(lid * cs, n);
    let a1 = min(a0 + cs, n);
    var pre = 0u;
    var in_pre = true;
    var run_start = 0u;
    var run_on = false;
    var best_s = 0u;
    var best_l = 0u;
    // No `continue` here: lavapipe mishandled divergent `continue` in this kernel (lanes lost
    // for the rest of the dispatch).
    for (var i = a0; i < a1; i++) {
        count_trip();
        let on = flag(F_CONTACT, o + i) != 0u;
        if in_pre {
            if on {
                pre += 1u;
            } else {
                in_pre = false;
            }
        } else if on && !run_on {
            run_on = true;
            run_start = i;
        } else if !on && run_on {
            run_on = false;
            if i - run_start > best_l {
                best_l = i - run_start;
                best_s = run_start;
            }
        }
    }
    var suf = 0u;
    if run_on {
        suf = a1 - run_start;
    }
    // pre == a1 - a0 (and a1 > a0) marks a chunk in contact throughout.
    arc_chunks[lid] = vec4<u32>(pre, suf, best_s, best_l);
    wbar();
    if lid == 0u {
        // Runs in order of their start, the first longest kept.
        var open = false;
        var open_s = 0u;
        var bs = 0u;
        var bl = 0u;
        for (var c = 0u; c < WG; c++) {
            count_trip();
            let c0 = min(c * cs, n);
            let c1 = min(c0 + cs, n);
            let s = arc_chunks[c];
            if c1 == c0 {
                // An empty chunk (past the last node): nothing to combine.
            } else if s.x == c1 - c0 {
                // In contact throughout: the open run goes on (or starts here).
                if !open {
                    open = true;
                    open_s = c0;
                }
            } else {
                if open || s.x > 0u {
                    let st = select(c0, open_s, open);
                    if c0 + s.x - st > bl {
                        bl = c0 + s.x - st;
                        bs = st;
                    }
                    open = false;
                }
                if s.w > bl {
                    bl = s.w;
                    bs = s.z;
                }
                if s.y > 0u {
                    open = true;
                    open_s = c1 - s.y;
                }
            }
        }
        if open && n - open_s > bl {
            bl = n - open_s;
            bs = open_s;
        }
        wg_arc = vec2<u32>(bs + p.arc_skip, select(0u, bs + bl - p.arc_skip, bs + bl >= p.arc_skip));
        wg_arc_raw = vec2<u32>(bs, bs + bl);
    }
    return workgroupUniformLoad(&wg_arc);
}

// Twin of `LiftOffDetector::pressure_at_c` (src/events/liftoff.rs): the pressure of the main
// arc's interior `arc` extrapolated to psi = 0, from the least-squares fit of mu / ds against
// the basis (1, psi, sin psi, cos psi) with gravity, (1, psi) without; not valid where the arc
// has too few nodes. The normal equations are summed strided and then a tree (red_sum), and
// solved by invocation 0 (the only one that has p_C).
fn pressure_at_c(lid: u32, p: StepParams, arc: vec2<u32>) -> PressureAtC {
    let o = p.offset;
    let ds = p.ds;
    let basis = select(2u, 4u, WITH_GRAVITY && p.with_gravity != 0u);
    var out = PressureAtC(0.0lf, false);
    if arc.y > arc.x && arc.y - arc.x >= basis + MIN_EXTRA_FIT_NODES {
        // Angle travelled from C of the first fitted node; the others follow by dtheta.
        let p0 = node2(N_X, o + arc.x);
        var phi = atan2_f64(p0.y, p0.x);
        if phi < 0.0lf {
            phi += 2.0lf * PI;
        }
        let psi0 = PI - phi;
        let rp = length(p0);
        let s0 = p0.y / rp;
        let c0 = -p0.x / rp;
        // Normal equations of the basis (1, psi, sin psi, cos psi), in scalars (no
        // function-local arrays live in this loop).
        var s11 = 0.0lf;
        var s1p = 0.0lf;
        var s1s = 0.0lf;
        var s1c = 0.0lf;
        var spp = 0.0lf;
        var sps = 0.0lf;
        var spc = 0.0lf;
        var sss = 0.0lf;
        var ssc = 0.0lf;
        var scc = 0.0lf;
        var b1 = 0.0lf;
        var bp = 0.0lf;
        var bs = 0.0lf;
        var bc = 0.0lf;
        for (var i = arc.x + lid; i < arc.y; i += WG) {
            count_trip();
            let k = i - arc.x;
            let rot = node2(N_ROT, o + k);
            var psi = psi0 + f64(k) * p.dtheta;
            // With friction the term in psi is (e^(mu psi) - 1) / mu.
            if rubbing() {
                let z = mu_run * psi;
                if z != 0.0lf {
                    psi = expm1_f64(z) / mu_run;
                }
            }
            let sn = s0 * rot.x + c0 * rot.y;
            let cn = c0 * rot.x - s0 * rot.y;
            let b = node_x(N_F_WORK, o + i) / ds;
            s11 += 1.0lf;
            s1p += psi;
            s1s += sn;
            s1c += cn;
            spp += psi * psi;
            sps += psi * sn;
            spc += psi * cn;
            sss += sn * sn;
            ssc += sn * cn;
            scc += cn * cn;
            b1 += b;
            bp += psi * b;
            bs += sn * b;
            bc += cn * b;
        }
        // Packed upper triangle, row by row, then the right-hand side at 10 (`lsq_solve`).
        if basis == 4u {
            sums[0] = s11;
            sums[1] = s1p;
            sums[2] = s1s;
            sums[3] = s1c;
            sums[4] = spp;
            sums[5] = sps;
            sums[6] = spc;
            sums[7] = sss;
            sums[8] = ssc;
            sums[9] = scc;
        } else {
            sums[0] = s11;
            sums[1] = s1p;
            sums[2] = spp;
        }
        sums[10] = b1;
        sums[11] = bp;
        sums[12] = bs;
        sums[13] = bc;
        reduce_sums(lid, 14u);
        if lid == 0u {
            out.p_c = arc_fit_solve(basis);
        }
        out.valid = true;
    }
    return out;
}

// The packed normal equations that `reduce_sums` left in red_sum[0] (`lsq_solve`'s layout).
fn reduced_normal_equations() -> array<f64, 14> {
    let e = red_sum[0];
    return array<f64, 14>(
        e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], e[9], e[10], e[11], e[12], e[13],
    );
}

// The arc pressure fit (m = 2 or 4 unknowns): p_C, or a value `is_finite` rejects where
// singular.
fn arc_fit_solve(m: u32) -> f64 {
    let c = lsq_solve(reduced_normal_equations(), m);
    var p_c = select(c.x[0], c.x[0] + c.x[3], m == 4u);
    if c.singular {
        p_c = 2.0lf * BIG;
    }
    return p_c;
}

// Twin of `LiftOffDetector::hanging_length` (src/events/liftoff.rs): the material coordinate
// where the free side crosses y = 0, from the crossing `energy_of` found (the first segment
// where there is none). Invocation 0.
fn hanging_length(p: StepParams) -> f64 {
    let o = p.offset;
    var j = atomicLoad(&wg_index);
    if j == 0xffffffffu {
        j = 0u;
    }
    let ya = node_y(N_X, o + j);
    let yb = node_y(N_X, o + j + 1u);
    var frac = 0.0lf;
    if yb > ya {
        frac = clamp(-ya / (yb - ya), 0.0lf, 1.0lf);
    }
    return (f64(j) + frac) * p.ds;
}

// Twin of `arch` (src/events/arch.rs): C where the free side first crosses y = 0 below the main
// arc's first node C* (the arc `main_arc` left in wg_arc_raw), as (Delta s, theta*, Delta L, 1),
// or zeros without an arc or without such a crossing. Invocation 0.
fn arch(p: StepParams) -> vec4<f64> {
    let o = p.offset;
    let arc_raw = wg_arc_raw;
    let j0 = atomicLoad(&wg_index);
    var out = vec4<f64>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
    if arc_raw.y > arc_raw.x && j0 < arc_raw.x {
        let ya0 = node_y(N_X, o + j0);
        let yb0 = node_y(N_X, o + j0 + 1u);
        let s_c0 = (f64(j0) + (-ya0 / (yb0 - ya0))) * p.ds;
        let pc = node2(N_X, o + arc_raw.x);
        var phi = atan2_f64(pc.y, pc.x);
        if phi < 0.0lf {
            phi += 2.0lf * PI;
        }
        let theta_star = PI - phi;
        let delta_s = f64(arc_raw.x) * p.ds - s_c0;
        out = vec4<f64>(delta_s, theta_star, delta_s - p.radius * theta_star, 1.0lf);
    }
    return out;
}

// Twin of `LiftOffDetector::observe_sample` (src/events/liftoff.rs) for the watch's state: while
// it watches (`lo_state`), a sample without an arc to fit (or with a P_C that is not finite)
// ends the watch (LO_GAVE_UP), one whose P_C went negative lifts off (LO_LIFTED). Returns whether
// the sample's P_C is valid. Invocation 0.
fn observe_sample(r: u32, lo_state: u32, pc: PressureAtC) -> bool {
    var valid = pc.valid;
    if lo_state == LO_WATCHING {
        var lo_next = lo_state;
        if !valid || !is_finite(pc.p_c) {
            lo_next = LO_GAVE_UP;
            valid = false;
        } else if pc.p_c < 0.0lf {
            lo_next = LO_LIFTED;
        }
        state[r].lo_state = lo_next;
    }
    return valid;
}

// Twin of `SnapDetector::measure` (src/events/snap.rs): the curvature of the free side (nodes
// 1..=n_free; kappa_i = theta_i / ds, trapezoid weights), its largest turning angle (the first
// node on a tie), the tip's turning, and the straight part: the peak's node, walking back, to
// the first node turning less than STRAIGHT_FRACTION of the peak's angle (here the largest node
// below the peak turning less, in wg_index). Leaves |theta_i| in the nodes (theta_abs).
fn measure(lid: u32, p: StepParams) -> Curvature {
    let o = p.offset;
    let ds = p.ds;
    let ns = min(p.n_free, p.n_nodes - 2u);
    let len2 = ds * ds;
    var sum6 = 0.0lf;
    var sum8 = 0.0lf;
    var sum_s = 0.0lf;
    var tip_turn = 0.0lf;
    var tm = 0.0lf;
    var ip = 1u;
    for (var i = 1u + lid; i <= ns; i += WG) {
        count_trip();
        let xi = node2(N_X, o + i);
        let prev = xi - node2(N_X, o + i - 1u);
        let next = node2(N_X, o + i + 1u) - xi;
        let th = turning_angle_chain(prev, next, len2);
        let w = select(ds, 0.5lf * ds, i == ns);
        let k2 = (th / ds) * (th / ds);
        let k6 = k2 * k2 * k2;
        sum6 += w * k6;
        sum8 += w * k6 * k2;
        sum_s += w * k6 * (f64(i) * ds);
        if i <= p.tip_nodes {
            tip_turn += th;
        }
        if abs(th) > tm {
            tm = abs(th);
            ip = i;
        }
        set_node1(S_THETA_ABS, o + i, abs(th));
    }
    sums[0] = sum6;
    sums[1] = sum8;
    sums[2] = sum_s;
    sums[3] = tip_turn;
    reduce_sums(lid, 4u);
    var c: Curvature;
    c.sum6 = red_sum[0][0];
    c.sum8 = red_sum[0][1];
    c.sum_s = red_sum[0][2];
    c.tip_turn = red_sum[0][3];
    // Largest angle, the first node on a tie (each invocation keeps its first).
    c.theta_max = reduce_max2(lid, vec2<f64>(tm, 0.0lf)).x;
    let ipk = reduce_min2(lid, vec2<f64>(select(BIG, f64(ip), tm == c.theta_max), 0.0lf)).x;
    c.i_peak = u32(ipk);
    if lid == 0u {
        atomicStore(&wg_index, 1u);
    }
    sync();
    let thr = STRAIGHT_FRACTION * c.theta_max;
    for (var i = 2u + lid; i <= c.i_peak; i += WG) {
        count_trip();
        if node1(S_THETA_ABS, o + i) < thr {
            atomicMax(&wg_index, i);
        }
    }
    wbar();
    c.l_straight = f64(atomicLoad(&wg_index)) * ds;
    return c;
}

// A step that ran into the software adapter's loop limit (or would, in what is left of it) is
// not to be trusted: it is reported as failed (ERR_LOOP_LIMIT), like any failed step, and not
// taken. What is left of the step after this check: the series (at most 3 cs + 3 strided trips
// and a 13-trip reduction), the lift-off fit (two strided loops over the history, two reductions
// of 104 and 13 trips, the 41-trip solve) and the shift (cs + 1), with 32 to spare; past 64
// invocations the three reductions' folds, 19 trips per block of 64 (TAIL_FOLD_TRIPS keeps 5
// to spare): STEP_TAIL_TRIPS + TAIL_FOLD_TRIPS (WG / 64 - 1) + 4 cs + 2 hist_cap / WG in all
// (`worst_step_trips`, host); with a falling mass the clock's trips besides. Uniform.
fn loop_limit_reached(lid: u32, r: u32, p: StepParams, written: u32, t0: f64, h: f64) -> bool {
    var reached = false;
    if COUNT_TRIPS {
        let cs = (p.n_nodes - 1u + WG - 1u) / WG;
        let trips_now = u32(reduce_max2(lid, vec2<f64>(f64(n_trips), 0.0lf)).x);
        let folds = TAIL_FOLD_TRIPS * (WG / SUM_ROWS - 1u);
        var trips_left = STEP_TAIL_TRIPS + folds + 4u * cs + 2u * (p.hist_cap / WG);
        if end_is_free(p) {
            trips_left += CLOCK_FIT_TRIPS + CLOCK_TRIPS * (p.hist_cap / WG + 1u);
        }
        reached = decide(lid, select(0u, 1u, trips_now + trips_left >= p.trip_budget)) != 0u;
    }
    if reached && lid == 0u {
        if p.trace != 0u {
            let k = p.sample_offset + written;
            samples[k].t = t0;
            samples[k].h = h;
            samples[k].error = ERR_LOOP_LIMIT;
            samples[k].fail_residual = 0.0lf;
            samples[k].flags = 0u;
        }
        state[r].status = ERR_LOOP_LIMIT;
    }
    return reached;
}

// Twin of `SeriesRecorder::observe` (src/events/series.rs): the shape snapshot, the collapse
// profile and the scalar sample this observation (at t0) is due for, appended to the run's
// series buffer. `curv`: the curvature (`measure`, where a series needs it); `arch`: Delta s,
// theta*, Delta L, 1 where found (invocation 0).
fn record_series(
    lid: u32,
    r: u32,
    p: StepParams,
    t0: f64,
    curv: Curvature,
    lifted: bool,
    arch: vec4<f64>,
    tension_max: f64,
) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    sync();
    let shape = decide(lid, select(0u, 1u, (p.series & SERIES_SHAPE) != 0u && t0 >= books[r].next_shape));
    if shape != 0u {
        let base = p.series_offset + decide(lid, state[r].series_len);
        for (var i = lid; i <= n; i += WG) {
            count_trip();
            let x = node2(N_X, o + i);
            series[base + 2u + 2u * i] = x.x;
            series[base + 3u + 2u * i] = x.y;
        }
        if lid == 0u {
            series[base] = f64(SER_SHAPE);
            series[base + 1u] = t0;
            state[r].series_len += 2u + 2u * (n + 1u);
            books[r].next_shape = t0 + p.shape_interval;
        }
        sync();
    }
    // Collapse profiles at COLLAPSE_AT = 0.25, 0.5, 1 of THETA_RESOLVED, one per observation.
    var c_due = 0u;
    if lid == 0u {
        let k = books[r].next_collapse;
        let at = select(select(1.0lf, 0.5lf, k == 1u), 0.25lf, k == 0u);
        if (p.series & SERIES_COLLAPSE) != 0u && lifted && k < 3u && curv.theta_max >= at * THETA_RESOLVED {
            c_due = 1u;
        }
    }
    if decide(lid, c_due) != 0u {
        let base = p.series_offset + decide(lid, state[r].series_len);
        let ns = min(p.n_free, p.n_nodes - 2u);
        for (var i = 1u + lid; i <= ns; i += WG) {
            count_trip();
            series[base + 3u + i] = node1(S_THETA_ABS, o + i);
        }
        if lid == 0u {
            series[base] = f64(SER_COLLAPSE);
            series[base + 1u] = t0;
            series[base + 2u] = curv.sum6;
            series[base + 3u] = curv.sum_s;
            state[r].series_len += 4u + ns;
            books[r].next_collapse += 1u;
        }
        sync();
    }
    let scalar = decide(lid, select(0u, 1u, (p.series & SERIES_SCALARS) != 0u && t0 >= books[r].next_sample));
    if scalar != 0u {
        // Mean speed of the nodes of the straight free-end part.
        var v_hang = 0.0lf;
        if (p.series & SERIES_V_HANG) != 0u {
            let j = clamp(u32(curv.l_straight / p.ds + 0.5lf), 1u, n);
            var sum = 0.0lf;
            for (var i = lid; i < j; i += WG) {
                count_trip();
                sum += length(node2(N_V, o + i));
            }
            sums[0] = sum;
            reduce_sums(lid, 1u);
            v_hang = red_sum[0][0] / f64(j);
        }
        if lid == 0u {
            let base = p.series_offset + state[r].series_len;
            // The pulled end's mean downward acceleration since the previous sample (tag bit 32:
            // there was one), as `SeriesRecorder::observe` takes it.
            let v_down = -node_y(N_V, o + n);
            let had = books[r].drive_t >= 0.0lf;
            var a_drive = 0.0lf;
            if had {
                a_drive = (v_down - books[r].drive_v) / (t0 - books[r].drive_t);
            }
            books[r].drive_t = t0;
            books[r].drive_v = v_down;
            series[base] = f64(SER_SCALAR + 16u * u32(arch.w) + 32u * u32(had));
            series[base + 1u] = t0;
            series[base + 2u] = curv.sum6;
            series[base + 3u] = curv.sum_s;
            series[base + 4u] = v_hang;
            series[base + 5u] = length(node2(N_V, o));
            series[base + 6u] = arch.x;
            series[base + 7u] = arch.y;
            series[base + 8u] = arch.z;
            series[base + 9u] = tension_max;
            series[base + 10u] = a_drive;
            state[r].series_len += SER_SCALAR_WORDS;
            books[r].next_sample = t0 + p.interval;
        }
        sync();
    }
}

// What one step observed at t0, for `book_step` and the trace: the step (h, the position
// stage's Newton iterations and residual), the tension window's range (with SAMPLE_WINDOW where
// it closed), the energy and the pull's
// power (twin of `power_of`, src/cpu/run.rs: the last segment's tension times the pulled end's
// velocity along it), P_C and s_C, the curvature, and the SAMPLE_* `flags`. Invocation 0.
fn step_sample(
    p: StepParams,
    t0: f64,
    h: f64,
    pos: PositionStage,
    forces: Forces,
    energy: f64,
    p_c: f64,
    s_c: f64,
    curv: Curvature,
    window: vec3<f64>,
    fric_power: f64,
    flags: u32,
) -> StepSample {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    let e = (node2(N_X, o + n) - node2(N_X, o + n - 1u)) / p.ds;
    var sm: StepSample;
    sm.t = t0;
    sm.h = h;
    sm.p_c = p_c;
    sm.s_c = s_c;
    sm.t_min = window.x;
    sm.t_max = window.y;
    sm.energy = energy;
    // Twin of `power_of` (src/cpu/run.rs): the last segment's tension times the pulled end's
    // speed along it (prescribed, or the falling mass's).
    sm.power = node_y(N_F_WORK, o + n - 1u) * dot(e, node2(N_V, o + n));
    // With bending, minus the end's bending force times its velocity.
    if bent(p) {
        sm.power -= dot(bending_force(N_X, o, n, n, p), node2(N_V, o + n));
    }
    sm.fric_power = fric_power;
    sm.length_residual = pos.length_residual;
    sm.sum6 = curv.sum6;
    sm.sum8 = curv.sum8;
    sm.sum_s = curv.sum_s;
    sm.theta_max = curv.theta_max;
    sm.l_straight = curv.l_straight;
    sm.tip_turn = curv.tip_turn;
    sm.fail_residual = 0.0lf;
    sm.newton_iters = pos.iters;
    sm.i_peak = curv.i_peak;
    sm.flags = flags;
    sm.error = 0u;
    return sm;
}

// Twin of `SnapWatch::observe` (src/events/snap.rs): the watch on the end of the snap event,
// the `sw_*` fields of the run's book `b0` after the snapping sample `sm` (its index `sw_n`).
// Invocation 0.
fn snap_watch(b0: Book, p: StepParams, sm: StepSample) -> Book {
    var b = b0;
    let i = b.sw_n;
    b.sw_n += 1u;
    if i == 0u {
        b.sw_t_first = sm.t;
    }
    if (b.sw_flags & SW_END) == 0u && sm.theta_max >= THETA_RESOLVED {
        b.sw_flags |= SW_END;
        b.sw_i_end = i;
        b.sw_t_end = sm.t;
        b.sw_sum6_end = sm.sum6;
    }
    if (b.sw_flags & SW_END) != 0u {
        if sm.sum6 < b.sw_sum6_end {
            b.sw_flags |= SW_EXCURSION_OVER;
        }
        if (b.sw_flags & SW_TIP) == 0u && sm.i_peak <= p.tip_nodes {
            b.sw_flags |= SW_TIP;
            b.sw_tip_sign = select(1.0lf, -1.0lf, sm.tip_turn < 0.0lf);
        }
        if (b.sw_flags & SW_TIP) != 0u && sm.tip_turn * b.sw_tip_sign < 0.0lf {
            b.sw_flags |= SW_REVERSED;
        }
    }
    return b;
}

// Twin of `RunRecord::events_candidate` (src/summary/record.rs): whether the run may end at its events at
// `t` (the scene asks to stop there and the host has not sent it on to t_end): with the snap,
// once the watch has seen the snap's end and the samples its fits need; with the lift-off
// alone, once the lift-off watch is over. Invocation 0.
fn events_candidate(r: u32, p: StepParams, b: Book, t: f64) -> bool {
    var candidate = false;
    if (p.events & EV_STOP) != 0u && (b.sw_flags & SW_DECLINED) == 0u {
        if (p.events & EV_SNAP) != 0u {
            let f = b.sw_flags;
            candidate = t >= b.sw_not_before
                && (f & SW_END) != 0u && b.sw_i_end >= 3u && b.sw_n >= b.sw_i_end + 3u
                && (f & SW_EXCURSION_OVER) != 0u && (f & SW_REVERSED) != 0u
                && t >= b.sw_t_end + DERIVATIVE_SPAN * (b.sw_t_end - b.sw_t_first);
        } else {
            candidate = (p.events & EV_LIFT_OFF) != 0u && state[r].lo_state != LO_WATCHING;
        }
    }
    return candidate;
}

// Twin of the per-step calls of `RunRecord` in `run_scene_full` (src/cpu/run.rs), in their order:
// `step_ok`, the lift-off watch's sample (`lo_watching`: the watch was on at this step's
// observation), the snapping sample, `tension`, `energy_due` and `energy_check`, and the last
// energy check once the step reaches `t_end`; the watch on the end of the snap (`SnapWatch`)
// and whether the run may end at its events here (`RunRecord::events_candidate`: its energy is
// checked there too, and it stops with STOPPED_AT_EVENTS for the host to decide). Invocation 0
// only. Returns the status the run takes: RUNNING, or the event that stops it (its time and
// value in `Book`).
fn book_step(r: u32, p: StepParams, sm: StepSample, lo_watching: bool, t_end_reached: bool) -> u32 {
    var b = books[r];
    var status = RUNNING;
    b.dt_min = min(b.dt_min, sm.h);
    b.dt_max = max(b.dt_max, sm.h);
    b.max_res = max(b.max_res, sm.length_residual);
    b.newton_max = max(b.newton_max, sm.newton_iters);
    b.newton_total += sm.newton_iters;
    // The history (the loop's top keeps room for two entries).
    var n_hist = state[r].hist_len;
    if lo_watching {
        var e: HistRecord;
        e.t = sm.t;
        e.v0 = sm.p_c;
        e.v1 = sm.s_c;
        e.kind = select(HIST_LO_NONE, HIST_LO, (sm.flags & SAMPLE_PC_VALID) != 0u);
        hist[p.hist_offset + n_hist] = e;
        n_hist += 1u;
    }
    if (sm.flags & SAMPLE_CURVATURE) != 0u {
        var e: HistRecord;
        e.t = sm.t;
        e.v0 = sm.sum6;
        e.v1 = sm.sum8;
        e.v2 = sm.sum_s;
        e.v3 = sm.theta_max;
        e.v4 = sm.l_straight;
        e.v5 = sm.tip_turn;
        e.i_peak = sm.i_peak;
        e.kind = HIST_SNAP;
        hist[p.hist_offset + n_hist] = e;
        n_hist += 1u;
        b = snap_watch(b, p, sm);
    }
    state[r].hist_len = n_hist;
    // Tension range where a tension window closed (twin of `RunRecord::tension`): the chain
    // went slack (where the snap is watched the compression is booked and the run goes on), or
    // the largest tension is booked.
    let closed = (sm.flags & SAMPLE_WINDOW) != 0u;
    b.t_min = min(b.t_min, sm.t_min);
    let goes_on = (sm.flags & SAMPLE_CURVATURE) != 0u;
    let slack = closed && sm.t_min < -COMPRESSION_RTOL * abs(sm.t_max);
    // With bending the chain is a rod that may carry compression: booked (its first time),
    // never a stop, and the largest tension always booked (`RunRecord::tension`).
    let rod = p.bending > 0.0lf;
    if slack && b.cmp_t < 0.0lf && !goes_on && !rod {
        status = STOPPED_COMPRESSED;
        b.event_time = sm.t;
        b.event_value = sm.t_min;
    } else {
        if slack && b.cmp_t < 0.0lf {
            b.cmp_t = sm.t;
            b.cmp_min = sm.t_min;
        }
        if closed && (b.cmp_t < 0.0lf || rod) {
            b.t_max = max(b.t_max, sm.t_max);
        }
        // Energy ledger: the trapezoidal work of the pull, the gain every
        // ENERGY_CHECK_INTERVAL steps (counted with this one) and at t_end.
        // With friction, its work on the chain too (`EnergyLedger::book_friction`).
        if b.have_power != 0u {
            b.work_in += 0.5lf * (sm.power + b.p_last) * (sm.t - b.p_last_t);
            b.fric_work += 0.5lf * (sm.fric_power + b.fric_last) * (sm.t - b.p_last_t);
        }
        b.p_last_t = sm.t;
        b.p_last = sm.power;
        b.fric_last = sm.fric_power;
        b.have_power = 1u;
        let steps = state[r].steps + 1u;
        // Whether the run may end at its events here: its energy is checked here too.
        let candidate = events_candidate(r, p, b, sm.t);
        if b.work_in > 0.0lf && (steps % ENERGY_CHECK_INTERVAL == 0u || t_end_reached || candidate) {
            let gain = (sm.energy - p.e0 - b.work_in - b.fric_work) / max(b.work_in, p.energy_floor);
            b.balance = gain;
            b.have_balance = 1u;
            if gain > ENERGY_GAIN_RTOL {
                status = STOPPED_ENERGY_GAIN;
                b.event_time = sm.t;
                b.event_value = gain;
            }
        }
        if candidate && status == RUNNING {
            status = STOPPED_AT_EVENTS;
            b.event_time = sm.t;
        }
    }
    books[r] = b;
    return status;
}

// Twin of `quadratic_root_near_zero` (src/events/liftoff.rs): the root of c0 + c1 u + c2 u^2
// nearest 0 as (root, 1), or (0, 0) where there is none.
fn quadratic_root_near_zero(c0: f64, c1: f64, c2: f64) -> vec2<f64> {
    var out = vec2<f64>(0.0lf, 0.0lf);
    if c2 == 0.0lf || abs(c2 * c0 / (c1 * c1)) < 1e-14lf {
        if c1 != 0.0lf {
            out = vec2<f64>(-c0 / c1, 1.0lf);
        }
    } else {
        let disc = c1 * c1 - 4.0lf * c2 * c0;
        if disc >= 0.0lf {
            let q = -0.5lf * (c1 + select(-1.0lf, 1.0lf, c1 >= 0.0lf) * sqrt(disc));
            let r1 = q / c2;
            let r2 = c0 / q;
            out = vec2<f64>(select(r2, r1, abs(r1) < abs(r2)), 1.0lf);
        }
    }
    return out;
}

// Twin of `sinhc` (src/events/liftoff.rs): sinh(z) / z, by its series below SINHC_SERIES_BELOW.
fn sinhc(z: f64) -> f64 {
    var out = 0.0lf;
    if abs(z) < SINHC_SERIES_BELOW {
        let z2 = z * z;
        out = (((z2 * (1.0lf / 362880.0lf) + 1.0lf / 5040.0lf) * z2 + 1.0lf / 120.0lf) * z2 + 1.0lf / 6.0lf) * z2 + 1.0lf;
    } else {
        let e = exp_f64(z);
        out = 0.5lf * (e - 1.0lf / e) / z;
    }
    return out;
}

// Twin of `pulled_clock` (src/events/liftoff.rs): the falling mass's clock u(t) = (cosh(k t) -
// 1) / k^2, the lift-off fit's variable with a falling mass.
fn pulled_clock(t: f64, k: f64) -> f64 {
    let s = sinhc(0.5lf * k * t);
    return 0.5lf * t * t * s * s;
}

// Twin of `pulled_clock_rate`: du/dt = sinh(k t) / k.
fn pulled_clock_rate(t: f64, k: f64) -> f64 {
    return t * sinhc(k * t);
}

// Twin of `pulled_clock_inverse`: the time at which u(t) = u, by Newton from t0.
fn pulled_clock_inverse(u: f64, k: f64, t0: f64) -> f64 {
    var t = t0;
    for (var i = 0u; i < CLOCK_NEWTON_ITERS; i++) {
        count_trip();
        t -= (pulled_clock(t, k) - u) / pulled_clock_rate(t, k);
    }
    return t;
}

// The lift-off fit's clock at t: t itself, or with a falling mass `pulled_clock`.
fn fit_clock(p: StepParams, t: f64) -> f64 {
    var c = t;
    if end_is_free(p) {
        c = pulled_clock(t, p.lo_clock);
    }
    return c;
}

// Twin of `LiftOffDetector::root_near` and `interpolate_s_c` (src/events/liftoff.rs), at the
// step whose P_C first went negative (at `tx`): the quadratic least-squares fit of P_C(t) over
// the history's lift-off entries in [tx (1 - LO_WINDOW), tx], its root nearest tx, and s_C
// there by linear interpolation between the entries around it. All invocations; the result
// goes to `books[r]` (invocation 0).
fn lift_off_fit(lid: u32, r: u32, p: StepParams, tx: f64, n_hist: u32) {
    let ta = tx * (1.0lf - LO_WINDOW);
    let cx = fit_clock(p, tx);
    var s0 = 0.0lf;
    var s1 = 0.0lf;
    var s2 = 0.0lf;
    var s3 = 0.0lf;
    var s4 = 0.0lf;
    var b0 = 0.0lf;
    var b1 = 0.0lf;
    var b2 = 0.0lf;
    var n_lo = 0.0lf;
    for (var i = lid; i < n_hist; i += WG) {
        count_trip();
        let e = hist[p.hist_offset + i];
        if e.kind == HIST_LO {
            n_lo += 1.0lf;
            if e.t >= ta && e.t <= tx {
                // Centred and scaled time (or clock), as on the CPU.
                let u = (fit_clock(p, e.t) - cx) / cx;
                s0 += 1.0lf;
                s1 += u;
                s2 += u * u;
                s3 += u * u * u;
                s4 += u * u * u * u;
                b0 += e.v0;
                b1 += u * e.v0;
                b2 += u * u * e.v0;
            }
        }
    }
    // Packed upper triangle of the 3x3 normal equations, the right-hand side at 10.
    sums[0] = s0;
    sums[1] = s1;
    sums[2] = s2;
    sums[3] = s2;
    sums[4] = s3;
    sums[5] = s4;
    sums[10] = b0;
    sums[11] = b1;
    sums[12] = b2;
    sums[13] = n_lo;
    reduce_sums(lid, 14u);
    let n_lo_all = u32(red_sum[0][13]);
    if lid == 0u {
        var found = vec2<f64>(0.0lf, 0.0lf);
        books[r].lo_found = 1u;
        books[r].lo_tx = tx;
        if u32(red_sum[0][0]) >= MIN_LO_FIT_SAMPLES {
            let c = lsq_solve(reduced_normal_equations(), 3u);
            if !c.singular {
                let root = quadratic_root_near_zero(c.x[0], c.x[1], c.x[2]);
                if root.y != 0.0lf {
                    let u = root.x;
                    let dp_du = (c.x[1] + 2.0lf * c.x[2] * u) / cx;
                    found = vec2<f64>(tx + u * tx, 1.0lf);
                    books[r].lo_dp_dt = dp_du;
                    if end_is_free(p) {
                        found.x = pulled_clock_inverse(cx + u * cx, p.lo_clock, tx);
                        books[r].lo_dp_dt = dp_du * pulled_clock_rate(found.x, p.lo_clock);
                    }
                    books[r].lo_t = found.x;
                    books[r].lo_window0 = ta;
                    books[r].lo_window1 = tx;
                }
            }
        }
        // s_C needs two entries around the root.
        if n_lo_all < 2u {
            found.y = 0.0lf;
        }
        wg_lo = found;
    }
    let lo = workgroupUniformLoad(&wg_lo);
    if lo.y != 0.0lf {
        // partition_point(t <= t_lo) over the lift-off entries (the first n_lo_all of the
        // history, in time order).
        var below = 0.0lf;
        for (var i = lid; i < n_lo_all; i += WG) {
            count_trip();
            if hist[p.hist_offset + i].t <= lo.x {
                below += 1.0lf;
            }
        }
        sums[0] = below;
        reduce_sums(lid, 1u);
        if lid == 0u {
            let k = clamp(u32(red_sum[0][0]), 1u, n_lo_all - 1u);
            let a = hist[p.hist_offset + k - 1u];
            let b = hist[p.hist_offset + k];
            let f = (lo.x - a.t) / (b.t - a.t);
            books[r].lo_s_c = a.v1 + f * (b.v1 - a.v1);
            books[r].lo_found = 2u;
        }
    }
    sync();
}

// Twin of `LiftOffDetector::finish` (src/events/liftoff.rs) where the watch ended at this step
// (called only while it was on at this step's observation): at the step whose P_C first went
// negative, the fit of P_C(t) over the history (`lift_off_fit`); then the lift-off entries are
// dropped (this step's snapping entry is kept), as are those of a watch that gave up. Not where
// the host has read part of the history already: it then has every entry and fits them itself.
fn lift_off_finish(lid: u32, r: u32, p: StepParams, t0: f64) {
    let drained = decide(lid, state[r].drained);
    let lo_after = decide(lid, state[r].lo_state);
    if lo_after != LO_WATCHING && drained == 0u {
        let n_hist = decide(lid, state[r].hist_len);
        if lo_after == LO_LIFTED {
            lift_off_fit(lid, r, p, t0, n_hist);
        }
        if lid == 0u {
            let last = hist[p.hist_offset + n_hist - 1u];
            if last.kind == HIST_SNAP {
                hist[p.hist_offset] = last;
                state[r].hist_len = 1u;
            } else {
                state[r].hist_len = 0u;
            }
        }
        sync();
    }
}

// Twin of the shift at the end of `Stepper::step` (src/cpu/step.rs): the new state becomes the
// current one (positions, velocities, contact, the segment directions at x_{n+1}), and the run's
// time, step and the latest velocity stage's largest tension; the run ends with the status
// `ended` that `book_step` gave, or at t_end.
fn shift(lid: u32, r: u32, p: StepParams, t1: f64, h: f64, t_max_vel: f64, ended: u32) {
    let o = p.offset;
    let n = p.n_nodes - 1u;
    for (var i = lid; i <= n; i += WG) {
        count_trip();
        set_node2(N_X, o + i, node2(N_X_NEW, o + i));
        set_node2(N_V, o + i, node2(N_V_NEW, o + i));
        if i < n {
            set_flag(F_CONTACT, o + i, flag(F_CONTACT_NEW, o + i));
            if rubbing() {
                set_flag(F_SLIP, o + i, slip_of(o + i));
            }
            set_node2(N_E_OLD, o + i, node2(N_E_NEW, o + i));
            set_node2(N_F_OBS, o + i, node2(N_F_NEXT, o + i));
        }
    }
    if lid == 0u {
        state[r].t = t1;
        state[r].h_prev = h;
        state[r].tension_max_vel = t_max_vel;
        state[r].have_force_vel = 1u;
        state[r].steps += 1u;
        if ended != RUNNING {
            state[r].status = ended;
        } else if t1 >= p.t_end {
            state[r].status = REACHED_T_END;
        }
    }
}

// The loop of `run_scene_full` (src/cpu/run.rs) for one run per workgroup, up to `steps_per_dispatch`
// steps (`may_step`): the step (`Stepper::step`: its step size, position and velocity stages
// and forces), then what the loop observes of the old state (x, v, contact, f_obs at t0: the
// lift-off watch, the curvature, the series) and books (`RunRecord`), and the shift.
@compute @workgroup_size(WG)
fn step(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let r = wid.x;
    let p = params[r];
    stride = arrayLength(&node_flags) / FLAG_PLANES;
    let end = end_node(p.mass_ratio, p.ds, p.gravity);
    end_w = end.x;
    end_a = end.y;
    mu_run = select(0.0lf, p.friction, WITH_FRICTION);
    var written = 0u;
    loop {
        count_trip();
        if !may_step(lid, r, p, written) {
            break;
        }
        // --- The step.
        let st0 = state[r];
        let t0 = st0.t;
        phase = PH_STEP_SIZE;
        // The largest stiffening of the state's angles (with bending; 1 without).
        let s_bend = stiffening_max(lid, p, N_X);
        let h = next_dt(lid, p, st0, s_bend);
        if p.dt_fixed > 0.0lf && lid == 0u {
            book_fixed_step(r, p, st0, h, s_bend);
        }
        let t1 = t0 + h;
        let fast = p.scheme == SCHEME_FAST_PROJECTION;
        var pos: PositionStage;
        if fast {
            pos = fast_projection(lid, p, h, t1);
        } else if friction_on(p) {
            pos = position_stage_friction(lid, p, st0, h, t1, written);
        } else {
            pos = position_stage(lid, p, st0, h, t1);
        }
        var outcome = pos.outcome;
        // Put back for the next dispatch: nothing of it is kept (the bytes it moved are
        // counted).
        if outcome == STEP_DEFERRED {
            traffic_flush(lid, r);
            break;
        }
        if !fast && outcome == RUNNING {
            phase = PH_VELOCITY;
            outcome = velocity_stage(lid, p, h, t1);
        }
        var forces = Forces(vec2<f64>(BIG, -BIG), 0.0lf, outcome);
        if outcome == RUNNING {
            phase = PH_FORCES;
            forces = forces_at_t_n(lid, p, st0, h);
            outcome = forces.outcome;
        }
        var window = vec3<f64>(BIG, -BIG, 0.0lf);
        var fric_power = 0.0lf;
        if outcome == RUNNING {
            window = tension_window(lid, r, p, h);
            if friction_on(p) {
                fric_power = friction_power(lid, p);
            }
            phase = PH_ACCEL;
            outcome = acceleration_forces(lid, p);
        }
        if outcome != RUNNING {
            if lid == 0u {
                step_failed(r, p, written, t0, h, outcome, pos.residual);
            }
            written += 1u;
            sync();
            traffic_flush(lid, r);
            break;
        }
        // --- The observation of the old state: energy, the main contact arc, the lift-off
        // watch (P_C on the arc, s_C), the arch.
        phase = PH_OBSERVE;
        let energy = energy_of(lid, p);
        let arc = main_arc(lid, p);
        let lo_state = decide(lid, state[r].lo_state);
        var pc = PressureAtC(0.0lf, false);
        if lo_state == LO_WATCHING {
            pc = pressure_at_c(lid, p, arc);
        }
        var s_c = 0.0lf;
        var flags = 0u;
        var arch_now = vec4<f64>(0.0lf, 0.0lf, 0.0lf, 0.0lf);
        if lid == 0u {
            s_c = hanging_length(p);
            if WITH_SERIES && (p.series & SERIES_SCALARS) != 0u {
                arch_now = arch(p);
            }
            if observe_sample(r, lo_state, pc) {
                flags |= SAMPLE_PC_VALID;
            }
        }
        sync();
        // The curvature of the free side once lifted, where the snap is watched, and before
        // lift-off too where a series needs it (as on the CPU).
        let lifted = decide(lid, state[r].lo_state) == LO_LIFTED;
        let snap_watched = WITH_SNAP && lifted && (p.events & EV_SNAP) != 0u;
        var curv = Curvature(0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 0.0lf, 1u);
        if snap_watched || (WITH_SERIES && (p.series & SERIES_CURVATURE) != 0u) {
            curv = measure(lid, p);
            if lid == 0u && snap_watched {
                flags |= SAMPLE_CURVATURE;
            }
        }
        if loop_limit_reached(lid, r, p, written, t0, h) {
            written += 1u;
            sync();
            traffic_flush(lid, r);
            break;
        }
        if WITH_SERIES && p.series != 0u {
            record_series(lid, r, p, t0, curv, lifted, arch_now, forces.t_range.y);
        }
        // --- The sample and its bookkeeping, the lift-off fit, and the shift.
        var ended = RUNNING;
        if lid == 0u {
            if window.z > 0.0lf {
                flags |= SAMPLE_WINDOW;
            }
            let sm = step_sample(p, t0, h, pos, forces, energy, pc.p_c, s_c, curv, window, fric_power, flags);
            if p.trace != 0u {
                samples[p.sample_offset + written] = sm;
            }
            ended = book_step(r, p, sm, lo_state == LO_WATCHING, t1 >= p.t_end);
        }
        sync();
        // (Only while the watch was on: after lift-off the step takes no barrier for it.)
        if lo_state == LO_WATCHING {
            lift_off_finish(lid, r, p, t0);
        }
        phase = PH_SHIFT;
        shift(lid, r, p, t1, h, forces.t_max_vel, ended);
        written += 1u;
        sync();
        traffic_flush(lid, r);
    }
    if lid == 0u {
        state[r].samples_written = written;
    }
}
