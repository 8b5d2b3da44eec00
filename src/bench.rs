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
