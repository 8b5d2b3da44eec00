//! The GPU path against the CPU path, run by run: the comparison the tests make
//! (`tests/integration/gpu.rs`) and the device check (`atwood bench --gpu --check`) prints.
//!
//! The kernels are twins of the CPU step and differ from it in round-off only (docs/gpu.md,
//! "Differences from the CPU twin"): a run must end with the same status, reason, regime,
//! health and step count on both paths, and its measured times and exponents agree within the
//! tolerances below.

use crate::engine::{Backend, Engine};
use crate::report::bench::bench_scenes;
use crate::scene::Scene;
use crate::summary::RunSummary;
use serde::Serialize;
use std::sync::Arc;

/// `t_lo` and `s_c_lo`, relative. The fits read step-by-step samples whose values agree to the
/// node-level differences (1e-11..1e-9); the least-squares fits and root finding amplify them
/// by at most 1e2..1e3 (measured on four scenes at 60 per L: `t_lo` up to 6.7e-11, `t*` up to
/// 5.9e-9 relative; at 50 per L `alpha` 3e-9).
pub const RUN_T_LO_RTOL: f64 = 1e-9;
/// `t_star`, `t_kpeak`, `t_compress` and `status_time`, relative (see [`RUN_T_LO_RTOL`]).
pub const RUN_T_STAR_RTOL: f64 = 1e-7;
/// `alpha`, relative (see [`RUN_T_LO_RTOL`]).
pub const RUN_ALPHA_RTOL: f64 = 1e-6;
/// Step sizes and tension extremes, relative (to the largest tension for `min_tension`): they
/// follow the forces, which the Newton stop on the lengths leaves further apart than the
/// positions (measured 3e-10 to 1.1e-8 after 200 steps at 40 per L).
pub const RUN_FORCE_RTOL: f64 = 1e-6;
/// The energy balance `(E - E0 - W) / W` and the friction's share of the work, absolute: with
/// `E` and `W` of order 1 they move by about `|v| |dv|` where the velocities differ by `dv`
/// (1.9e-11 measured at 60 per L).
pub const RUN_ENERGY_ATOL: f64 = 1e-8;

/// What differs between a run's CPU summary `c` and GPU summary `g` beyond the tolerances
/// above, one line each (empty where they agree).
pub fn run_differences(c: &RunSummary, g: &RunSummary) -> Vec<String> {
    let mut out = Vec::new();
    let mut same = |what: &str, a: String, b: String| {
        if a != b {
            out.push(format!("{what}: cpu {a} gpu {b}"));
        }
    };
    same("status", c.status.as_str().into(), g.status.as_str().into());
    same(
        "status_reason",
        c.status_reason.clone(),
        g.status_reason.clone(),
    );
    same("steps", c.steps.to_string(), g.steps.to_string());
    same(
        "regime",
        format!("{:?}", c.regime),
        format!("{:?}", g.regime),
    );
    same(
        "health",
        format!("{:?}", c.health),
        format!("{:?}", g.health),
    );
    let rel = [
        ("t_lo", c.t_lo, g.t_lo, RUN_T_LO_RTOL),
        ("s_c_lo", c.s_c_lo, g.s_c_lo, RUN_T_LO_RTOL),
        ("t_compress", c.t_compress, g.t_compress, RUN_T_STAR_RTOL),
        ("t_star", c.t_star, g.t_star, RUN_T_STAR_RTOL),
        ("t_kpeak", c.t_kpeak, g.t_kpeak, RUN_T_STAR_RTOL),
        ("alpha", c.alpha, g.alpha, RUN_ALPHA_RTOL),
        ("status_time", c.status_time, g.status_time, RUN_T_STAR_RTOL),
        ("dt_min", Some(c.dt_min), Some(g.dt_min), RUN_FORCE_RTOL),
        ("dt_max", Some(c.dt_max), Some(g.dt_max), RUN_FORCE_RTOL),
        (
            "max_tension",
            Some(c.max_tension),
            Some(g.max_tension),
            RUN_FORCE_RTOL,
        ),
    ];
    for (what, a, b, rtol) in rel {
        match (a, b) {
            (Some(a), Some(b)) if (a - b).abs() <= rtol * a.abs() => {}
            (None, None) => {}
            (Some(a), Some(b)) => out.push(format!(
                "{what}: cpu {a} gpu {b} ({:.1e} relative, tolerance {rtol:.0e})",
                (a - b).abs() / a.abs()
            )),
            _ => out.push(format!("{what}: cpu {a:?} gpu {b:?}")),
        }
    }
    let d = (c.min_tension - g.min_tension).abs();
    if d.is_nan() || d > RUN_FORCE_RTOL * c.max_tension {
        out.push(format!(
            "min_tension: cpu {} gpu {} ({d:.1e} against the largest tension {})",
            c.min_tension, g.min_tension, c.max_tension
        ));
    }
    // The friction's share of the work is a ratio of the same integrals as the balance.
    for (what, a, b) in [
        ("energy_balance", c.energy_balance, g.energy_balance),
        ("friction_loss", c.friction_loss, g.friction_loss),
    ] {
        match (a, b) {
            (Some(a), Some(b)) if (a - b).abs() <= RUN_ENERGY_ATOL => {}
            (None, None) => {}
            (a, b) => out.push(format!(
                "{what}: cpu {a:?} gpu {b:?} (tolerance {RUN_ENERGY_ATOL:.0e})"
            )),
        }
    }
    out
}

/// The comparison part of the device check.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Runs compared.
    pub runs: usize,
    /// Segments per L of the compared runs.
    pub segments_per_length: u32,
    /// Runs whose summaries agree (every line of [`run_differences`] empty).
    pub agree: usize,
    /// The others: run index, `pi2`, `pi3` and what differs.
    pub differ: Vec<(usize, f64, f64, Vec<String>)>,
}

/// The timed part of the device check.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// Runs timed.
    pub runs: usize,
    /// Segments per L.
    pub segments_per_length: u32,
    /// Invocations per run that the rule chose for the batch (`workgroup_size_rule`).
    pub workgroup_size: u32,
    /// Wall time, s.
    pub wall_s: f64,
    /// Node-steps of all runs.
    pub node_steps: f64,
    /// Node-steps per second.
    pub node_steps_per_s: f64,
    /// Runs per second.
    pub runs_per_s: f64,
    /// How many runs ended with each status.
    pub statuses: std::collections::BTreeMap<String, usize>,
}

/// What `atwood bench --gpu --check` prints as its last line.
#[derive(Debug, Clone, Serialize)]
pub struct DeviceCheck {
    /// The adapter: name, device type, backend.
    pub adapter: String,
    /// Whether the kernels count loop trips on it (a software adapter).
    pub counts_trips: bool,
    /// The GPU path against the CPU path.
    pub compare: Comparison,
    /// The timed ensemble.
    pub timing: Timing,
    /// The kernel's traffic count on the reference scene at the timed resolution, and the
    /// model's prediction for this card.
    pub model: Model,
}

/// Published figures of the cards the model knows: a substring of the adapter's name, the
/// memory bandwidth (bytes/s) and the f64 rate (flop/s, without tensor cores). The first match
/// is taken (the PCIe and NVL H100 before the SXM one).
pub const CARDS: [(&str, f64, f64); 7] = [
    ("H100 PCIe", 2.0e12, 2.6e13),
    ("H100 NVL", 3.9e12, 3.0e13),
    ("H100", 3.35e12, 3.4e13),
    ("H200", 4.8e12, 3.4e13),
    ("A100", 2.0e12, 9.7e12),
    ("RTX 4090", 1.0e12, 1.29e12),
    ("RTX 3090", 0.94e12, 0.56e12),
];

/// f64 operations per node-step of the reference scene at 1000 per L, counted by reading the
/// kernel phase by phase (docs/gpu.md, "What a step moves, and what it should run at"): each
/// add, multiply, division and square root one, at the visits per node-step the traffic count
/// measured (2.06 Newton passes, 3.06 solves).
pub const MODEL_F64_OPS_PER_NODE_STEP: f64 = 630.0;

/// The model's figures for one adapter.
#[derive(Debug, Clone, Serialize)]
pub struct Model {
    /// The traffic count it rests on.
    pub traffic: TrafficCount,
    /// The card's published bandwidth and f64 rate, where [`CARDS`] knows it.
    pub card: Option<(String, f64, f64)>,
    /// Node-steps per second allowed by the bandwidth (bytes counted / bandwidth).
    pub memory_bound: Option<f64>,
    /// Node-steps per second allowed by the f64 rate ([`MODEL_F64_OPS_PER_NODE_STEP`]).
    pub compute_bound: Option<f64>,
    /// The smaller of the two: the prediction.
    pub predicted_node_steps_per_s: Option<f64>,
}

/// The model for `adapter_name` from a traffic count.
pub fn model(adapter_name: &str, traffic: TrafficCount) -> Model {
    let card = CARDS
        .iter()
        .find(|(k, _, _)| adapter_name.contains(k))
        .map(|&(k, bw, f)| (k.to_string(), bw, f));
    let memory_bound = card.as_ref().map(|c| c.1 / traffic.bytes_per_node_step);
    let compute_bound = card.as_ref().map(|c| c.2 / MODEL_F64_OPS_PER_NODE_STEP);
    Model {
        predicted_node_steps_per_s: memory_bound.zip(compute_bound).map(|(a, b)| a.min(b)),
        traffic,
        card,
        memory_bound,
        compute_bound,
    }
}

/// The device check: `compare` runs of [`bench_scenes`] at `compare_spl` segments per L (to
/// their events) on both paths, compared run by run with [`run_differences`]; then `runs`
/// runs at `segments_per_length` (to their events) timed on the GPU path. Prints progress
/// lines and, last, the [`DeviceCheck`] as one JSON line; an error (after the line) where any
/// compared run differs.
pub fn device_check(
    compare: usize,
    compare_spl: u32,
    runs: usize,
    segments_per_length: u32,
) -> anyhow::Result<DeviceCheck> {
    let ctx = Arc::new(crate::gpu::GpuContext::new()?);
    let adapter = format!(
        "{} ({}, {})",
        ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
    );
    for a in crate::gpu::adapters() {
        println!(
            "adapter: {} ({}, {}), SHADER_F64 {}",
            a.name, a.device_type, a.backend, a.shader_f64
        );
    }
    println!("device check on {adapter}");
    let gpu = Engine::on(Backend::Gpu(ctx.clone()), None)?;
    let events = |runs: usize, spl: u32| -> Vec<Scene> {
        bench_scenes(runs, spl, Scene::with_defaults(0.5, 0.0, spl).t_end)
    };
    let scenes = events(compare, compare_spl);
    let on_gpu = gpu.run_all(&scenes)?;
    let on_cpu = Engine::cpu(None)?.run_all(&scenes)?;
    let mut differ = Vec::new();
    for (i, ((c, _), (g, _))) in on_cpu.iter().zip(&on_gpu).enumerate() {
        let d = run_differences(c, g);
        if !d.is_empty() {
            differ.push((i, scenes[i].pi2, scenes[i].pi3, d));
        }
    }
    let comparison = Comparison {
        runs: scenes.len(),
        segments_per_length: compare_spl,
        agree: scenes.len() - differ.len(),
        differ,
    };
    println!(
        "compared {} runs at {compare_spl} per L with the CPU path: {} agree",
        comparison.runs, comparison.agree
    );
    let timed = events(runs, segments_per_length);
    let start = std::time::Instant::now();
    let done = gpu.run_all(&timed)?;
    let wall_s = start.elapsed().as_secs_f64();
    let node_steps: f64 = done.iter().map(|(s, _)| s.node_steps()).sum();
    let mut statuses = std::collections::BTreeMap::new();
    for (s, _) in &done {
        *statuses.entry(s.status.as_str().to_string()).or_insert(0) += 1;
    }
    let timing = Timing {
        runs: timed.len(),
        segments_per_length,
        workgroup_size: ctx.batch_workgroup_size(&timed),
        wall_s,
        node_steps,
        node_steps_per_s: node_steps / wall_s,
        runs_per_s: timed.len() as f64 / wall_s,
        statuses,
    };
    println!(
        "timed {} runs at {segments_per_length} per L: {wall_s:.2} s, {:.3e} node-steps/s",
        timing.runs, timing.node_steps_per_s
    );
    // The traffic count: its own context (a pipeline compiled with the count).
    let mut counting = crate::gpu::GpuContext::new()?;
    let reference = crate::report::bench::reference_scene(segments_per_length, 1.0e9);
    let traffic = traffic_count_on(&mut counting, &reference, TRAFFIC_STEPS)?;
    println!(
        "traffic on the reference scene at {segments_per_length} per L: {:.0} bytes per node-step",
        traffic.bytes_per_node_step
    );
    let model = model(&ctx.adapter.name, traffic);
    if let Some(p) = model.predicted_node_steps_per_s {
        println!("the model's prediction for this card: {p:.3e} node-steps/s");
    }
    let check = DeviceCheck {
        adapter,
        counts_trips: ctx.counts_trips(),
        compare: comparison,
        timing,
        model,
    };
    println!("{}", serde_json::to_string(&check)?);
    if !check.compare.differ.is_empty() {
        anyhow::bail!(
            "{} of {} runs differ between the GPU and the CPU path (listed in the JSON line)",
            check.compare.differ.len(),
            check.compare.runs
        );
    }
    Ok(check)
}

/// Steps from rest the device check counts the traffic over.
pub const TRAFFIC_STEPS: u32 = 64;

/// One phase's plane traffic (bytes per node-step, summed over the phase's passes in a step).
#[derive(Debug, Clone, Serialize)]
pub struct PhaseTraffic {
    /// The kernel's phase (`PH_*`, [`crate::gpu::step::traffic::PHASES`]).
    pub phase: &'static str,
    /// What it covers.
    pub what: &'static str,
    /// Bytes read per node-step.
    pub read: f64,
    /// Bytes written per node-step.
    pub written: f64,
}

/// The plane traffic of one run, counted by the kernel (`COUNT_TRAFFIC`).
#[derive(Debug, Clone, Serialize)]
pub struct TrafficCount {
    /// Segments per L.
    pub segments_per_length: u32,
    /// Nodes of the run.
    pub n_nodes: u32,
    /// Steps counted (from rest).
    pub steps: u32,
    /// Newton iterations per step (each a SHAKE map and a Newton pass; all but the last a solve).
    pub newton_iters_per_step: f64,
    /// Phase by phase.
    pub phases: Vec<PhaseTraffic>,
    /// All phases: bytes read and written per node-step.
    pub bytes_per_node_step: f64,
}

/// Counts the bytes the step kernel moves through its node and row planes, phase by phase, for
/// `steps` steps of `scene` from rest (a pipeline compiled with `COUNT_TRAFFIC`; the counts are
/// of what the kernel's accessors load and store, so on hardware a cache may serve part of it).
pub fn traffic_count(scene: &Scene, steps: u32) -> anyhow::Result<TrafficCount> {
    let mut ctx = crate::gpu::GpuContext::new()?;
    traffic_count_on(&mut ctx, scene, steps)
}

/// [`traffic_count`] on `ctx` (left counting).
pub fn traffic_count_on(
    ctx: &mut crate::gpu::GpuContext,
    scene: &Scene,
    steps: u32,
) -> anyhow::Result<TrafficCount> {
    use crate::gpu::step::traffic::PHASES;
    ctx.set_traffic_counting(true);
    let run = ctx.step_run(scene, steps)?;
    let n_nodes = run.nodes.len() as u32;
    let steps = run.state.steps;
    anyhow::ensure!(
        steps > 0,
        "the run took no step (status {})",
        run.state.status
    );
    let per = 1.0 / (steps as f64 * n_nodes as f64);
    let phases: Vec<PhaseTraffic> = PHASES
        .iter()
        .enumerate()
        .map(|(k, &(phase, what))| PhaseTraffic {
            phase,
            what,
            read: run.book.traffic[2 * k] * per,
            written: run.book.traffic[2 * k + 1] * per,
        })
        .collect();
    let iters: u32 = run.samples.iter().map(|s| s.newton_iters).sum();
    Ok(TrafficCount {
        segments_per_length: scene.segments_per_length,
        n_nodes,
        steps,
        newton_iters_per_step: iters as f64 / steps as f64,
        bytes_per_node_step: phases.iter().map(|p| p.read + p.written).sum(),
        phases,
    })
}

/// Prints a [`TrafficCount`] as a table, then as one JSON line.
pub fn print_traffic(t: &TrafficCount) -> anyhow::Result<()> {
    println!(
        "plane traffic, {} per L ({} nodes), {} steps from rest, {:.2} Newton iterations per step",
        t.segments_per_length, t.n_nodes, t.steps, t.newton_iters_per_step
    );
    println!("{:<12} {:>10} {:>10}  what", "phase", "read B", "written B");
    for p in &t.phases {
        println!(
            "{:<12} {:>10.1} {:>10.1}  {}",
            p.phase, p.read, p.written, p.what
        );
    }
    println!("total: {:.1} bytes per node-step", t.bytes_per_node_step);
    println!("{}", serde_json::to_string(t)?);
    Ok(())
}
