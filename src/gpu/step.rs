//! Host side of `kernels/step.wgsl`: ensembles of runs stepped on the device, one workgroup
//! per run, and the per-step observations fed to the same detectors as the CPU path.
//!
//! What lives where:
//! - on the device: the whole step (free update, Newton on the position constraints with the
//!   contact active set, the partitioned banded solve, the velocity stage, the forces), the
//!   step size, the per-run stop (`t_end`, a failed step, or the host's request), and every
//!   per-node measurement of the diagnostics: the pressure fit on the main contact arc
//!   (`P_C`), the hanging length `s_C`, the energy and the pull's power, the tension range,
//!   and the curvature sums over the free side (`sum w kappa^6`, `kappa^8`, the peak, the
//!   straight tip, the tip's turning);
//! - on the host: the O(1)-per-step time-series logic that reads those samples (the
//!   quadratic fit of `P_C(t)`, the blow-up fits of `Kbar(t)`, the energy ledger, the
//!   status), in [`RunRecord`], shared with the CPU path. Per step and run the device
//!   returns one [`StepSample`] (144 bytes), never node data.

use super::{GpuContext, GpuError};
use crate::cpu::solve::{SingularBlock, Vec2};
use crate::cpu::step::{StepError, starts_on_disk};
use crate::events::liftoff::LiftOffRule;
use crate::events::snap::{Sample, TIP_LENGTH};
use crate::geometry::{InitialChain, initial_chain};
use crate::run::{RunRecord, RunSummary};
use crate::scene::Scene;
use bytemuck::{Pod, Zeroable};
use std::time::Instant;

/// Invocations per workgroup (`WG` in the kernel).
pub const WORKGROUP_SIZE: usize = 64;
/// Steps each run takes per dispatch before the host reads the samples back.
pub const DEFAULT_STEPS_PER_DISPATCH: u32 = 64;
/// Largest device memory one batch of runs may take (bytes), whatever the adapter allows.
pub const MAX_BATCH_BYTES: u64 = 1 << 30;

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
    /// Stopped at the host's request (an event the host detected).
    pub const STOPPED_BY_HOST: u32 = 5;
    /// The step ran into the software adapter's loop limit.
    pub const LOOP_LIMIT: u32 = 6;
    /// Stopped after a step whose tension range ends the run (`compressed`); the host reads
    /// the same event from that step's sample.
    pub const STOPPED_ON_EVENT: u32 = 7;
}

/// llvmpipe/lavapipe ends every loop of an invocation once all its loops have taken 65535
/// trips in one dispatch (`LAVAPIPE_LOOP_LIMIT` in the kernel): the budget of a dispatch there.
pub const SOFTWARE_TRIP_BUDGET: u32 = 65535;

/// An upper bound on the loop trips one invocation takes in one step of a run with `n_rows`
/// block rows: 40 Newton iterations and 6 velocity passes, each at most 5 strided node loops,
/// the three sweeps of its chunk and the serial reduced solve (2 trips per separator) plus the
/// reductions (6 trips each); the step's other loops are 14 strided loops and about 300 fixed
/// trips (reductions, the arc combine over the 64 chunks, the fit). Counted from the kernel's
/// code, with a margin of 25 %.
pub fn worst_step_trips(n_rows: usize) -> u32 {
    let l = n_rows.div_ceil(WORKGROUP_SIZE) as u64;
    let (nc, b) = partition(n_rows);
    let per_pass = 5 * l + 3 * b as u64 + 2 * nc as u64 + 20;
    let bound = (40 + 6) * per_pass + 14 * l + 300;
    (bound + bound / 4).min(u32::MAX as u64) as u32
}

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
    /// Padding.
    pub _padf: f64,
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
    /// First sample of the run in the sample buffer.
    pub sample_offset: u32,
    /// Steps per dispatch.
    pub steps_per_dispatch: u32,
    /// Loop trips a dispatch may take per invocation ([`SOFTWARE_TRIP_BUDGET`] on a software
    /// adapter, `u32::MAX` elsewhere).
    pub trip_budget: u32,
    /// Loop trips of a worst-case step ([`worst_step_trips`]), at most `trip_budget`.
    pub worst_trips: u32,
}
const _: () = assert!(std::mem::size_of::<StepParams>() == 128);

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
    /// Samples written by the last dispatch.
    pub samples_written: u32,
    /// Set by the host to stop the run.
    pub stop_request: u32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
}
const _: () = assert!(std::mem::size_of::<RunState>() == 64);

/// One node's state and scratch. Mirrors `struct Node` (fields in the kernel's order).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuNode {
    /// Position, velocity, new position, free update, old and new tangent, old and new
    /// normal, multipliers, position-stage force and the one before, velocity-stage force,
    /// observed force, new velocity, and `(cos, sin)(j dtheta)` for the arc fit.
    pub vec: [[f64; 2]; 15],
    /// Turning angle (scratch), padding.
    pub scal: [f64; 2],
    /// Contact, active, new contact, padding.
    pub flags: [u32; 4],
}
const _: () = assert!(std::mem::size_of::<GpuNode>() == 272);
/// Indices into [`GpuNode::vec`].
pub mod field {
    /// Position.
    pub const X: usize = 0;
    /// Velocity.
    pub const V: usize = 1;
    /// Old tangent.
    pub const E_OLD: usize = 4;
    /// Observed `(mu, lambda)`.
    pub const F_OBS: usize = 12;
    /// `(cos, sin)(j dtheta)`.
    pub const ROT: usize = 14;
}

/// One block row and its factorisation. Mirrors `struct Row` (192 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuRow {
    /// lower, diag, upper, f, g (column-major 2x2).
    pub mats: [[f64; 4]; 5],
    /// rhs, d.
    pub vecs: [[f64; 2]; 2],
}
const _: () = assert!(std::mem::size_of::<GpuRow>() == 192);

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
    /// Smallest tension.
    pub t_min: f64,
    /// Largest tension.
    pub t_max: f64,
    /// Kinetic plus gravitational energy of the dynamic nodes.
    pub energy: f64,
    /// Power of the pull.
    pub power: f64,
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
const _: () = assert!(std::mem::size_of::<StepSample>() == 144);
/// `p_c` holds a fitted pressure.
pub const SAMPLE_PC_VALID: u32 = 1;
/// The curvature fields were measured.
pub const SAMPLE_CURVATURE: u32 = 2;

/// Chunks and rows per chunk of the partitioned solve of `n_rows` rows: about `sqrt(n)`
/// chunks (the serial reduced solve and each chunk's elimination then take about as long),
/// at most one per invocation, each chunk with at least one interior row.
pub fn partition(n_rows: usize) -> (u32, u32) {
    let mut nc = ((n_rows as f64).sqrt() as usize).clamp(1, WORKGROUP_SIZE);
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
/// `u32::MAX`).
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
    let mut nodes = vec![GpuNode::zeroed(); n_nodes];
    for (j, nd) in nodes.iter_mut().enumerate() {
        nd.vec[field::X] = [x[j].x, x[j].y];
        let a = j as f64 * dtheta;
        nd.vec[field::ROT] = [a.cos(), a.sin()];
        if j < n {
            let d: Vec2 = x[j + 1] - x[j];
            let e = d / d.norm();
            nd.vec[field::E_OLD] = [e.x, e.y];
            nd.flags[0] = starts_on_disk(x[j], radius, ds) as u32;
        }
    }
    let (n_chunks, chunk_rows) = partition(n);
    let params = StepParams {
        x_end0: [x[n].x, x[n].y],
        ds,
        radius,
        gravity: scene.pi3,
        cfl: scene.cfl,
        t_end: scene.t_end,
        tension_bound: (1.0 + scene.pi3) * n as f64 * ds,
        dtheta,
        _padf: 0.0,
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
        worst_trips: worst_step_trips(n).min(trip_budget),
    };
    RunSetup {
        params,
        nodes,
        chain,
    }
}

/// Device bytes one run takes with `n_nodes` nodes and `k` samples per dispatch.
pub fn bytes_per_run(n_nodes: usize, k: u32) -> u64 {
    (n_nodes * (std::mem::size_of::<GpuNode>() + std::mem::size_of::<GpuRow>())) as u64
        + k as u64 * std::mem::size_of::<StepSample>() as u64
        + (std::mem::size_of::<StepParams>() + std::mem::size_of::<RunState>()) as u64
}

fn step_error(s: &StepSample) -> StepError {
    match s.error {
        code::NEWTON_STALLED => StepError::NewtonStalled {
            residual: s.fail_residual,
        },
        // The kernel does not report which block row was singular.
        code::SINGULAR => StepError::Singular(SingularBlock { row: 0 }),
        code::LOOP_LIMIT => StepError::DeviceLimit,
        _ => StepError::NonFinite,
    }
}

/// A run being stepped on the device: its record and what the host has read so far.
struct Live {
    rec: Option<RunRecord>,
    t_final: f64,
    last_obs: Option<(f64, f64)>,
}

impl Live {
    /// Feeds one sample to the record in the CPU loop's order; false once the run must stop.
    fn feed(&mut self, s: &StepSample) -> bool {
        let rec = self.rec.as_mut().expect("live run");
        if s.error != 0 {
            rec.step_failed(s.t, step_error(s));
            self.t_final = s.t;
            return false;
        }
        rec.step_ok(s.h, s.newton_iters as usize, s.length_residual);
        self.t_final = s.t + s.h;
        self.last_obs = Some((s.t, s.energy));
        let p_c = (s.flags & SAMPLE_PC_VALID != 0).then_some(s.p_c);
        rec.lo.observe_sample(s.t, p_c, s.s_c);
        if rec.lifted() && s.flags & SAMPLE_CURVATURE != 0 {
            rec.snap.record(
                s.t,
                Sample::from_sums(
                    [s.sum6, s.sum8, s.sum_s],
                    s.theta_max,
                    s.i_peak as usize,
                    s.l_straight,
                    s.tip_turn,
                ),
            );
        }
        if rec.tension(s.t, (s.t_min, s.t_max)) {
            return false;
        }
        !(rec.energy_due(s.t, s.power) && rec.energy_check(s.t, s.energy))
    }

    fn finish(&mut self, wall_s: f64) -> RunSummary {
        let mut rec = self.rec.take().expect("live run");
        if rec.status == crate::run::Status::Completed
            && let Some((t, e)) = self.last_obs
        {
            // The last steps since the previous check are checked too.
            rec.energy_check(t, e);
        }
        rec.finish(self.t_final, wall_s)
    }
}

impl GpuContext {
    /// The loop budget of one dispatch on this adapter (see [`SOFTWARE_TRIP_BUDGET`]).
    pub fn trip_budget(&self) -> u32 {
        if self.adapter.device_type == "Cpu" {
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
        on_done: &mut dyn FnMut(usize, RunSummary),
        stop: &dyn Fn() -> bool,
    ) -> Result<(), GpuError> {
        let rule = LiftOffRule::default();
        let limits = &self.limits;
        let binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        let mut start = 0;
        while start < scenes.len() {
            if stop() {
                return Ok(());
            }
            // Grow the batch while every buffer fits one binding and the batch the budget.
            let mut end = start;
            let (mut nodes, mut bytes) = (0u64, 0u64);
            while end < scenes.len()
                && end - start < limits.max_compute_workgroups_per_dimension as usize
            {
                let sc = &scenes[end];
                let n_nodes = node_count(sc);
                let node_bytes = (nodes + n_nodes as u64) * std::mem::size_of::<GpuNode>() as u64;
                let sample_bytes = (end - start + 1) as u64
                    * steps_per_dispatch as u64
                    * std::mem::size_of::<StepSample>() as u64;
                let b = bytes + bytes_per_run(n_nodes, steps_per_dispatch);
                if end > start
                    && (node_bytes > binding || sample_bytes > binding || b > MAX_BATCH_BYTES)
                {
                    break;
                }
                if end == start && node_bytes > binding {
                    return Err(GpuError::TooLarge(format!(
                        "a run of {n_nodes} nodes needs {node_bytes} bytes of node storage, above the adapter's {binding}-byte binding limit (one workgroup per run keeps a run's nodes in one binding); use --backend cpu"
                    )));
                }
                nodes += n_nodes as u64;
                bytes = b;
                end += 1;
            }
            self.run_batch(
                &scenes[start..end],
                start,
                rule,
                steps_per_dispatch,
                on_done,
                stop,
            )?;
            start = end;
        }
        Ok(())
    }

    fn run_batch(
        &self,
        scenes: &[Scene],
        first_index: usize,
        rule: LiftOffRule,
        k: u32,
        on_done: &mut dyn FnMut(usize, RunSummary),
        stop: &dyn Fn() -> bool,
    ) -> Result<(), GpuError> {
        let began = Instant::now();
        let m = scenes.len();
        let (mut params, mut nodes) = (Vec::with_capacity(m), Vec::new());
        let mut live = Vec::with_capacity(m);
        for (r, sc) in scenes.iter().enumerate() {
            let s = setup(sc, rule, k, self.trip_budget());
            let mut p = s.params;
            p.offset = nodes.len() as u32;
            p.sample_offset = r as u32 * k;
            params.push(p);
            nodes.extend_from_slice(&s.nodes);
            live.push(Live {
                rec: Some(RunRecord::new(sc, rule, &s.chain)),
                t_final: 0.0,
                last_obs: None,
            });
        }
        let bufs = StepBuffers::new(self, &params, &nodes, k);
        drop(nodes);
        let mut remaining = m;
        while remaining > 0 {
            if stop() {
                return Ok(());
            }
            let (st, smp) = bufs.dispatch(self, m)?;
            for r in 0..m {
                let lv = &mut live[r];
                if lv.rec.is_none() {
                    continue;
                }
                let base = r * k as usize;
                let samples = &smp[base..base + st[r].samples_written as usize];
                let go = samples.iter().all(|s| lv.feed(s));
                if !go && st[r].status == code::RUNNING {
                    // An event the host saw (an energy gain): the device stops the run.
                    let offset = (r * std::mem::size_of::<RunState>()
                        + std::mem::offset_of!(RunState, stop_request))
                        as u64;
                    self.queue
                        .write_buffer(&bufs.state, offset, bytemuck::bytes_of(&1u32));
                }
                if !go || st[r].status != code::RUNNING {
                    let summary = lv.finish(began.elapsed().as_secs_f64());
                    on_done(first_index + r, summary);
                    remaining -= 1;
                }
            }
        }
        Ok(())
    }

    /// Steps one run `steps` times (or until it stops) and returns its nodes, its state and
    /// the samples of every step, for the node-by-node comparison with the CPU path.
    pub fn step_run(
        &self,
        scene: &Scene,
        steps: u32,
    ) -> Result<(Vec<GpuNode>, RunState, Vec<StepSample>), GpuError> {
        let mut s = setup(scene, LiftOffRule::default(), steps, self.trip_budget());
        let bufs = StepBuffers::new(self, &[s.params], &s.nodes, steps);
        let mut samples = Vec::new();
        loop {
            let (st, smp) = bufs.dispatch(self, 1)?;
            let st = st[0];
            samples.extend_from_slice(&smp[..st.samples_written as usize]);
            let left = steps.saturating_sub(st.steps);
            if left == 0 || st.status != code::RUNNING || st.samples_written == 0 {
                let n_size = std::mem::size_of_val(s.nodes.as_slice()) as u64;
                let n_rb = self.readback_buffer("nodes readback", n_size);
                let mut enc = self.device.create_command_encoder(&Default::default());
                enc.copy_buffer_to_buffer(&bufs.nodes, 0, &n_rb, 0, n_size);
                self.queue.submit([enc.finish()]);
                return Ok((self.read::<GpuNode>(&n_rb)?, st, samples));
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

/// The device buffers of a batch of runs, their bind group, and the mappable copies of the
/// state and the samples that each dispatch reads back.
struct StepBuffers {
    params: wgpu::Buffer,
    state: wgpu::Buffer,
    nodes: wgpu::Buffer,
    samples: wgpu::Buffer,
    state_rb: wgpu::Buffer,
    samples_rb: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

impl StepBuffers {
    /// Buffers for `params.len()` runs whose nodes lie back to back in `nodes`, with room for
    /// `k` samples per run and dispatch.
    fn new(ctx: &GpuContext, params: &[StepParams], nodes: &[GpuNode], k: u32) -> Self {
        let m = params.len();
        let states = vec![RunState::zeroed(); m];
        let rows = vec![GpuRow::zeroed(); nodes.len()];
        let samples = vec![StepSample::zeroed(); m * k as usize];
        let bufs = [
            ctx.storage_buffer("step params", bytemuck::cast_slice(params)),
            ctx.storage_buffer("run state", bytemuck::cast_slice(&states)),
            ctx.storage_buffer("nodes", bytemuck::cast_slice(nodes)),
            ctx.storage_buffer("rows", bytemuck::cast_slice(&rows)),
            ctx.storage_buffer("samples", bytemuck::cast_slice(&samples)),
        ];
        let layout = ctx.step.get_bind_group_layout(0);
        let entries: Vec<_> = bufs
            .iter()
            .enumerate()
            .map(|(i, b)| super::entry(i as u32, b))
            .collect();
        let bind = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("step bindings"),
            layout: &layout,
            entries: &entries,
        });
        let [params, state, nodes, _rows, samples] = bufs;
        StepBuffers {
            state_rb: ctx.readback_buffer("run state readback", state.size()),
            samples_rb: ctx.readback_buffer("samples readback", samples.size()),
            params,
            state,
            nodes,
            samples,
            bind,
        }
    }

    /// One dispatch of `runs` workgroups; returns every run's state and the sample buffer.
    fn dispatch(
        &self,
        ctx: &GpuContext,
        runs: usize,
    ) -> Result<(Vec<RunState>, Vec<StepSample>), GpuError> {
        let mut enc = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("steps"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("step"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&ctx.step);
            pass.set_bind_group(0, &self.bind, &[]);
            pass.dispatch_workgroups(runs as u32, 1, 1);
        }
        enc.copy_buffer_to_buffer(&self.state, 0, &self.state_rb, 0, self.state.size());
        enc.copy_buffer_to_buffer(&self.samples, 0, &self.samples_rb, 0, self.samples.size());
        ctx.queue.submit([enc.finish()]);
        Ok((ctx.read(&self.state_rb)?, ctx.read(&self.samples_rb)?))
    }
}

/// Nodes of a scene's chain.
pub fn node_count(scene: &Scene) -> usize {
    initial_chain(scene.pi2, scene.pulled_length, scene.segments_per_length)
        .map(|c| c.x.len())
        .unwrap_or(0)
}
