//! The `atwood` command line: parse, call the library, print. No numerics here.

use anyhow::{Context, Result};
use atwood::run::{RunSummary, run_scene_recorded};
use atwood::scene::Scene;
use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "atwood",
    version,
    about = "A chain over a frictionless pulley, pulled at constant acceleration"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scene on the CPU and print a summary.
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Override a scene key, e.g. --set chain.pi2=0.5 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
        /// Write the summary and the series the scene asks for to this HDF5 file.
        #[arg(long, value_name = "FILE.h5")]
        out: Option<PathBuf>,
        /// Overwrite an existing --out file.
        #[arg(long)]
        force: bool,
    },
    /// Measure CPU node-steps per second for one run (single thread).
    Bench {
        /// Segments per L.
        #[arg(long, default_value_t = 1000)]
        segments_per_length: u32,
        /// End time (units of sqrt(L/a)).
        #[arg(long, default_value_t = 1.0)]
        t_end: f64,
        /// Repetitions; the best is reported.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
}

fn print_summary(s: &RunSummary) {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
    let rel = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:+.2e}"));
    println!(
        "atwood run: pi2 = {:.6}, pi3 = {:.6}, pulled side {:.4} L, {} segments ({} per L, R/ds = {:.1})",
        s.pi2, s.pi3, s.pulled_length, s.segments, s.segments_per_length, s.segments_per_radius
    );
    println!(
        "  status        {} ({})",
        s.status.as_str(),
        s.status_reason
    );
    if let Some(t) = s.status_time {
        println!("  status at     tbar = {t:.6}");
    }
    println!(
        "  time          tbar = {:.6} of {:.6}, {} steps (dt {:.2e} .. {:.2e}), {:.3} s wall",
        s.t_final, s.t_end, s.steps, s.dt_min, s.dt_max, s.wall_s
    );
    println!(
        "  lift-off      tbar_LO = {} (theory {:.6}, rel. err {})",
        opt(s.t_lo),
        s.t_lo_theory,
        rel(s.t_lo_rel_err)
    );
    println!(
        "  hanging len.  s_C(t_LO) = {} L (theory {:.6}, rel. err {})",
        opt(s.s_c_lo),
        s.s_c_lo_theory,
        rel(s.s_c_lo_rel_err)
    );
    let window =
        |w: Option<[f64; 2]>| w.map_or("-".to_string(), |w| format!("[{:.6}, {:.6}]", w[0], w[1]));
    println!(
        "  snap          t* = {}, alpha = {} over {} (p = 8: t* = {}, alpha = {})",
        opt(s.t_star),
        opt(s.alpha),
        window(s.alpha_window),
        opt(s.t_star_p8),
        opt(s.alpha_p8)
    );
    println!(
        "                t_kpeak = {}, t_reversal = {}, beta = {}",
        opt(s.t_kpeak),
        opt(s.t_reversal),
        opt(s.beta)
    );
    if !s.alpha_local.is_empty() {
        let pairs: Vec<String> = s
            .alpha_local
            .iter()
            .map(|[tau, a]| format!("{tau:.2e}:{a:.3}"))
            .collect();
        println!(
            "                local exponent (t*-t : alpha) {}",
            pairs.join(" ")
        );
    }
    println!(
        "  constraints   max |len - ds|/ds = {:.2e}, Newton <= {} iterations",
        s.max_length_residual, s.newton_iters_max
    );
    println!(
        "  tension       min {:.4e}, max {:.4e} (rho a L)",
        s.min_tension, s.max_tension
    );
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene: path,
            set,
            json,
            out,
            force,
        } => {
            let scene = Scene::load(&path, &set)?;
            if let Some(out) = &out
                && out.exists()
                && !force
            {
                anyhow::bail!("{}: exists; pass --force to overwrite it", out.display());
            }
            let (summary, recorded) = run_scene_recorded(&scene);
            if let Some(out) = &out {
                // The scene as run: the file, then the overrides.
                let mut text = std::fs::read_to_string(&path)
                    .with_context(|| format!("{}: cannot read", path.display()))?;
                for o in &set {
                    text.push_str(&format!("\n# --set {o}"));
                }
                let bytes = atwood::store::run_file(&summary, recorded.as_ref(), &text)?;
                atwood::store::write_atomic(out, &bytes)?;
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&summary).context("summary to JSON")?
                );
            } else {
                print_summary(&summary);
            }
        }
        Command::Bench {
            segments_per_length,
            t_end,
            repeat,
        } => atwood::bench::node_steps(segments_per_length, t_end, repeat)?,
    }
    Ok(())
}
