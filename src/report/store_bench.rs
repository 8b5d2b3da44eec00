//! `atwood bench --store 1000,10000,...`: what a sweep's output costs as its runs grow.
//!
//! For each size a fresh child process (`atwood bench --store-one N --store-dir DIR`) keeps `N`
//! synthetic run summaries the way a sweep keeps finished runs: each one's journal line
//! ([`Journal::append`]) and its columns ([`Results::insert`]), with a checkpoint (the
//! journal put on disk) every [`CHECKPOINT_RUNS`] runs. Then it writes a snapshot of the file
//! (as a checkpoint that finds one due does, the columns kept) and the final file (the
//! columns dropped as they are written). It prints one JSON line of figures, which the parent
//! gathers into a table ([`print_table`]). Peak memory is the child's `VmHWM` (Linux), read
//! before the snapshot and after the final write: a fresh process for each size, so one size's
//! peak is not another's.
//!
//! The summaries are the summary of one short run of the reference scene, with the axis
//! values, `t_lo` and the status of each run changed, and one run in a hundred given a reason
//! of its own (most runs of a sweep share a handful of reasons).

use crate::cpu::run::run_scene;
use crate::scene::Scene;
use crate::store::write_tree;
use crate::summary::{RunSummary, Status};
use crate::sweep::file::sweep_group;
use crate::sweep::journal::{Identity, Journal, journal_path};
use crate::sweep::results::Results;
use crate::sweep::{Sweep, grid_point};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Runs between two checkpoints of the benchmark (a sweep checkpoints by time; the runs a
/// checkpoint adds are what it costs).
pub const CHECKPOINT_RUNS: usize = 1000;

/// The figures of one size.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StoreFigures {
    /// Runs of the sweep.
    pub runs: usize,
    /// Seconds to keep [`CHECKPOINT_RUNS`] runs and checkpoint them, mean over the sweep.
    pub checkpoint_s: f64,
    /// The same, for the last [`CHECKPOINT_RUNS`] runs (the largest sweep so far).
    pub last_checkpoint_s: f64,
    /// Seconds to write a snapshot of the file with every run done.
    pub snapshot_s: f64,
    /// Seconds to write the final file.
    pub final_s: f64,
    /// Bytes of the final file.
    pub file_bytes: u64,
    /// Bytes of the journal.
    pub journal_bytes: u64,
    /// Bytes per run of the columns ([`Results::bytes_per_run`]).
    pub column_bytes_per_run: usize,
    /// Peak resident memory (bytes) with every run kept, before any file is written.
    pub peak_runs_bytes: u64,
    /// Peak resident memory (bytes) over the whole process, snapshot and final write included.
    pub peak_bytes: u64,
}

/// The text of a sweep of `runs` runs: the reference scene at 50 per L, `pi2` over `rows`
/// values and `pi3` over the rest.
fn sweep_text(runs: usize) -> String {
    let rows = (1..=100)
        .rev()
        .find(|&r| runs.is_multiple_of(r))
        .unwrap_or(1);
    format!(
        "[chain]\npi2 = 0.15915494309189535\npi3 = 0.0\n\n[numerics]\nsegments_per_length = 50\n\n[[sweep.axis]]\nkey = \"chain.pi2\"\nlog = [0.05, 1.0]\nn = {rows}\n\n[[sweep.axis]]\nkey = \"chain.pi3\"\nlin = [0.0, 1.0]\nn = {}\n",
        runs / rows
    )
}

/// Peak resident memory of this process (bytes; 0 where `/proc` does not say).
pub fn peak_resident_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(0, |kib| kib * 1024)
}

/// The synthetic summary of run `i`.
fn synthetic(template: &RunSummary, sweep: &Sweep, i: usize) -> RunSummary {
    let point = grid_point(&sweep.axes, i);
    let status = Status::ALL[i % Status::ALL.len()];
    let mut s = RunSummary {
        pi2: point[0],
        pi3: point[1],
        status,
        t_lo: template.t_lo.map(|t| t * (1.0 + 1e-3 * point[1])),
        ..template.clone()
    };
    if i.is_multiple_of(100) {
        s.status_reason = format!("{} (run {i})", template.status_reason);
    }
    s
}

/// The figures of one size, in this process (the child's part): files under `dir`.
pub fn store_one(runs: usize, dir: &Path) -> anyhow::Result<StoreFigures> {
    anyhow::ensure!(runs >= 1, "--store-one: at least one run");
    let path = dir.join(format!("store-{runs}.toml"));
    let text = sweep_text(runs);
    std::fs::write(&path, &text)?;
    let sweep = Sweep::from_text(&path, &text)?;
    anyhow::ensure!(
        sweep.runs.len() == runs,
        "the synthetic sweep has {runs} runs"
    );
    let template = run_scene(&Scene {
        t_end: 0.5,
        ..Scene::with_defaults(0.5 / std::f64::consts::PI, 0.0, 50)
    });
    let out = dir.join(format!("store-{runs}.h5"));
    let id = Identity::of(&sweep);
    let mut journal = Journal::start(&journal_path(&out), &id, true)?;
    let mut results = Results::of(&sweep, false);
    let (mut total, mut batches, mut last) = (0.0, 0usize, 0.0);
    let mut batch = Instant::now();
    for i in 0..runs {
        let s = synthetic(&template, &sweep, i);
        journal.append(i, &id.scene(i), &s, None)?;
        results.insert(i, &s, None);
        if (i + 1).is_multiple_of(CHECKPOINT_RUNS) || i + 1 == runs {
            journal.sync()?;
            let t = batch.elapsed().as_secs_f64() * CHECKPOINT_RUNS as f64
                / ((i % CHECKPOINT_RUNS) + 1) as f64;
            total += t;
            batches += 1;
            last = t;
            batch = Instant::now();
        }
    }
    let peak_runs_bytes = peak_resident_bytes();
    let column_bytes_per_run = results.bytes_per_run();
    let prov = crate::store::Provenance::default();
    let t = Instant::now();
    write_tree(&out, sweep_group(&sweep, &results, &prov))?;
    let snapshot_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let tree = sweep_group(&sweep, &results, &prov);
    drop(results);
    write_tree(&out, tree)?;
    let final_s = t.elapsed().as_secs_f64();
    let figures = StoreFigures {
        runs,
        checkpoint_s: total / batches as f64,
        last_checkpoint_s: last,
        snapshot_s,
        final_s,
        file_bytes: std::fs::metadata(&out)?.len(),
        journal_bytes: std::fs::metadata(journal.path())?.len(),
        column_bytes_per_run,
        peak_runs_bytes,
        peak_bytes: peak_resident_bytes(),
    };
    journal.finish()?;
    std::fs::remove_file(&out)?;
    std::fs::remove_file(&path)?;
    Ok(figures)
}

/// Runs [`store_one`] for each of `sizes` in a child process of this executable, and prints
/// the table.
pub fn store_scaling(sizes: &[usize]) -> anyhow::Result<()> {
    anyhow::ensure!(!sizes.is_empty(), "--store: give at least one run count");
    let exe = std::env::current_exe()?;
    let dir = tempfile::tempdir()?;
    let mut rows = Vec::new();
    for &n in sizes {
        let out = std::process::Command::new(&exe)
            .args(["bench", "--store-one", &n.to_string(), "--store-dir"])
            .arg(dir.path())
            .output()?;
        anyhow::ensure!(
            out.status.success(),
            "the benchmark of {n} runs failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let line = String::from_utf8_lossy(&out.stdout);
        let f: StoreFigures = serde_json::from_str(line.trim())?;
        rows.push(f);
    }
    print_table(&rows);
    Ok(())
}

/// The table of [`store_scaling`]: each figure, and each per run.
pub fn print_table(rows: &[StoreFigures]) {
    const MIB: f64 = 1024.0 * 1024.0;
    println!(
        "checkpoint: {CHECKPOINT_RUNS} runs kept (journal line and columns) and the journal put on disk"
    );
    println!(
        "{:>9} {:>12} {:>12} {:>11} {:>11} {:>10} {:>11} {:>10} {:>10} {:>9}",
        "runs",
        "checkpoint s",
        "last ckpt s",
        "snapshot s",
        "final s",
        "file MiB",
        "journal MiB",
        "peak MiB",
        "runs MiB",
        "peak B/run"
    );
    for r in rows {
        println!(
            "{:>9} {:>12.4} {:>12.4} {:>11.3} {:>11.3} {:>10.1} {:>11.1} {:>10.1} {:>10.1} {:>9.0}",
            r.runs,
            r.checkpoint_s,
            r.last_checkpoint_s,
            r.snapshot_s,
            r.final_s,
            r.file_bytes as f64 / MIB,
            r.journal_bytes as f64 / MIB,
            r.peak_bytes as f64 / MIB,
            r.peak_runs_bytes as f64 / MIB,
            r.peak_bytes as f64 / r.runs as f64,
        );
    }
    if let (Some(a), Some(b)) = (rows.first(), rows.last())
        && b.runs > a.runs
    {
        let k = b.runs as f64 / a.runs as f64;
        println!(
            "from {} to {} runs ({k:.0}x): checkpoint {:.2}x, final write {:.1}x, file {:.1}x, peak memory {:.1}x",
            a.runs,
            b.runs,
            b.last_checkpoint_s / a.last_checkpoint_s,
            b.final_s / a.final_s,
            b.file_bytes as f64 / a.file_bytes as f64,
            b.peak_bytes as f64 / a.peak_bytes as f64,
        );
    }
    println!(
        "(columns: {} bytes per run)",
        rows.first().map_or(0, |r| r.column_bytes_per_run)
    );
}
