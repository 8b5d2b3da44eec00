//! The `atwood` command line: parse, call the library, print. No numerics here.

use anyhow::{Context, Result};
use atwood::engine::{BackendChoice, Engine};
use atwood::scene::Scene;
use atwood::summary::RunSummary;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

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
        /// Overwrite an existing --out file (and with --plot, its picture).
        #[arg(long)]
        force: bool,
        /// With --out: draw the run's picture next to it (the output's name with .svg;
        /// `atwood plot`).
        #[arg(long, requires = "out")]
        plot: bool,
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
    /// Print (or write with -o, or submit with --submit) the script that runs a sweep as a
    /// Slurm job array of --tasks shards, each with --resume, and merges them once the array
    /// has succeeded (docs/cluster.md).
    Slurm {
        /// Sweep file (TOML).
        sweep: PathBuf,
        /// Array tasks: the sweep's shards.
        #[arg(long)]
        tasks: usize,
        /// One GPU per task (--gres=gpu:1), the tasks on the GPU path.
        #[arg(long)]
        gpu: bool,
        /// At most this many tasks at once (the array's %K).
        #[arg(long)]
        throttle: Option<usize>,
        /// The tasks' time limit (Slurm's --time: HH:MM:SS, D-HH:MM:SS, ...).
        #[arg(long, value_parser = slurm_time_arg)]
        time: Option<String>,
        /// The partition.
        #[arg(long)]
        partition: Option<String>,
        /// The merged file (default: the sweep file's name with .h5, in the current folder;
        /// the shards and the job files go beside it).
        #[arg(long = "merged", value_name = "FILE.h5")]
        merged: Option<PathBuf>,
        /// Write the script here instead of printing it.
        #[arg(short = 'o', long = "out", value_name = "SCRIPT.sh")]
        out: Option<PathBuf>,
        /// Submit it (writes it first: -o, default NAME.slurm.sh).
        #[arg(long)]
        submit: bool,
        /// Overwrite an existing script.
        #[arg(long)]
        force: bool,
    },
    /// Merge the files of a sweep's shards (`atwood sweep --shard I/N`) into the file the
    /// sweep writes in one process; checks that they are of one sweep and engine build and
    /// hold every run once, and writes nothing otherwise.
    Merge {
        /// The merged file.
        out: PathBuf,
        /// The shards' files.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Overwrite an existing merged file.
        #[arg(long)]
        force: bool,
    },
    /// Draw the picture of a file atwood wrote: a sweep's regime map with the exact
    /// compression boundary and a field as colour, or a field against its one long axis.
    Plot {
        /// The HDF5 file: a sweep, run or converge file.
        file: PathBuf,
        /// The picture: .svg (default: the file's name with .svg) or .png.
        #[arg(short = 'o', long = "out", value_name = "OUT.svg|OUT.png")]
        out: Option<PathBuf>,
        /// The summary field drawn as colour, or against the axis (default: t_star on a map,
        /// t_lo_rel_err on curves, where stored).
        #[arg(long)]
        field: Option<String>,
        /// Instead of the picture: the chain in motion, one frame per shape snapshot, as a GIF
        /// (a run file that recorded `shape`).
        #[arg(long, value_name = "OUT.gif", conflicts_with_all = ["out", "field"])]
        movie: Option<PathBuf>,
        /// Overwrite an existing picture.
        #[arg(long)]
        force: bool,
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
        /// Runs of the --gpu ensemble (pi2 log-spaced over [0.1, 1], pi3 over [0, 1]; default
        /// 64) and of --sweep (rows of --row runs of one pi2, pi3 over [0, 1]; default 16).
        #[arg(long)]
        runs: Option<usize>,
        /// With --sweep: runs per row of one pi2 (default 8; 1 makes a sweep over pi2 alone,
        /// every run on its own chain).
        #[arg(long, requires = "sweep", value_parser = clap::value_parser!(u32).range(1..=1024))]
        row: Option<u32>,
        /// With --gpu: the same runs on the CPU path too, on all cores.
        #[arg(long)]
        cpu: bool,
        /// Repetitions; the best is reported.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
        /// Instead: --runs runs (default 16) at --segments-per-length (default 1000) to --t-end
        /// (default 1): on 1 thread without and with lane groups, and on this many threads.
        #[arg(long, value_name = "THREADS")]
        sweep: Option<usize>,
        /// Instead: where a single run's time goes (cycles per node-step by phase, before and
        /// after the lift-off), on the reference scene.
        #[arg(long)]
        breakdown: bool,
        /// Also run the independent reference script (reference_throughput.py, numba) on the
        /// same scene and print the ratio of the two figures.
        #[arg(long, value_name = "SCRIPT")]
        reference: Option<PathBuf>,
        /// Instead: the --runs runs asking only for t_lo (they end at the lift-off), for the
        /// summary to t_end, and for every series at every step to t_end (wall time and
        /// node-steps per second of each; on the GPU path with --gpu, also on the general
        /// pipeline).
        #[arg(long)]
        economy: bool,
        /// Instead, with --gpu: the device check. The adapter; --compare-runs runs at 200 per L
        /// (or --segments-per-length where less) to their events on both paths, compared run
        /// by run as the tests compare them; then --runs runs (default 4096) at
        /// --segments-per-length (default 1000) to their events, timed; last, one JSON line.
        #[arg(long, requires = "gpu")]
        check: bool,
        /// Runs compared by --check (default 64).
        #[arg(long, requires = "check")]
        compare_runs: Option<usize>,
        /// Instead, with --gpu: the bytes the step kernel moves through its node and row
        /// planes per node-step, phase by phase, counted by the kernel over --steps steps of
        /// the reference scene at --segments-per-length (default 1000) from rest.
        #[arg(long, requires = "gpu")]
        traffic: bool,
        /// Steps counted by --traffic (default 200).
        #[arg(long, requires = "traffic")]
        steps: Option<u32>,
        /// With --gpu: the ensemble again with the partitioned solve split into at most each of
        /// these chunk counts (1 to 64, comma-separated), after the default rule (about
        /// sqrt(n)); each is timed and compared run by run with the rule's.
        #[arg(long, requires = "gpu", value_delimiter = ',')]
        chunks: Vec<u32>,
        /// With --gpu: the ensemble again at each of these workgroup sizes (64, 128 or 256
        /// invocations per run, comma-separated), after the default rule; each is timed and
        /// compared run by run with the rule's.
        #[arg(long, requires = "gpu", value_delimiter = ',', value_parser = workgroup_size_arg)]
        workgroup_sizes: Vec<u32>,
        /// Instead: what a sweep's output costs at each of these run counts (comma-separated,
        /// for example 1000,10000,100000,1000000) with synthetic summaries: checkpoint time,
        /// snapshot and final write times, file size and peak memory, each size in a fresh
        /// process.
        #[arg(long, value_delimiter = ',')]
        store: Vec<usize>,
        /// One size of --store, in this process (what --store runs in each child).
        #[arg(long, hide = true, requires = "store_dir")]
        store_one: Option<usize>,
        /// The scratch folder of --store-one.
        #[arg(long, hide = true)]
        store_dir: Option<PathBuf>,
    },
}

/// `--time` of `atwood slurm`.
fn slurm_time_arg(s: &str) -> Result<String, String> {
    atwood::sweep::slurm::check_time(s).map(|_| s.to_string())
}

/// `atwood slurm`: the job array's script, printed, written or submitted.
#[allow(clippy::too_many_arguments)]
fn slurm_command(
    path: &Path,
    tasks: usize,
    gpu: bool,
    throttle: Option<usize>,
    time: Option<String>,
    partition: Option<String>,
    merged: Option<PathBuf>,
    out: Option<PathBuf>,
    submit: bool,
    force: bool,
) -> Result<()> {
    use atwood::sweep::slurm::{SlurmJob, plain_name};
    let sweep = atwood::sweep::Sweep::load(path)?;
    if tasks == 0 || tasks > sweep.runs.len() {
        anyhow::bail!(
            "--tasks {tasks}: give 1 to {} (the sweep's runs)",
            sweep.runs.len()
        );
    }
    if throttle == Some(0) {
        anyhow::bail!("--throttle 0: give at least 1 task at once");
    }
    let merged = merged.unwrap_or_else(|| {
        PathBuf::from(path.file_stem().unwrap_or_default()).with_extension("h5")
    });
    let stem = merged.file_stem().unwrap_or_default().to_string_lossy();
    if !plain_name(&stem) || merged.file_name() != Some(merged.as_os_str()) {
        anyhow::bail!(
            "--merged {}: a file name in the current folder whose stem has only letters, digits, '.', '_' and '-' (it names the job files and logs)",
            merged.display()
        );
    }
    if let Some(p) = partition.as_deref().filter(|p| !plain_name(p)) {
        anyhow::bail!("--partition {p}: letters, digits, '.', '_' and '-' only");
    }
    let abs = |p: &Path| std::path::absolute(p).with_context(|| p.display().to_string());
    let job = SlurmJob {
        sweep: abs(path)?,
        dir: abs(Path::new("."))?,
        out: merged.clone(),
        atwood: std::env::current_exe().context("the atwood binary's path")?,
        tasks,
        throttle,
        gpu,
        time,
        partition,
    };
    let script = job.script();
    let target = out.or_else(|| submit.then(|| merged.with_extension("slurm.sh")));
    let Some(target) = target else {
        print!("{script}");
        return Ok(());
    };
    atwood::store::check_target(&target, force, &[path])?;
    atwood::store::write_atomic(&target, script.as_bytes())?;
    println!("atwood slurm: wrote {}", target.display());
    if submit {
        let run = std::process::Command::new("bash")
            .arg(&target)
            .output()
            .context("bash runs the script")?;
        if !run.status.success() {
            anyhow::bail!(
                "submitting {} failed: {}",
                target.display(),
                String::from_utf8_lossy(&run.stderr).trim()
            );
        }
        print!("{}", String::from_utf8_lossy(&run.stdout));
    }
    Ok(())
}

/// `--shard I/N` or `--shard slurm`.
fn shard_arg(s: &str) -> Result<atwood::sweep::shard::Shard, String> {
    atwood::sweep::shard::Shard::parse(s)
}

/// A workgroup size the step kernel is compiled for (`--workgroup-sizes`).
fn workgroup_size_arg(s: &str) -> Result<u32, String> {
    use atwood::gpu::step::WORKGROUP_SIZES;
    let w: u32 = s.parse().map_err(|e| format!("{s:?}: {e}"))?;
    if WORKGROUP_SIZES.contains(&w) {
        Ok(w)
    } else {
        Err(format!("{w} invocations: allowed are {WORKGROUP_SIZES:?}"))
    }
}

fn print_summary(s: &RunSummary) {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
    // A value with its error bar where the scene asked for one.
    let bar = |v: Option<f64>, e: Option<f64>| match e {
        Some(e) if v.is_some() => format!("{} +- {e:.1e}", opt(v)),
        _ => opt(v),
    };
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
        "  regime        {} ({}){}",
        s.regime.as_str(),
        s.health.as_str(),
        s.t_compress.map_or(String::new(), |t| format!(
            ", tension negative at tbar = {t:.6}"
        ))
    );
    println!(
        "  time          tbar = {:.6} of {:.6}, {} steps (dt {:.2e} .. {:.2e}), {:.3} s wall",
        s.t_final, s.t_end, s.steps, s.dt_min, s.dt_max, s.wall_s
    );
    println!(
        "  lift-off      tbar_LO = {} (theory {:.6}, rel. err {})",
        bar(s.t_lo, s.t_lo_err),
        s.t_lo_theory,
        rel(s.t_lo_rel_err)
    );
    println!(
        "  hanging len.  s_C(t_LO) = {} L (theory {:.6}, rel. err {})",
        bar(s.s_c_lo, s.s_c_lo_err),
        s.s_c_lo_theory,
        rel(s.s_c_lo_rel_err)
    );
    let window =
        |w: Option<[f64; 2]>| w.map_or("-".to_string(), |w| format!("[{:.6}, {:.6}]", w[0], w[1]));
    println!(
        "  snap          t* = {}, alpha = {} over {} (p = 8: t* = {}, alpha = {})",
        bar(s.t_star, s.t_star_err),
        bar(s.alpha, s.alpha_err),
        window(s.alpha_window),
        opt(s.t_star_p8),
        opt(s.alpha_p8)
    );
    println!(
        "                t_kpeak = {}, t_reversal = {}, beta = {}",
        bar(s.t_kpeak, s.t_kpeak_err),
        opt(s.t_reversal),
        bar(s.beta, s.beta_err)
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

/// What a command-line program owes the shell before it starts: a closed pipe ends it quietly
/// (`atwood run ... | head`), as it does any Unix filter, instead of a panic on the next print;
/// and the Vulkan loader finds a runtime folder, so that it does not print that
/// `XDG_RUNTIME_DIR` is invalid while adapters are listed.
fn prepare_process() {
    #[cfg(unix)]
    // SAFETY: called first thing in `main`, before any other thread exists; restores the
    // default action of SIGPIPE, which the Rust runtime sets to ignore.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_dir());
        // SAFETY: getuid cannot fail.
        let uid = unsafe { libc::getuid() };
        let dir = std::env::temp_dir().join(format!("atwood-runtime-{uid}"));
        let made = dir.is_dir() || std::fs::DirBuilder::new().mode(0o700).create(&dir).is_ok();
        if !valid && made {
            // SAFETY: as above, no other thread exists yet to read the environment.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}

fn main() -> Result<()> {
    prepare_process();
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scene: path,
            set,
            json,
            out,
            force,
            plot,
        } => run_command(&path, &set, json, out.as_deref(), force, plot)?,
        Command::Sweep { sweep, flags } => sweep_command(&sweep, flags)?,
        Command::Check {
            suite,
            threads,
            backend,
        } => check_command(&suite, threads, backend)?,
        Command::Converge {
            file,
            backend,
            out,
            force,
            threads,
        } => converge_command(&file, backend, out, force, threads)?,
        Command::Plot {
            file,
            out,
            field,
            movie,
            force,
        } => plot_command(
            &file,
            &atwood::plot::PlotOptions {
                out,
                field,
                movie,
                force,
            },
        )?,
        Command::Slurm {
            sweep,
            tasks,
            gpu,
            throttle,
            time,
            partition,
            merged,
            out,
            submit,
            force,
        } => slurm_command(
            &sweep, tasks, gpu, throttle, time, partition, merged, out, submit, force,
        )?,
        Command::Merge { out, shards, force } => {
            let m = atwood::sweep::shard::merge(&out, &shards, force)?;
            println!(
                "atwood merge: {} runs from {} shards into {}",
                m.runs,
                m.shards,
                out.display()
            );
        }
        Command::Info => info_command(),
        Command::Bench {
            segments_per_length,
            t_end,
            gpu,
            runs,
            row,
            cpu,
            repeat,
            sweep,
            economy,
            breakdown,
            reference,
            check,
            compare_runs,
            traffic,
            steps,
            chunks,
            workgroup_sizes,
            store,
            store_one,
            store_dir,
        } => {
            use atwood::report::{bench, store_bench};
            match (gpu, sweep) {
                _ if store_one.is_some() => {
                    let (n, dir) = (store_one.unwrap_or(0), store_dir.unwrap_or_default());
                    let f = store_bench::store_one(n, &dir)?;
                    println!("{}", serde_json::to_string(&f)?);
                }
                _ if !store.is_empty() => store_bench::store_scaling(&store)?,
                _ if traffic => {
                    use atwood::report::gpu_check::{print_traffic, traffic_count};
                    let scene = bench::reference_scene(segments_per_length.unwrap_or(1000), 1.0e9);
                    print_traffic(&traffic_count(&scene, steps.unwrap_or(200))?)?;
                }
                _ if check => {
                    let spl = segments_per_length.unwrap_or(1000);
                    atwood::report::gpu_check::device_check(
                        compare_runs.unwrap_or(64),
                        spl.min(200),
                        runs.unwrap_or(4096),
                        spl,
                    )?;
                }
                _ if economy => bench::economy(
                    runs.unwrap_or(64),
                    segments_per_length.unwrap_or(200),
                    t_end.unwrap_or(1.5),
                    gpu,
                )?,
                (true, _) => bench::gpu_throughput(
                    runs.unwrap_or(64),
                    segments_per_length.unwrap_or(200),
                    t_end.unwrap_or(1.5),
                    cpu,
                    &chunks,
                    &workgroup_sizes,
                )?,
                (false, Some(threads)) => bench::sweep_speedup(
                    threads,
                    runs.unwrap_or(16),
                    row.map_or(bench::SWEEP_ROW, |r| r as usize),
                    segments_per_length.unwrap_or(1000),
                    t_end.unwrap_or(1.0),
                    repeat,
                    reference.as_deref(),
                )?,
                _ if breakdown => bench::breakdown(
                    segments_per_length.unwrap_or(1000),
                    t_end.unwrap_or(1.5),
                    repeat,
                )?,
                (false, None) => bench::node_steps(
                    segments_per_length.unwrap_or(1000),
                    t_end.unwrap_or(1.0),
                    repeat,
                    reference.as_deref(),
                )?,
            }
        }
    }
    Ok(())
}

fn run_command(
    path: &Path,
    set: &[String],
    json: bool,
    out: Option<&Path>,
    force: bool,
    plot: bool,
) -> Result<()> {
    let scene = Scene::load(path, set)?;
    warn(std::slice::from_ref(&scene));
    if let Some(out) = out {
        atwood::store::check_target(out, force, &[path])?;
    }
    // The picture's target is checked before the run, as the output's is.
    let picture = out.filter(|_| plot).map(atwood::plot::default_out);
    if let Some(p) = &picture {
        atwood::store::check_target(p, force, &[path])?;
    }
    let (mut summary, recorded) = atwood::cpu::run::run_scene_recorded(&scene);
    if scene.error_estimate {
        let coarse = atwood::cpu::run::run_scene(&atwood::summary::error::coarse_scene(&scene));
        summary = atwood::summary::error::with_error_bars(summary, &coarse);
    }
    if let Some(out) = out {
        let text = Scene::source_text(path, set)?;
        let bytes = atwood::store::run::run_file(&summary, recorded.as_ref(), &text)?;
        atwood::store::write_atomic(out, &bytes)?;
    }
    if json {
        println!("{}", summary.to_json());
    } else {
        print_summary(&summary);
    }
    if let (Some(out), Some(p)) = (out, picture) {
        let opts = atwood::plot::PlotOptions::picture(p, force);
        // With --json, stdout holds the JSON alone: the picture's lines go to stderr.
        let done = atwood::plot::plot(out, &opts)?;
        let lines = plot_lines(out, &done);
        if json {
            eprint!("{lines}");
        } else {
            print!("{lines}");
        }
    }
    Ok(())
}

fn info_command() {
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
    // What `--backend auto` takes (Engine::choose with BackendChoice::Auto).
    match atwood::gpu::GpuContext::with_options(false) {
        Ok(ctx) => println!(
            "--backend auto runs on: {} ({}, {})",
            ctx.adapter.name, ctx.adapter.device_type, ctx.adapter.backend
        ),
        Err(e) => println!("--backend auto runs on: the CPU path ({e})"),
    }
}

/// `--backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendArg {
    Auto,
    Cpu,
    Gpu,
}

impl From<BackendArg> for BackendChoice {
    fn from(b: BackendArg) -> Self {
        match b {
            BackendArg::Auto => BackendChoice::Auto,
            BackendArg::Cpu => BackendChoice::Cpu,
            BackendArg::Gpu => BackendChoice::Gpu,
        }
    }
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
    /// Continue an interrupted sweep, skipping its finished runs (its journal must be of this
    /// sweep and this engine build).
    #[arg(long)]
    resume: bool,
    /// With --resume: take the results of a journal written by another engine build.
    #[arg(long, requires = "resume")]
    allow_other_build: bool,
    /// Overwrite an existing output.
    #[arg(long)]
    force: bool,
    /// Print the number of runs, the estimated cost and memory, and stop.
    #[arg(long)]
    dry_run: bool,
    /// No progress output.
    #[arg(long)]
    quiet: bool,
    /// At the end, draw the sweep's picture next to its output (the output's name with .svg;
    /// `atwood plot`).
    #[arg(long)]
    plot: bool,
    /// Run only share I of N of the runs (balanced by estimated cost), into a file of its own
    /// (default NAME.shardIofN.h5) that `atwood merge` takes; `slurm` takes I and N from the
    /// Slurm array task.
    #[arg(long, value_name = "I/N|slurm", value_parser = shard_arg, conflicts_with = "plot")]
    shard: Option<atwood::sweep::shard::Shard>,
    /// Start a sweep whose estimate is beyond the sizes that need confirming (node-steps,
    /// memory, output size).
    #[arg(long)]
    yes: bool,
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

fn converge_command(
    path: &Path,
    backend: ConvergeBackend,
    out: Option<PathBuf>,
    force: bool,
    threads: Option<usize>,
) -> Result<()> {
    use atwood::report::converge::{Ladder, converge_file, format_table, format_values, run};
    let ladder = Ladder::load(path)?;
    let scenes: Vec<Scene> = ladder.rungs.iter().map(|r| r.scene).collect();
    warn(&scenes);
    if let Some(o) = &out {
        atwood::store::check_target(o, force, &[path])?;
    }
    // The GPU first: without one, fail before any run.
    let gpu = match backend {
        ConvergeBackend::Gpu | ConvergeBackend::Both => {
            Some(Engine::choose(BackendChoice::Gpu, threads)?.0)
        }
        ConvergeBackend::Cpu => None,
    };
    let cpu = match backend {
        ConvergeBackend::Cpu | ConvergeBackend::Both => Some(Engine::cpu(threads)?),
        ConvergeBackend::Gpu => None,
    };
    println!(
        "atwood converge {}: {} rungs, reference at {} per L, {} (CPU path)",
        path.display(),
        ladder.rungs.len(),
        ladder.reference.segments_per_length,
        atwood::report::converge::step_text(&ladder.reference)
    );
    if let Some(g) = &gpu {
        println!("{}", g.describe());
    }
    let c = run(&ladder, cpu.as_ref(), gpu.as_ref(), threads)?;
    println!("{}", c.reference_line());
    if let Some(w) = c.reference_warning() {
        println!("{w}");
    }
    print!("{}", format_table(&c.rows));
    println!("values (t* - t = 0.01, 0.002 for the local exponent a, 0.01, 0.001 for Kbar K):");
    print!("{}", format_values(&c.rows));
    if let Some(o) = out {
        atwood::store::write_atomic(&o, &converge_file(&ladder.text, &c)?)?;
        println!("wrote {}", o.display());
    }
    Ok(())
}

/// Prints each distinct warning of `scenes` once, to stderr.
fn warn(scenes: &[Scene]) {
    for w in atwood::scene::distinct_warnings(scenes) {
        eprintln!("warning: {w}");
    }
}

/// The engine `--backend` asks for, with its notice and where it runs printed.
fn engine(backend: BackendArg, threads: Option<usize>) -> Result<Engine> {
    let (engine, notice) = Engine::choose(backend.into(), threads)?;
    if let Some(n) = notice {
        println!("{n}");
    }
    if engine.gpu().is_some() {
        println!("{}", engine.describe());
    }
    Ok(engine)
}

fn check_command(path: &Path, threads: Option<usize>, backend: BackendArg) -> Result<()> {
    use atwood::report::check::{Suite, report_line, run};
    let suite = Suite::load(path)?;
    let engine = engine(backend, threads)?;
    println!(
        "atwood check {}: {} cases ({} to run)",
        path.display(),
        suite.cases.len(),
        suite.runnable()
    );
    let outcomes = run(&suite, &engine)?;
    let mut good = 0;
    for (case, o) in suite.cases.iter().zip(&outcomes) {
        good += o.problems.is_empty() as usize;
        println!("{}", report_line(case, o));
    }
    let n = suite.cases.len();
    println!("{good} of {n} cases behaved as expected");
    if good < n {
        anyhow::bail!("{} of {n} cases did not behave as expected", n - good);
    }
    Ok(())
}

fn sweep_command(path: &Path, flags: SweepFlags) -> Result<()> {
    use atwood::sweep::Sweep;
    use atwood::sweep::exec::{SweepOptions, run_sweep};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let SweepFlags {
        out,
        threads,
        resume,
        allow_other_build,
        force,
        dry_run,
        quiet,
        plot,
        shard,
        yes,
        backend,
    } = flags;
    let sweep = Sweep::load(path)?;
    warn(&sweep.runs);
    let out = out.unwrap_or_else(|| {
        let whole = PathBuf::from(path.file_stem().unwrap_or_default()).with_extension("h5");
        match shard {
            Some(s) => s.default_out(&whole),
            None => whole,
        }
    });
    // The picture's target is checked before anything runs, as the output's is.
    let picture = plot.then(|| atwood::plot::default_out(&out));
    if let Some(p) = &picture {
        atwood::store::check_target(p, force, &[path])?;
    }
    let n_threads = atwood::engine::thread_count(threads);
    let e = sweep.estimate(n_threads);
    let mib = |b: f64| b / (1024.0 * 1024.0);
    println!(
        "atwood sweep {}: {} runs over [{}], about {:.2e} node-steps, about {:.1} MiB with {n_threads} threads, an output of about {:.1} MiB",
        path.display(),
        sweep.runs.len(),
        sweep.describe_axes(),
        e.node_steps,
        mib(e.memory),
        mib(e.output_bytes)
    );
    // The time of a big sweep, from a rate measured now (small ones are not worth the measure).
    if e.node_steps > atwood::sweep::CONFIRM_NODE_STEPS / 100.0 {
        let rate = atwood::sweep::measured_rate();
        println!(
            "  about {:.0} s on the CPU path with {n_threads} threads (measured {rate:.2e} node-steps/s on one)",
            e.node_steps / (rate * n_threads as f64)
        );
    }
    if dry_run {
        return Ok(());
    }
    if let Some(why) = e.needs_confirming()
        && !yes
    {
        anyhow::bail!(
            "{}: a big sweep ({why}); pass --yes to start it (--dry-run shows the estimate)",
            path.display()
        );
    }
    let engine = engine(backend, threads)?;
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
        engine,
        out: out.clone(),
        resume,
        force,
        allow_other_build,
        progress: !quiet,
        shard,
    };
    let outcome = run_sweep(&sweep, &opts, &stop)?;
    if let Some(w) = &outcome.journal_warning {
        eprintln!("warning: {w}");
    }
    println!("{}", outcome.describe(&out, sweep.runs.len()));
    print!("{}", outcome.independence);
    if let Some(p) = picture {
        plot_command(&out, &atwood::plot::PlotOptions::picture(p, force))?;
    }
    if outcome.stopped {
        // A script must tell a stopped sweep from a finished one: the status of an interrupt.
        eprintln!(
            "stopped: {} runs not run; {} holds the runs so far; continue with: atwood sweep {} --out {}{} --resume",
            outcome.not_run,
            out.display(),
            path.display(),
            out.display(),
            shard.map_or(String::new(), |s| format!(
                " --shard {}/{}",
                s.index, s.count
            ))
        );
        std::process::exit(EXIT_INTERRUPTED);
    }
    Ok(())
}

/// `atwood plot`: draws the picture and says what it shows and what it leaves out.
fn plot_command(file: &Path, opts: &atwood::plot::PlotOptions) -> Result<()> {
    let done = atwood::plot::plot(file, opts)?;
    print!("{}", plot_lines(file, &done));
    Ok(())
}

/// What `atwood plot` says: the picture written, what it shows, what it leaves out.
fn plot_lines(file: &Path, done: &atwood::plot::Plotted) -> String {
    let mut s = format!(
        "atwood plot {}: wrote {}\n",
        file.display(),
        done.out.display()
    );
    for d in &done.drawn {
        s += &format!("  {d}\n");
    }
    for n in &done.notes {
        s += &format!("  not drawn: {n}\n");
    }
    s
}

/// Exit status of a sweep stopped by Ctrl-C, as shells report a command ended by SIGINT.
const EXIT_INTERRUPTED: i32 = 130;
