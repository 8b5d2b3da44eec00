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
