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
    /// Run a grid of scenes in parallel and write one HDF5 file.
    Sweep {
        /// Sweep file (TOML): a base scene and [[sweep.axis]] tables.
        sweep: PathBuf,
        #[command(flatten)]
        flags: SweepFlags,
    },
    /// Run a suite of stiff and extreme cases and say, case by case, whether each behaved as
    /// its suite file expects; fails unless all did.
    Check {
        /// Suite file (TOML): a base scene and [[case]] tables.
        #[arg(default_value = "sweeps/extreme.toml")]
        suite: PathBuf,
        /// Worker threads on the CPU path (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Where to compute (as for `atwood sweep`).
        #[arg(long, value_enum, default_value_t = BackendArg::Cpu)]
        backend: BackendArg,
    },
    /// Run a scene at a ladder of resolutions and print the work-precision table: for each
    /// rung the steps, wall time, and the error and observed order of t_lo (against the exact
    /// value), t_star, t_kpeak and alpha (against a finer reference run).
    Converge {
        /// Converge file (TOML): a base scene and a [converge] table.
        file: PathBuf,
        /// Where to run the ladder: cpu, gpu, or both (one set of rows each). The reference run
        /// is made on the CPU path.
        #[arg(long, value_enum, default_value_t = ConvergeBackend::Cpu)]
        backend: ConvergeBackend,
        /// Write the table to this HDF5 file.
        #[arg(long, value_name = "FILE.h5")]
        out: Option<PathBuf>,
        /// Overwrite an existing --out file.
        #[arg(long)]
        force: bool,
        /// Worker threads on the CPU path (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// List the GPU adapters found, their type, and whether each has SHADER_F64.
    Info,
    /// Measure CPU node-steps per second for one run (single thread); with --gpu, runs per
    /// second and node-steps per second of an ensemble on the GPU path.
    Bench {
        /// Segments per L (default 1000; 200 with --gpu).
        #[arg(long)]
        segments_per_length: Option<u32>,
        /// End time (units of sqrt(L/a); default 1; 1.5 with --gpu).
        #[arg(long)]
        t_end: Option<f64>,
        /// Instead: an ensemble of --runs runs on the GPU path (any adapter with SHADER_F64).
        #[arg(long)]
        gpu: bool,
        /// Runs of the --gpu ensemble (pi2 log-spaced over [0.1, 1], pi3 over [0, 1]).
        #[arg(long, default_value_t = 64)]
        runs: usize,
        /// With --gpu: the same runs on the CPU path too, on all cores.
        #[arg(long)]
        cpu: bool,
        /// Repetitions; the best is reported.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
        /// Instead: a 64-run sweep at 200 segments per L on 1 and on this many threads.
        #[arg(long, value_name = "THREADS")]
        sweep: Option<usize>,
        /// Instead: the --runs runs asking only for t_lo (they end at the lift-off), for the
        /// summary to t_end, and for every series at every step to t_end (wall time and
        /// node-steps per second of each; on the GPU path with --gpu, also on the general
        /// pipeline).
        #[arg(long)]
        economy: bool,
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
            warn(std::slice::from_ref(&scene));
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
        Command::Sweep { sweep, flags } => run_sweep_command(&sweep, flags)?,
        Command::Check {
            suite,
            threads,
            backend,
        } => run_check_command(&suite, threads, backend)?,
        Command::Converge {
            file,
            backend,
            out,
            force,
            threads,
        } => run_converge_command(&file, backend, out, force, threads)?,
        Command::Info => {
            let all = atwood::gpu::adapters();
            if all.is_empty() {
                println!("no GPU adapter found: the CPU path runs everything");
            }
            for a in all {
                println!(
                    "{} ({}, {}): SHADER_F64 {}, workgroup memory {} B, storage binding {} MiB",
                    a.name,
                    a.device_type,
                    a.backend,
                    if a.shader_f64 { "yes" } else { "no" },
                    a.max_workgroup_storage,
                    a.max_storage_binding >> 20
                );
            }
            match atwood::gpu::GpuContext::with_options(false) {
                Ok(ctx) => println!(
                    "--backend auto runs on: {} ({}, {})",
                    ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
                ),
                Err(e) => println!("--backend auto runs on: the CPU path ({e})"),
            }
        }
        Command::Bench {
            segments_per_length,
            t_end,
            gpu,
            runs,
            cpu,
            repeat,
            sweep,
            economy,
        } => match (gpu, sweep) {
            _ if economy => atwood::bench::economy(
                runs,
                segments_per_length.unwrap_or(200),
                t_end.unwrap_or(1.5),
                gpu,
            )?,
            (true, _) => atwood::bench::gpu_throughput(
                runs,
                segments_per_length.unwrap_or(200),
                t_end.unwrap_or(1.5),
                cpu,
            )?,
            (false, Some(threads)) => atwood::bench::sweep_speedup(threads)?,
            (false, None) => atwood::bench::node_steps(
                segments_per_length.unwrap_or(1000),
                t_end.unwrap_or(1.0),
                repeat,
            )?,
        },
    }
    Ok(())
}

/// `--backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendArg {
    Auto,
    Cpu,
    Gpu,
}

/// The flags of `atwood sweep`.
#[derive(Debug, clap::Args)]
struct SweepFlags {
    /// Output file (default: the sweep file's name with .h5, in the current folder).
    #[arg(long, value_name = "FILE.h5")]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Continue an interrupted sweep, skipping its finished runs.
    #[arg(long)]
    resume: bool,
    /// Overwrite an existing output.
    #[arg(long)]
    force: bool,
    /// Print the number of runs, the estimated cost and memory, and stop.
    #[arg(long)]
    dry_run: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
    /// Where to compute: `auto` takes a hardware GPU adapter with SHADER_F64 and falls
    /// back to the CPU with a notice; `gpu` takes any such adapter (software ones too) or
    /// fails.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    backend: BackendArg,
}

/// `atwood converge --backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ConvergeBackend {
    Cpu,
    Gpu,
    Both,
}

fn run_converge_command(
    path: &std::path::Path,
    backend: ConvergeBackend,
    out: Option<PathBuf>,
    force: bool,
    threads: Option<usize>,
) -> Result<()> {
    use atwood::converge::{Ladder, format_table, table};
    use atwood::gpu::{BackendChoice, choose_backend};
    use rayon::prelude::*;
    let ladder = Ladder::load(path)?;
    let scenes: Vec<Scene> = ladder.rungs.iter().map(|r| r.scene).collect();
    warn(&scenes);
    if let Some(o) = &out {
        if o.is_dir() {
            anyhow::bail!("--out {}: is a directory", o.display());
        }
        if o.exists() && !force {
            anyhow::bail!("{}: exists (use --force to overwrite)", o.display());
        }
        let parent = o.parent().filter(|p| !p.as_os_str().is_empty());
        if let Some(p) = parent
            && !p.is_dir()
        {
            anyhow::bail!("--out {}: no folder {}", o.display(), p.display());
        }
    }
    // The GPU first: without one, fail before any run.
    let gpu = if matches!(backend, ConvergeBackend::Gpu | ConvergeBackend::Both) {
        match choose_backend(BackendChoice::Gpu)? {
            (atwood::gpu::Backend::Gpu(ctx), _) => Some(ctx),
            _ => unreachable!("gpu or an error"),
        }
    } else {
        None
    };
    println!(
        "atwood converge {}: {} rungs, reference at {} per L, {} (CPU path)",
        path.display(),
        ladder.rungs.len(),
        ladder.reference.segments_per_length,
        step_text(&ladder.reference)
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.map_or(0, |t| t.max(1)))
        .build()
        .context("thread pool")?;
    let on_cpu = matches!(backend, ConvergeBackend::Cpu | ConvergeBackend::Both);
    // The CPU rungs and the reference together; each run's wall time is its own.
    let mut scenes: Vec<Scene> = Vec::new();
    if on_cpu {
        scenes.extend(ladder.rungs.iter().map(|r| r.scene));
    }
    scenes.push(ladder.reference);
    let (mut done, recs): (Vec<RunSummary>, Vec<_>) = pool.install(|| {
        scenes
            .par_iter()
            .map(atwood::run::run_scene_recorded)
            .unzip()
    });
    let reference = done.pop().expect("the reference run");
    let mut rows = Vec::new();
    let mut prov = atwood::store::Provenance::default();
    if on_cpu {
        rows.extend(table(&ladder, "cpu", &done, &recs, &reference));
    }
    if let Some(ctx) = gpu {
        println!(
            "GPU path: {} ({}, {})",
            ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
        );
        // One rung at a time: the wall time of a run is then its own.
        let (mut gpu, mut recs) = (Vec::new(), Vec::new());
        for r in &ladder.rungs {
            let mut s = None;
            ctx.run_scenes(
                &[r.scene],
                atwood::gpu::step::DEFAULT_STEPS_PER_DISPATCH,
                &mut |_, x, rec| s = Some((x, rec)),
                &|| false,
            )?;
            let (x, rec) = s.context("the GPU path returned no summary")?;
            gpu.push(x);
            recs.push(rec);
        }
        rows.extend(table(&ladder, "gpu", &gpu, &recs, &reference));
        prov = atwood::gpu::Backend::Gpu(ctx).provenance();
        if on_cpu {
            prov.backend = "cpu and gpu (see /converge/backend)".into();
        }
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.9}"));
    println!(
        "reference ({} per L, {}): status {}, t_lo {}, t_star {}, t_kpeak {}, alpha {}; t_lo's error is against the exact {:.9}",
        reference.segments_per_length,
        step_text(&ladder.reference),
        reference.status.as_str(),
        opt(reference.t_lo),
        opt(reference.t_star),
        opt(reference.t_kpeak),
        opt(reference.alpha),
        reference.t_lo_theory
    );
    // A reference that failed, or measured less than the ladder, leaves errors undefined.
    if !matches!(
        reference.status,
        atwood::run::Status::Snapped | atwood::run::Status::Completed
    ) || (reference.t_star.is_none() && done.iter().any(|s| s.t_star.is_some()))
    {
        println!(
            "warning: the reference run ended {} ({}): errors against it are not defined where it measured nothing",
            reference.status.as_str(),
            reference.status_reason
        );
    }
    print!("{}", format_table(&rows));
    println!("values (t* - t = 0.01, 0.002 for the local exponent a, 0.01, 0.001 for Kbar K):");
    print!("{}", atwood::converge::format_values(&rows));
    if let Some(o) = out {
        let bytes = atwood::store::converge_file(
            &ladder.text,
            &rows,
            &reference,
            &step_text(&ladder.reference),
            &prov,
        )?;
        atwood::store::write_atomic(&o, &bytes)?;
        println!("wrote {}", o.display());
    }
    Ok(())
}

/// How a scene steps: `cfl 0.5` or `dt 1e-4`, and its scheme.
fn step_text(s: &Scene) -> String {
    match s.dt {
        Some(dt) => format!("dt {dt:e}, {}", s.scheme.name()),
        None => format!("cfl {}, {}", s.cfl, s.scheme.name()),
    }
}

/// Prints each distinct warning of `scenes` once, to stderr.
fn warn(scenes: &[Scene]) {
    let mut seen = std::collections::BTreeSet::new();
    for w in scenes.iter().flat_map(Scene::warnings) {
        if seen.insert(w.clone()) {
            eprintln!("warning: {w}");
        }
    }
}

fn backend_choice(b: BackendArg) -> atwood::gpu::BackendChoice {
    use atwood::gpu::BackendChoice;
    match b {
        BackendArg::Auto => BackendChoice::Auto,
        BackendArg::Cpu => BackendChoice::Cpu,
        BackendArg::Gpu => BackendChoice::Gpu,
    }
}

fn run_check_command(
    path: &std::path::Path,
    threads: Option<usize>,
    backend: BackendArg,
) -> Result<()> {
    use atwood::check::{Suite, report_line};
    use atwood::gpu::{Backend, choose_backend};
    use rayon::prelude::*;
    let suite = Suite::load(path)?;
    let (backend, notice) = choose_backend(backend_choice(backend))?;
    if let Some(n) = notice {
        println!("{n}");
    }
    let runnable: Vec<usize> = (0..suite.cases.len())
        .filter(|&i| suite.cases[i].scene.is_ok())
        .collect();
    println!(
        "atwood check {}: {} cases ({} to run)",
        path.display(),
        suite.cases.len(),
        runnable.len()
    );
    let scenes: Vec<Scene> = runnable
        .iter()
        .map(|&i| *suite.cases[i].scene.as_ref().expect("runnable"))
        .collect();
    let mut summaries: Vec<Option<atwood::run::RunSummary>> = vec![None; suite.cases.len()];
    match &backend {
        Backend::Cpu => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.map_or(0, |t| t.max(1)))
                .build()
                .context("thread pool")?;
            let done: Vec<_> =
                pool.install(|| scenes.par_iter().map(atwood::run::run_scene).collect());
            for (&i, s) in runnable.iter().zip(done) {
                summaries[i] = Some(s);
            }
        }
        Backend::Gpu(ctx) => {
            println!(
                "GPU path: {} ({}, {})",
                ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
            );
            ctx.run_scenes(
                &scenes,
                atwood::gpu::step::DEFAULT_STEPS_PER_DISPATCH,
                &mut |j, s, _| summaries[runnable[j]] = Some(s),
                &|| false,
            )?;
        }
    }
    let mut good = 0;
    for (case, s) in suite.cases.iter().zip(summaries) {
        let o = case.judge(s);
        good += o.problems.is_empty() as usize;
        println!("{}", report_line(case, &o));
    }
    let n = suite.cases.len();
    println!("{good} of {n} cases behaved as expected");
    if good < n {
        anyhow::bail!("{} of {n} cases did not behave as expected", n - good);
    }
    Ok(())
}

fn run_sweep_command(path: &std::path::Path, flags: SweepFlags) -> Result<()> {
    use atwood::gpu::{Backend, choose_backend};
    let SweepFlags {
        out,
        threads,
        resume,
        force,
        dry_run,
        quiet,
        backend,
    } = flags;
    use atwood::sweep::Sweep;
    use atwood::sweep::exec::{SweepOptions, run_sweep};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let sweep = Sweep::load(path)?;
    warn(&sweep.runs);
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let out = out.unwrap_or_else(|| {
        PathBuf::from(path.file_stem().unwrap_or_default()).with_extension("h5")
    });
    let (cost, memory) = sweep.estimate(threads);
    let axes: Vec<String> = sweep
        .axes
        .iter()
        .map(|a| format!("{} ({})", a.key, a.values.len()))
        .collect();
    println!(
        "atwood sweep {}: {} runs over [{}], about {cost:.2e} node-steps, about {:.1} MiB with {threads} threads",
        path.display(),
        sweep.runs.len(),
        axes.join(", "),
        memory / (1024.0 * 1024.0)
    );
    if dry_run {
        return Ok(());
    }
    let (backend, notice) = choose_backend(backend_choice(backend))?;
    if let Some(n) = notice {
        println!("{n}");
    }
    if let Backend::Gpu(ctx) = &backend {
        println!(
            "GPU path: {} ({}, {})",
            ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
        );
    }
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = stop.clone();
    // First Ctrl-C: finish the runs in flight, keep everything, write the file.
    ctrlc::set_handler(move || {
        if handler_stop.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("atwood sweep: stopping after the runs in flight (Ctrl-C again to quit now)");
    })
    .context("Ctrl-C handler")?;
    let opts = SweepOptions {
        backend,
        out: out.clone(),
        threads,
        resume,
        force,
        progress: !quiet,
    };
    let outcome = run_sweep(&sweep, &opts, &stop)?;
    let done = outcome.results.iter().filter(|r| r.is_some()).count();
    let counts: Vec<String> = outcome
        .counts
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!(
        "{}: {done}/{} runs ({} from the journal) in {:.1} s: {}",
        out.display(),
        sweep.runs.len(),
        outcome.resumed,
        outcome.wall_s,
        counts.join(", ")
    );
    print_t_lo_independence(&sweep, &outcome.results);
    if outcome.stopped {
        println!(
            "stopped: {} runs not run; continue with --resume",
            sweep.runs.len() - done
        );
    }
    Ok(())
}

/// The use case of tlo-independence.toml, for every sweep: the largest deviation of t_LO
/// from theory over the runs whose lift-off is valid, and the runs left out.
fn print_t_lo_independence(
    sweep: &atwood::sweep::Sweep,
    results: &[Option<(RunSummary, Option<atwood::events::series::Recorded>)>],
) {
    use atwood::run::Status;
    let mut worst: Option<(f64, usize)> = None;
    let mut excluded = Vec::new();
    for (i, r) in results.iter().enumerate() {
        let Some((s, _)) = r else { continue };
        // A reported t_lo is valid (runs that went slack before lift-off report none).
        match (s.status, s.t_lo_rel_err) {
            (status, Some(e)) if status != Status::UnderResolved => {
                if worst.is_none_or(|(w, _)| e.abs() > w) {
                    worst = Some((e.abs(), i));
                }
            }
            (status, e) => excluded.push(format!(
                "run {i} (pi2 = {:.4}, pi3 = {:.4}): {}{}",
                s.pi2,
                s.pi3,
                status.as_str(),
                if e.is_none() {
                    ", no lift-off measured".to_string()
                } else {
                    format!(" ({})", s.status_reason)
                }
            )),
        }
    }
    let _ = sweep;
    match worst {
        Some((w, i)) => {
            let s = &results[i].as_ref().expect("counted").0;
            println!(
                "t_LO vs theory: largest |t_lo/t_lo_theory - 1| = {w:.2e} (run {i}: pi2 = {:.4}, pi3 = {:.4}) over the resolved runs",
                s.pi2, s.pi3
            );
        }
        None => println!("t_LO vs theory: no resolved run measured a lift-off"),
    }
    if !excluded.is_empty() {
        println!("excluded from the t_LO comparison ({}):", excluded.len());
        for e in excluded {
            println!("  {e}");
        }
    }
}
