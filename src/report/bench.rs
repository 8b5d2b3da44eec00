//! `atwood bench`: CPU node-steps per second for one run on one thread, the speed-up of a
//! sweep on several threads, the throughput of the GPU path, and what a scene pays for what it
//! asks (docs/benchmarks.md).

use crate::cpu::run::run_scene;
use crate::cpu::wide::Width;
use crate::engine::{Backend, Engine, GpuOptions};
use crate::scene::Scene;
use crate::summary::RunSummary;
use std::sync::Arc;

/// The reference scene of the benchmarks and of the GPU traffic count: `pi2 = 1/(2 pi)`,
/// `pi3 = 0`, the default cfl, to `t_end`.
pub fn reference_scene(segments_per_length: u32, t_end: f64) -> Scene {
    Scene {
        t_end,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, segments_per_length)
    }
}

/// Runs the reference scene at `segments_per_length` to `t_end`, `repeat` times on this
/// thread, and prints the best node-steps per second; with `reference`, the path of the
/// independent reference script (`reference_throughput.py`, numba), runs it on the same
/// scene in this process's CPU set and prints both figures and their ratio.
pub fn node_steps(
    segments_per_length: u32,
    t_end: f64,
    repeat: u32,
    reference: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let best = engine_node_steps(segments_per_length, t_end, repeat);
    if let Some(script) = reference {
        let theirs = reference_node_steps(script, segments_per_length, t_end, repeat)?;
        println!(
            "reference (numba, {}): {theirs:.3e} node-steps/s; atwood / reference = {:.2}",
            script.display(),
            best / theirs
        );
    }
    Ok(())
}

/// Runs the independent reference script on the reference scene (its default cfl, 0.5, is the
/// engine's) and returns its node-steps per second (the best of `repeat`).
pub fn reference_node_steps(
    script: &std::path::Path,
    segments_per_length: u32,
    t_end: f64,
    repeat: u32,
) -> anyhow::Result<f64> {
    use anyhow::Context;
    let out = std::process::Command::new("python3")
        .arg(script)
        .args(["--nl", &segments_per_length.to_string()])
        .args(["--t-end", &t_end.to_string()])
        .args(["--cfl", &crate::scene::DEFAULT_CFL.to_string()])
        .args(["--repeat", &repeat.max(1).to_string()])
        .output()
        .with_context(|| format!("running python3 {}", script.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "python3 {} failed ({}): {}",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'))
        .with_context(|| format!("no JSON line in the output of {}: {text}", script.display()))?;
    let v: serde_json::Value = serde_json::from_str(line)
        .with_context(|| format!("the output line of {}: {line}", script.display()))?;
    v["node_steps_per_s"]
        .as_f64()
        .with_context(|| format!("no node_steps_per_s in {line}"))
}

/// The engine's best single-thread node-steps per second on the reference scene, each
/// repetition printed.
fn engine_node_steps(segments_per_length: u32, t_end: f64, repeat: u32) -> f64 {
    let scene = reference_scene(segments_per_length, t_end);
    let mut best = 0.0f64;
    for k in 0..repeat.max(1) {
        let s = run_scene(&scene);
        let rate = s.node_steps() / s.wall_s;
        println!(
            "bench run {k}: {} nodes x {} steps in {:.3} s = {:.3e} node-steps/s (status {})",
            s.segments + 1,
            s.steps,
            s.wall_s,
            rate,
            s.status.as_str()
        );
        best = best.max(rate);
    }
    println!(
        "best: {best:.3e} node-steps/s (single thread, segments_per_length = {segments_per_length}, t_end = {t_end})"
    );
    best
}

/// Cycles (TSC ticks on x86-64, else ns) per block row of the block-tridiagonal solve on
/// `n_rows` rows, the first `coupled_share` of them coupled (a contact arc): one system at a
/// time, and `width.lanes()` systems side by side ([`crate::cpu::wide`], per row and system).
/// Best of `repeat`.
pub fn solve_rows(width: Width, n_rows: usize, repeat: u32, coupled_share: f64) -> (f64, f64) {
    use crate::cpu::profile::Profile;
    use crate::cpu::solve::{lcg, random_dominant};
    use crate::math::Vec2;
    crate::cpu::wide::with_width!(width, w => {
        use w::LANES;
        use w::lanes::{Aligned, LaneSystem};
        let mut one = random_dominant(n_rows, &mut lcg(7));
        let mut lanes = LaneSystem::new(n_rows);
        for l in 0..LANES {
            lanes.set_lane(l, &one);
        }
        let n_coupled = (coupled_share * n_rows as f64).round() as usize;
        let coupled: Vec<bool> = (0..n_rows).map(|i| i < n_coupled).collect();
        let coupled_lanes: Vec<[bool; LANES]> = coupled.iter().map(|&c| [c; LANES]).collect();
        let (mut best_one, mut best_lanes) = (u64::MAX, u64::MAX);
        for _ in 0..repeat.max(1) {
            let mut clock = Profile::new();
            for _ in 0..LANES {
                one.rhs.fill(Vec2::new(1.0, -1.0));
                one.solve(&coupled).expect("a regular system");
            }
            best_one = best_one.min(clock.lap());
            lanes.rhs.fill(Aligned([[1.0; LANES], [-1.0; LANES]]));
            assert_eq!(lanes.solve(&coupled_lanes, [true; LANES]), [None; LANES]);
            best_lanes = best_lanes.min(clock.lap());
        }
        let per = (n_rows * LANES) as f64;
        (best_one as f64 / per, best_lanes as f64 / per)
    })
}

/// Runs the reference scene `repeat` times with a [`crate::cpu::profile::Profile`] and prints
/// where the time goes, before and after the lift-off: ticks (time-stamp-counter cycles on
/// x86-64) per node-step in each phase, its share, and the solves per step and their ticks per
/// row. Each phase's figure is its least over the repetitions (the runs are the same run, so
/// each phase's least is the one least disturbed by the machine; the totals are their sums).
pub fn breakdown(segments_per_length: u32, t_end: f64, repeat: u32) -> anyhow::Result<()> {
    use crate::cpu::profile::Phase;
    let scene = reference_scene(segments_per_length, t_end);
    let (s, mut prof) = crate::cpu::run::run_scene_profiled(&scene);
    for _ in 1..repeat.max(1) {
        let (again, p) = crate::cpu::run::run_scene_profiled(&scene);
        anyhow::ensure!(
            again.steps == s.steps,
            "a repeated run took {} steps, the first {}",
            again.steps,
            s.steps
        );
        for (b, q) in prof.banks.iter_mut().zip(&p.banks) {
            for (t, u) in b.ticks.iter_mut().zip(&q.ticks) {
                *t = (*t).min(*u);
            }
        }
    }
    let unit = if crate::cpu::profile::Profile::CYCLES {
        "cycles (TSC)"
    } else {
        "ns"
    };
    let nodes = (s.segments + 1) as f64;
    println!(
        "breakdown: reference scene at {segments_per_length} per L to t = {t_end}: {} nodes, {} steps, status {}; each phase the least of {} runs",
        s.segments + 1,
        s.steps,
        s.status.as_str(),
        repeat.max(1)
    );
    for (k, bank) in prof.banks.iter().enumerate() {
        if bank.steps == 0 {
            continue;
        }
        let total: u64 = bank.ticks.iter().sum();
        let node_steps = nodes * bank.steps as f64;
        println!(
            "{} ({} steps): {:.1} {unit} per node-step",
            if k == 0 {
                "before lift-off"
            } else {
                "after lift-off"
            },
            bank.steps,
            total as f64 / node_steps
        );
        for p in Phase::ALL {
            let t = bank.ticks[p as usize];
            println!(
                "  {:<44} {:>8.1} {:>6.1} %",
                p.name(),
                t as f64 / node_steps,
                100.0 * t as f64 / total.max(1) as f64
            );
        }
        let rows = s.segments as f64;
        let per = |t: u64, calls: u64| t as f64 / (calls.max(1) as f64 * rows);
        println!(
            "  per step: {:.2} factorisations ({:.1} {unit} per row each), {:.2} substitutions ({:.1} per row each)",
            bank.factorisations as f64 / bank.steps as f64,
            per(
                bank.ticks[Phase::Factorisation as usize],
                bank.factorisations
            ),
            bank.substitutions as f64 / bank.steps as f64,
            per(bank.ticks[Phase::Substitution as usize], bank.substitutions),
        );
    }
    // Each width this processor has the instructions for (the other runs in SSE2 registers).
    for width in Width::fitting() {
        for (share, what) in [
            (1.0, "every row coupled"),
            (0.2, "a fifth of the rows coupled"),
        ] {
            let (one, lanes) = solve_rows(width, s.segments, 20, share);
            println!(
                "solve, {what}, {} rows: {one:.1} {unit} per row one system at a time, {lanes:.1} per row and system with {} side by side ({:.2}x)",
                s.segments,
                width.name(),
                one / lanes
            );
        }
    }
    Ok(())
}

/// Runs the scenes of [`sweep_scenes`] (`runs` in rows of `per_row`, at `segments_per_length`
/// to `t_end`) through the engine as a sweep runs them: on 1 thread with every run on the
/// single-run path, then on 1 thread with the lane groups at each width the processor has the
/// instructions for (runs of one segment length stepped side by side, [`crate::cpu::wide`];
/// four lanes where it has none), and on `threads` threads at the widest; prints node-steps per second of each, the lanes' gains
/// and the speed-up. With `reference`, also the independent reference script's one-core figure on the
/// reference scene at the same mesh, and each figure's ratio to it. Every variant's
/// summaries are checked to be the same (the lanes change no result).
#[allow(clippy::too_many_arguments)]
pub fn sweep_speedup(
    threads: usize,
    runs: usize,
    per_row: usize,
    segments_per_length: u32,
    t_end: f64,
    repeat: u32,
    reference: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    let scenes = sweep_scenes(runs, per_row, segments_per_length, t_end);
    let mut widths: Vec<Width> = Width::fitting().collect();
    if widths.is_empty() {
        widths.push(Width::X4);
    }
    let widest = *widths.last().expect("a width");
    let mut variants: Vec<(usize, Option<Width>)> = vec![(1, None)];
    variants.extend(widths.iter().map(|&w| (1, Some(w))));
    variants.push((threads, Some(widest)));
    let mut rates = vec![0.0f64; variants.len()];
    let mut first: Option<Vec<serde_json::Value>> = None;
    // The variants alternate, `repeat` rounds; each one's best round is reported (the VM's
    // noise only ever slows a round down).
    for round in 0..repeat.max(1) {
        for (k, &(t, lanes)) in variants.iter().enumerate() {
            let engine = Engine::cpu(Some(t))?.with_lanes(lanes);
            let how = lanes.map_or("one run per worker".to_string(), |w| {
                format!("lane groups of up to {}", w.name())
            });
            let start = std::time::Instant::now();
            let done = engine.run_all(&scenes)?;
            let wall = start.elapsed().as_secs_f64();
            let node_steps: f64 = done.iter().map(|(s, _)| s.node_steps()).sum();
            let rate = node_steps / wall;
            println!(
                "sweep bench, round {}: {} runs at {segments_per_length} per L to t = {t_end}, {t} thread(s), {how}: {wall:.2} s, {node_steps:.3e} node-steps, {rate:.3e} node-steps/s",
                round + 1,
                scenes.len(),
            );
            let results: Vec<serde_json::Value> = done
                .iter()
                .map(|(s, _)| {
                    let mut v = serde_json::to_value(s).expect("a summary serialises");
                    v.as_object_mut().map(|o| o.remove("wall_s"));
                    v
                })
                .collect();
            match &first {
                None => first = Some(results),
                Some(f) => anyhow::ensure!(*f == results, "the lanes changed a result"),
            }
            rates[k] = rates[k].max(rate);
        }
    }
    let (last, one_thread_widest) = (rates.len() - 1, rates.len() - 2);
    let per_width: Vec<String> = widths
        .iter()
        .zip(&rates[1..last])
        .map(|(w, r)| format!("{r:.3e} with up to {}", w.name()))
        .collect();
    println!(
        "best of {} rounds: {:.3e} node-steps/s on 1 thread, one run per worker; {}; {:.3e} on {threads} threads with up to {}",
        repeat.max(1),
        rates[0],
        per_width.join("; "),
        rates[last],
        widest.name()
    );
    let gains: Vec<String> = widths
        .iter()
        .zip(&rates[1..last])
        .map(|(w, r)| format!("{:.2}x with up to {}", r / rates[0], w.name()))
        .collect();
    println!(
        "lanes / one run per worker, 1 thread: {}; speed-up {threads} threads / 1 thread: {:.2}x",
        gains.join(", "),
        rates[last] / rates[one_thread_widest]
    );
    if let Some(script) = reference {
        // The reference's fixed step is not made for the snap: it is timed to at most t = 1
        // (the one-run mode's default, past lift-off and before the snap).
        let theirs = reference_node_steps(script, segments_per_length, t_end.min(1.0), 3)?;
        let with: Vec<String> = widths
            .iter()
            .zip(&rates[1..last])
            .map(|(w, r)| format!("{:.2} on 1 thread with up to {}", r / theirs, w.name()))
            .collect();
        println!(
            "reference (numba, one core, {}): {theirs:.3e} node-steps/s; sweep / reference: {:.2} on 1 thread without lanes, {}, {:.2} on {threads} threads with up to {}",
            script.display(),
            rates[0] / theirs,
            with.join(", "),
            rates[last] / theirs,
            widest.name()
        );
    }
    Ok(())
}

/// Runs per `pi2` in the sweep benchmark by default: the widest lane group's lanes, so that
/// every width can fill its groups with one chain (the same scenes on every machine).
pub const SWEEP_ROW: usize = 8;

/// `runs` scenes laid out as a phase-diagram sweep: rows of `per_row` runs of one `pi2`
/// (log-spaced over [0.1, 1] from row to row), `pi3` over [0, 1] along each row (0 where a row
/// has one run), at `segments_per_length`, to `t_end`.
pub fn sweep_scenes(
    runs: usize,
    per_row: usize,
    segments_per_length: u32,
    t_end: f64,
) -> Vec<Scene> {
    let per_row = per_row.max(1);
    let rows = runs.div_ceil(per_row).max(1);
    (0..runs)
        .map(|k| {
            let (i, j) = (k / per_row, k % per_row);
            let f2 = if rows > 1 {
                i as f64 / (rows - 1) as f64
            } else {
                0.0
            };
            let pi3 = if per_row > 1 {
                j as f64 / (per_row - 1) as f64
            } else {
                0.0
            };
            Scene {
                t_end,
                ..Scene::with_defaults(0.1 * 10f64.powf(f2), pi3, segments_per_length)
            }
        })
        .collect()
}

/// `runs` scenes on a near-square grid: `pi2` log-spaced over [0.1, 1], `pi3` over [0, 1], at
/// `segments_per_length`, to `t_end`.
pub fn bench_scenes(runs: usize, segments_per_length: u32, t_end: f64) -> Vec<Scene> {
    let n2 = (runs as f64).sqrt().ceil().max(1.0) as usize;
    let n3 = runs.div_ceil(n2);
    let mut out = Vec::with_capacity(runs);
    'grid: for i in 0..n2 {
        for j in 0..n3 {
            if out.len() == runs {
                break 'grid;
            }
            let f2 = if n2 > 1 {
                i as f64 / (n2 - 1) as f64
            } else {
                0.0
            };
            let f3 = if n3 > 1 {
                j as f64 / (n3 - 1) as f64
            } else {
                0.0
            };
            let pi2 = 0.1 * 10f64.powf(f2);
            out.push(Scene {
                t_end,
                ..Scene::with_defaults(pi2, f3, segments_per_length)
            });
        }
    }
    out
}

/// Runs [`bench_scenes`] on the first adapter with `SHADER_F64` (software ones included) and,
/// with `cpu`, the same runs on the CPU path on all cores; prints runs per second and
/// node-steps per second for each. Then again with the solve cut into at most each of
/// `chunks`, and at each workgroup size of `workgroup_sizes`, each compared run by run with
/// the rule's.
pub fn gpu_throughput(
    runs: usize,
    segments_per_length: u32,
    t_end: f64,
    cpu: bool,
    chunks: &[u32],
    workgroup_sizes: &[u32],
) -> anyhow::Result<()> {
    let scenes = bench_scenes(runs, segments_per_length, t_end);
    let ctx = Arc::new(crate::gpu::GpuContext::new()?);
    // The pipelines compiled before the timing.
    ctx.prepare(&scenes, Default::default())?;
    let gpu = Engine::on(Backend::Gpu(ctx.clone()), None)?;
    println!(
        "gpu bench: {} runs at {segments_per_length} segments per L to t = {t_end}, {}",
        scenes.len(),
        gpu.describe()
    );
    let report = |label: &str, engine: &Engine| -> anyhow::Result<Vec<RunSummary>> {
        let start = std::time::Instant::now();
        let done = engine.run_all(&scenes)?;
        let wall = start.elapsed().as_secs_f64();
        let node_steps: f64 = done.iter().map(|(s, _)| s.node_steps()).sum();
        println!(
            "{label}: {:.2} s, {:.3} runs/s, {node_steps:.3e} node-steps, {:.3e} node-steps/s",
            wall,
            done.len() as f64 / wall,
            node_steps / wall
        );
        Ok(done.into_iter().map(|(s, _)| s).collect())
    };
    let rule_wg = ctx.batch_workgroup_size(&scenes);
    let base = report(
        &format!("gpu (about sqrt(n) chunks, {rule_wg} invocations by the rule)"),
        &gpu,
    )?;
    let compare = |got: &[RunSummary]| {
        let differ = base
            .iter()
            .zip(got)
            .filter(|(a, b)| !crate::report::gpu_check::run_differences(a, b).is_empty())
            .count();
        println!(
            "  {differ} of {} runs differ from the rule's beyond the device check's tolerances",
            got.len()
        );
    };
    // The chunk counts asked for: the same runs, compared with the rule's.
    for &k in chunks {
        ctx.set_chunks(Some(k));
        let got = report(&format!("gpu (at most {k} chunks)"), &gpu);
        ctx.set_chunks(None);
        compare(&got?);
    }
    // The workgroup sizes asked for, their pipelines compiled before the timing.
    for &w in workgroup_sizes {
        ctx.set_workgroup_size(Some(w))?;
        let got = ctx
            .prepare(&scenes, Default::default())
            .map_err(anyhow::Error::from)
            .and_then(|_| report(&format!("gpu ({w} invocations per run)"), &gpu));
        ctx.set_workgroup_size(None)?;
        compare(&got?);
    }
    if cpu {
        let engine = Engine::cpu(None)?;
        report(&format!("cpu ({} threads)", engine.threads()), &engine)?;
    }
    Ok(())
}

/// What a scene pays for what it asks: the runs of [`bench_scenes`] asking only for `t_lo`
/// (`output.events = ["lift_off"]`: they end at the lift-off), asking for the summary to `t_end`
/// (both events, `numerics.stop = "t_end"`), and asking for every series at every step with
/// shape snapshots every 0.05 to `t_end`; wall time, node-steps and node-steps per second of
/// each, on the CPU path on all cores, or on the GPU path with `gpu`: there each on the
/// pipelines specialised to what the runs ask for, then on the general pipeline.
pub fn economy(runs: usize, segments_per_length: u32, t_end: f64, gpu: bool) -> anyhow::Result<()> {
    use crate::scene::{Events, Series, Stop};
    let summary: Vec<Scene> = bench_scenes(runs, segments_per_length, t_end)
        .into_iter()
        .map(|s| Scene {
            stop: Stop::TEnd,
            ..s
        })
        .collect();
    let t_lo_only: Vec<Scene> = summary
        .iter()
        .map(|s| Scene {
            events: Events {
                lift_off: true,
                snap: false,
            },
            stop: Stop::Events,
            ..*s
        })
        .collect();
    let mut all = summary.clone();
    for s in &mut all {
        for x in Series::ALL {
            s.output.request(x);
        }
        s.output.interval = 0.0;
        s.output.shape_interval = 0.05;
    }
    let engine = if gpu {
        Engine::on(Backend::Gpu(Arc::new(crate::gpu::GpuContext::new()?)), None)?
    } else {
        Engine::cpu(None)?
    };
    println!(
        "economy bench ({}): {} runs at {segments_per_length} per L, t_end = {t_end}",
        engine.describe(),
        summary.len()
    );
    use crate::gpu::step::StepVariant;
    let mut cases = vec![
        (
            "t_lo only (ends at lift-off)",
            &t_lo_only,
            StepVariant::default(),
        ),
        ("summary to t_end", &summary, StepVariant::default()),
        ("every series to t_end", &all, StepVariant::default()),
    ];
    if gpu {
        cases.push(("t_lo only, general pipeline", &t_lo_only, StepVariant::ALL));
        cases.push(("summary, general pipeline", &summary, StepVariant::ALL));
    }
    let mut rows = Vec::new();
    for (what, scenes, at_least) in cases {
        let engine = engine.clone().with_gpu_options(GpuOptions {
            at_least,
            ..GpuOptions::default()
        });
        // The pipelines are compiled before the clock starts.
        let start = std::time::Instant::now();
        let n = engine.prepare(scenes)?;
        let s = start.elapsed().as_secs_f64();
        if s > 0.01 {
            println!("  ({what}: {n} pipelines, compiled in {s:.2} s)");
        }
        let start = std::time::Instant::now();
        let (mut node_steps, mut words) = (0.0, 0usize);
        engine.run_scenes(
            scenes,
            &mut |_, s: RunSummary, rec| {
                node_steps += s.node_steps();
                words += rec.as_ref().map_or(0, recorded_words);
            },
            &std::sync::atomic::AtomicBool::new(false),
        )?;
        let wall = start.elapsed().as_secs_f64();
        let rate = node_steps / wall;
        println!(
            "  {what:<30} {wall:>8.2} s {node_steps:>11.3e} node-steps {rate:>11.3e} node-steps/s {:>8.1} MiB recorded",
            words as f64 * 8.0 / (1024.0 * 1024.0)
        );
        rows.push((wall, rate));
    }
    println!(
        "t_lo only: {:.2} of the wall time of every series; every series: {:.2} of the node-steps per second of the summary",
        rows[0].0 / rows[2].0,
        rows[2].1 / rows[1].1
    );
    if gpu {
        println!(
            "specialised / general pipeline, node-steps per second: t_lo only {:.2}, summary {:.2}",
            rows[0].1 / rows[3].1,
            rows[1].1 / rows[4].1
        );
    }
    Ok(())
}

/// f64 values a recording holds.
fn recorded_words(r: &crate::events::series::Recorded) -> usize {
    r.t.len()
        + r.scalars.iter().map(|(_, v)| v.len()).sum::<usize>()
        + r.shape_t.len()
        + r.shape_x.iter().map(Vec::len).sum::<usize>()
        + r.collapse
            .iter()
            .map(|c| 3 + c.stilde.len() + c.kappa_over_kbar.len())
            .sum::<usize>()
}
