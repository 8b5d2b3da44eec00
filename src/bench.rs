//! `atwood bench`: CPU node-steps per second for one run on one thread.

use crate::run::run_scene;
use crate::scene::Scene;

/// Runs the reference scene (`pi2 = 1/(2 pi)`, `pi3 = 0`) at `segments_per_length` to
/// `t_end`, `repeat` times on this thread, and prints the best node-steps per second.
pub fn node_steps(segments_per_length: u32, t_end: f64, repeat: u32) -> anyhow::Result<()> {
    let scene = Scene {
        t_end,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, segments_per_length)
    };
    let mut best = 0.0f64;
    for k in 0..repeat.max(1) {
        let s = run_scene(&scene);
        let node_steps = (s.segments + 1) as f64 * s.steps as f64;
        let rate = node_steps / s.wall_s;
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
    Ok(())
}

/// The sweep of the parallel benchmark: 64 runs at 200 segments per L (pi2 log-spaced over
/// [0.1, 1], pi3 over [0, 1], to tbar = 1.5, past lift-off and into the snap).
pub const SWEEP_BENCH: &str = r#"
[chain]
pi2 = 0.15915494309189535
[numerics]
segments_per_length = 200
t_end = 1.5
[[sweep.axis]]
key = "chain.pi2"
log = [0.1, 1.0]
n = 8
[[sweep.axis]]
key = "chain.pi3"
lin = [0.0, 1.0]
n = 8
"#;

/// Runs [`SWEEP_BENCH`] on 1 and on `threads` threads and prints node-steps per second and
/// the speed-up.
pub fn sweep_speedup(threads: usize) -> anyhow::Result<()> {
    use crate::sweep::Sweep;
    use crate::sweep::exec::{SweepOptions, run_sweep};
    let sweep = Sweep::from_text(std::path::Path::new("bench-sweep.toml"), SWEEP_BENCH)?;
    let dir = std::env::temp_dir().join(format!("atwood-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut rates = Vec::new();
    for t in [1, threads] {
        let opts = SweepOptions {
            backend: crate::gpu::Backend::Cpu,
            out: dir.join(format!("t{t}.h5")),
            threads: t,
            resume: false,
            force: true,
            progress: false,
        };
        let out = run_sweep(&sweep, &opts, &std::sync::atomic::AtomicBool::new(false))?;
        let node_steps: f64 = out
            .results
            .iter()
            .flatten()
            .map(|(s, _)| (s.segments + 1) as f64 * s.steps as f64)
            .sum();
        let rate = node_steps / out.wall_s;
        println!(
            "sweep bench: {} runs, {t} thread(s): {:.2} s, {node_steps:.3e} node-steps, {rate:.3e} node-steps/s",
            sweep.runs.len(),
            out.wall_s
        );
        rates.push(rate);
    }
    println!(
        "speed-up {threads} threads / 1 thread: {:.2}x",
        rates[1] / rates[0]
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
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
/// node-steps per second for each.
pub fn gpu_throughput(
    runs: usize,
    segments_per_length: u32,
    t_end: f64,
    cpu: bool,
) -> anyhow::Result<()> {
    use rayon::prelude::*;
    let scenes = bench_scenes(runs, segments_per_length, t_end);
    let ctx = crate::gpu::GpuContext::new()?;
    println!(
        "gpu bench: {} runs at {segments_per_length} segments per L to t = {t_end}, adapter {} ({}, {})",
        scenes.len(),
        ctx.adapter.name,
        ctx.adapter.device_type,
        ctx.adapter.backend
    );
    let start = std::time::Instant::now();
    let mut summaries = vec![None; scenes.len()];
    ctx.run_scenes(
        &scenes,
        crate::gpu::step::DEFAULT_STEPS_PER_DISPATCH,
        &mut |i, s, _| summaries[i] = Some(s),
        &|| false,
    )?;
    let wall = start.elapsed().as_secs_f64();
    let report = |label: &str, wall: f64, s: &[crate::run::RunSummary]| {
        let node_steps: f64 = s
            .iter()
            .map(|s| (s.segments + 1) as f64 * s.steps as f64)
            .sum();
        println!(
            "{label}: {:.2} s, {:.3} runs/s, {node_steps:.3e} node-steps, {:.3e} node-steps/s",
            wall,
            s.len() as f64 / wall,
            node_steps / wall
        );
    };
    let gpu: Vec<_> = summaries.into_iter().flatten().collect();
    report("gpu", wall, &gpu);
    if cpu {
        let start = std::time::Instant::now();
        let cpu: Vec<_> = scenes.par_iter().map(crate::run::run_scene).collect();
        let threads = rayon::current_num_threads();
        report(
            &format!("cpu ({threads} threads)"),
            start.elapsed().as_secs_f64(),
            &cpu,
        );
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
    use rayon::prelude::*;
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
    let ctx = if gpu {
        Some(crate::gpu::GpuContext::new()?)
    } else {
        None
    };
    let path = if gpu {
        format!(
            "GPU path, {}",
            ctx.as_ref().map_or("", |c| c.adapter.name.as_str())
        )
    } else {
        format!("CPU path, {} threads", rayon::current_num_threads())
    };
    println!(
        "economy bench ({path}): {} runs at {segments_per_length} per L, t_end = {t_end}",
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
        if let Some(ctx) = &ctx {
            // The pipelines are compiled before the clock starts.
            let start = std::time::Instant::now();
            let n = ctx.prepare(scenes, at_least)?;
            let s = start.elapsed().as_secs_f64();
            if s > 0.01 {
                println!("  ({what}: {n} pipelines, compiled in {s:.2} s)");
            }
        }
        let start = std::time::Instant::now();
        let mut node_steps = 0.0;
        let mut words = 0usize;
        match &ctx {
            None => {
                let done: Vec<_> = scenes
                    .par_iter()
                    .map(crate::run::run_scene_recorded)
                    .collect();
                for (s, rec) in &done {
                    node_steps += (s.segments + 1) as f64 * s.steps as f64;
                    words += rec.as_ref().map_or(0, recorded_words);
                }
            }
            Some(ctx) => {
                ctx.run_scenes_with(
                    scenes,
                    crate::gpu::step::DEFAULT_STEPS_PER_DISPATCH,
                    crate::gpu::step::default_hist_cap(scenes),
                    at_least,
                    &mut |_, s, rec| {
                        node_steps += (s.segments + 1) as f64 * s.steps as f64;
                        words += rec.as_ref().map_or(0, recorded_words);
                    },
                    &|| false,
                )?;
            }
        }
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
