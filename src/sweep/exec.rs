//! Running a sweep: all runs in parallel on the CPU (rayon), a journal of finished runs for
//! `--resume`, atomic checkpoints of the HDF5 file, progress, and a clean stop on request.
//!
//! Runs are independent and each is single-threaded, so results do not depend on the number
//! of threads or the order in which runs finish (only `wall_s` does).
//!
//! The journal `OUT.journal` beside the output holds one JSON line per finished run (its index,
//! summary and recorded series), flushed as each run ends; `--resume` reads it back and skips
//! those runs. A line cut short by a kill is ignored (that run is simply run again). The HDF5
//! file is rebuilt from all finished runs every [`CHECKPOINT_SECONDS`] and at the end,
//! written to a temporary file and renamed.

use super::Sweep;
use super::file::{RunResult, sweep_file};
use crate::engine::{Engine, EngineError};
use crate::events::series::Recorded;
use crate::store::{Provenance, StoreError, write_atomic};
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Seconds between two checkpoints of the HDF5 file.
pub const CHECKPOINT_SECONDS: f64 = 10.0;
/// Seconds between two progress lines when stderr is not a terminal.
pub const PLAIN_PROGRESS_SECONDS: f64 = 10.0;

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Output file.
    pub out: PathBuf,
    /// Continue from the journal of an interrupted sweep.
    pub resume: bool,
    /// Overwrite an existing output.
    pub force: bool,
    /// Show progress on stderr.
    pub progress: bool,
    /// Where the runs are computed.
    pub engine: Engine,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepRunError {
    /// The output exists and neither `--force` nor `--resume` was given.
    #[error("{0}: exists; pass --force to overwrite it or --resume to continue it")]
    Exists(PathBuf),
    /// `--resume` without a journal to resume from.
    #[error("{0}: no journal of an interrupted sweep to resume")]
    NothingToResume(PathBuf),
    /// The journal belongs to another sweep.
    #[error("{path}: the journal is of another sweep ({runs} runs, not {expected})")]
    OtherSweep {
        /// The journal.
        path: PathBuf,
        /// Runs it names.
        runs: usize,
        /// Runs of this sweep.
        expected: usize,
    },
    /// Writing failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The journal could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The engine failed (the runs finished before are kept).
    #[error(transparent)]
    Engine(#[from] EngineError),
}

/// One journal line.
#[derive(Debug, Serialize, Deserialize)]
struct Entry {
    index: usize,
    runs: usize,
    summary: RunSummary,
    recorded: Option<Recorded>,
}

/// What a sweep produced.
#[derive(Debug)]
pub struct SweepOutcome {
    /// Per run: its summary and series, or `None` if it did not run (stopped).
    pub results: Vec<Option<RunResult>>,
    /// Whether the sweep was stopped before all runs finished.
    pub stopped: bool,
    /// Runs by status.
    pub counts: BTreeMap<&'static str, usize>,
    /// Runs taken from the journal rather than run.
    pub resumed: usize,
    /// Wall-clock time of this invocation (s).
    pub wall_s: f64,
}

impl SweepOutcome {
    /// One line: the output, the runs done (and from the journal), the wall time, the counts
    /// by status.
    pub fn describe(&self, out: &Path, runs: usize) -> String {
        let done = self.results.iter().filter(|r| r.is_some()).count();
        let counts: Vec<String> = self
            .counts
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        format!(
            "{}: {done}/{runs} runs ({} from the journal) in {:.1} s: {}",
            out.display(),
            self.resumed,
            self.wall_s,
            counts.join(", ")
        )
    }
}

/// The journal path beside an output.
pub fn journal_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map_or("out".into(), |f| f.to_string_lossy().to_string());
    out.with_file_name(format!("{name}.journal"))
}

fn failed(s: &RunSummary) -> bool {
    !s.status.is_good()
}

/// Runs `sweep`; stops starting new runs once `stop` is set.
pub fn run_sweep(
    sweep: &Sweep,
    opts: &SweepOptions,
    stop: &AtomicBool,
) -> Result<SweepOutcome, SweepRunError> {
    let start = Instant::now();
    let n = sweep.runs.len();
    let journal = journal_path(&opts.out);
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| SweepRunError::Io { path, source }
    };
    let mut results: Vec<Option<RunResult>> = vec![None; n];
    if opts.resume {
        let file = std::fs::File::open(&journal)
            .map_err(|_| SweepRunError::NothingToResume(journal.clone()))?;
        for line in std::io::BufReader::new(file).lines() {
            let Ok(line) = line else { break };
            // A line cut short by a kill does not parse: that run runs again.
            let Ok(e) = serde_json::from_str::<Entry>(&line) else {
                continue;
            };
            if e.runs != n || e.index >= n {
                return Err(SweepRunError::OtherSweep {
                    path: journal,
                    runs: e.runs,
                    expected: n,
                });
            }
            results[e.index] = Some((e.summary, e.recorded));
        }
    } else if (opts.out.exists() || journal.exists()) && !opts.force {
        return Err(SweepRunError::Exists(opts.out.clone()));
    } else if journal.exists() {
        std::fs::remove_file(&journal).map_err(io(&journal))?;
    }
    let resumed = results.iter().filter(|r| r.is_some()).count();
    let todo: Vec<usize> = (0..n).filter(|&i| results[i].is_none()).collect();
    let mut journal_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&journal)
        .map_err(io(&journal))?;

    let progress = Progress::new(
        opts.progress,
        n,
        resumed,
        results.iter().flatten().filter(|r| failed(&r.0)).count(),
    );
    let mut last_checkpoint = Instant::now();
    let mut outcome_err = None;
    let prov = opts.engine.provenance();
    let scenes: Vec<_> = todo.iter().map(|&i| sweep.runs[i]).collect();
    let ran = opts.engine.run_scenes(
        &scenes,
        &mut |j, s, rec| {
            let i = todo[j];
            let entry = Entry {
                index: i,
                runs: n,
                summary: s,
                recorded: rec,
            };
            let line = serde_json::to_string(&entry).expect("summaries serialise");
            if let Err(e) = writeln!(journal_file, "{line}").and_then(|_| journal_file.flush()) {
                outcome_err.get_or_insert(SweepRunError::Io {
                    path: journal.clone(),
                    source: e,
                });
                stop.store(true, Ordering::Relaxed);
            }
            progress.finished(failed(&entry.summary));
            results[i] = Some((entry.summary, entry.recorded));
            if last_checkpoint.elapsed().as_secs_f64() >= CHECKPOINT_SECONDS {
                last_checkpoint = Instant::now();
                if let Err(e) = journal_file
                    .sync_data()
                    .map_err(io(&journal))
                    .and_then(|_| checkpoint(sweep, &results, &opts.out, &prov))
                {
                    outcome_err.get_or_insert(e);
                    stop.store(true, Ordering::Relaxed);
                }
            }
        },
        stop,
    );
    if let Err(e) = ran {
        outcome_err.get_or_insert(e.into());
    }
    progress.done();
    if let Some(e) = outcome_err {
        if matches!(e, SweepRunError::Engine(_)) {
            // The device failed: the runs finished before it are kept in the file.
            let _ = journal_file.sync_data();
            let _ = checkpoint(sweep, &results, &opts.out, &prov);
        }
        return Err(e);
    }
    journal_file.sync_data().map_err(io(&journal))?;
    checkpoint(sweep, &results, &opts.out, &prov)?;
    let stopped = results.iter().any(|r| r.is_none());
    if !stopped {
        // Finished: the file is complete, the journal is no longer needed.
        std::fs::remove_file(&journal).map_err(io(&journal))?;
    }
    let mut counts = BTreeMap::new();
    for (s, _) in results.iter().flatten() {
        *counts.entry(s.status.as_str()).or_insert(0) += 1;
    }
    Ok(SweepOutcome {
        results,
        stopped,
        counts,
        resumed,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

fn checkpoint(
    sweep: &Sweep,
    results: &[Option<RunResult>],
    out: &Path,
    prov: &Provenance,
) -> Result<(), SweepRunError> {
    let bytes = sweep_file(sweep, results, prov)?;
    write_atomic(out, &bytes)?;
    Ok(())
}

/// Progress on stderr: a bar on a terminal, periodic plain lines otherwise.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    plain: Option<std::sync::Mutex<PlainState>>,
    failures: std::sync::atomic::AtomicUsize,
    total: usize,
}

struct PlainState {
    done: usize,
    last: Instant,
    start: Instant,
    done_at_start: usize,
}

impl Progress {
    fn new(enabled: bool, total: usize, done: usize, failures: usize) -> Progress {
        use std::io::IsTerminal;
        let terminal = std::io::stderr().is_terminal();
        let bar = (enabled && terminal).then(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} runs, {msg}, ETA {eta}",
                )
                .expect("a valid template"),
            );
            bar.set_position(done as u64);
            bar.set_message(format!("{failures} failed"));
            bar
        });
        let plain = (enabled && !terminal).then(|| {
            std::sync::Mutex::new(PlainState {
                done,
                last: Instant::now(),
                start: Instant::now(),
                done_at_start: done,
            })
        });
        Progress {
            bar,
            plain,
            failures: failures.into(),
            total,
        }
    }

    fn finished(&self, failed: bool) {
        if failed {
            self.failures.fetch_add(1, Ordering::Relaxed);
        }
        let failures = self.failures.load(Ordering::Relaxed);
        if let Some(bar) = &self.bar {
            bar.inc(1);
            bar.set_message(format!("{failures} failed"));
        }
        if let Some(p) = &self.plain {
            let mut p = p.lock().expect("not poisoned");
            p.done += 1;
            if p.last.elapsed() >= Duration::from_secs_f64(PLAIN_PROGRESS_SECONDS)
                || p.done == self.total
            {
                p.last = Instant::now();
                let rate = (p.done - p.done_at_start) as f64 / p.start.elapsed().as_secs_f64();
                let eta = (self.total - p.done) as f64 / rate.max(1e-9);
                eprintln!(
                    "atwood sweep: {}/{} runs done, {failures} failed, ETA {eta:.0} s",
                    p.done, self.total
                );
            }
        }
    }

    fn done(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}
