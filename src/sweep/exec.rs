//! Running a sweep: all runs through the [`Engine`], a journal of finished runs for
//! `--resume` ([`super::journal`]), checkpoints, snapshots of the HDF5 file, progress, and a
//! clean stop on request.
//!
//! Before anything is created the outputs are checked (only a regular file the user meant is
//! ever replaced: [`crate::store::check_target`]) and the backend is asked whether it runs every
//! scene. The journal beside the output holds one checksummed line per finished run, written
//! as each run ends, and the process's lock for the whole sweep; a checkpoint puts the lines
//! written since the last one on disk (every [`CHECKPOINT_SECONDS`]), so its cost is that of
//! the runs it adds, whatever the sweep's size. The finished runs are kept in columns
//! ([`Results`]). The HDF5 file is written from them at the end, and as a snapshot of the
//! runs so far when a checkpoint finds one due ([`Snapshots`]): a whole file each time,
//! written to a temporary file and renamed, but spaced so that at most
//! [`SNAPSHOT_TIME_SHARE`] of the sweep's time goes to them. Once complete the journal is
//! removed.

use super::Sweep;
use super::file::sweep_group;
pub use super::journal::journal_path;
use super::journal::{Identity, Journal, JournalError, Resumed};
use super::results::Results;
use super::shard::{self, Shard};
use crate::engine::{Engine, EngineError};
use crate::report::lift_off::Independence;
use crate::store::{Provenance, StoreError, TargetError, check_target, write_tree};
use crate::summary::RunSummary;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Seconds between two checkpoints (the journal's new lines put on disk), and the least
/// between two snapshots of the HDF5 file.
pub const CHECKPOINT_SECONDS: f64 = 10.0;
/// The largest share of a sweep's wall time spent writing snapshots of its file: a snapshot
/// waits at least its predecessor's writing time divided by this share.
pub const SNAPSHOT_TIME_SHARE: f64 = 0.05;
/// Seconds between two progress lines when stderr is not a terminal.
pub const PLAIN_PROGRESS_SECONDS: f64 = 10.0;

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Output file.
    pub out: PathBuf,
    /// Continue from the journal of an interrupted sweep.
    pub resume: bool,
    /// Overwrite an existing output (a regular file) and start over.
    pub force: bool,
    /// Resume a journal written by another engine build.
    pub allow_other_build: bool,
    /// Show progress on stderr.
    pub progress: bool,
    /// Where the runs are computed.
    pub engine: Engine,
    /// Run only this share of the runs (`--shard`; none: all), and write the file the merge
    /// takes ([`super::shard`]).
    pub shard: Option<Shard>,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepRunError {
    /// The output exists and neither `--force` nor `--resume` was given.
    #[error("{0}: exists; pass --force to overwrite it or --resume to continue it")]
    Exists(PathBuf),
    /// The output or the journal may not be written there.
    #[error(transparent)]
    Target(#[from] TargetError),
    /// The journal refused.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// Writing failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The engine failed (the runs finished before are kept).
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// A shard's output is not this shard's.
    #[error("{0}")]
    Shard(String),
}

/// What a sweep produced.
#[derive(Debug)]
pub struct SweepOutcome {
    /// The t_LO comparison of the finished runs.
    pub independence: Independence,
    /// Whether the sweep was stopped before all its runs (its shard's) finished.
    pub stopped: bool,
    /// This process's runs: all, or its shard's.
    pub own: usize,
    /// Its runs not run (stopped).
    pub not_run: usize,
    /// Runs by status.
    pub counts: BTreeMap<&'static str, usize>,
    /// Runs taken from the journal rather than run.
    pub resumed: usize,
    /// What the journal held that was not trusted (its runs ran again).
    pub journal_warning: Option<String>,
    /// Wall-clock time of this invocation (s).
    pub wall_s: f64,
}

impl SweepOutcome {
    /// One line: the output, the runs done (and from the journal), the wall time, the counts
    /// by status.
    pub fn describe(&self, out: &Path, runs: usize) -> String {
        let done = self.own - self.not_run;
        let of = if self.own == runs {
            format!("{runs}")
        } else {
            format!("{} (this shard's, of {runs})", self.own)
        };
        let counts: Vec<String> = self
            .counts
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        format!(
            "{}: {done}/{of} runs ({} from the journal) in {:.1} s: {}",
            out.display(),
            self.resumed,
            self.wall_s,
            counts.join(", ")
        )
    }
}

fn failed(s: &RunSummary) -> bool {
    !s.status.is_good()
}

/// Takes the outputs of `sweep` for this process: checks them, then starts or resumes the
/// journal (which holds the lock from here on).
fn take_outputs(
    sweep: &Sweep,
    opts: &SweepOptions,
    results: &mut Results,
) -> Result<(Journal, Resumed, Identity), SweepRunError> {
    let journal = journal_path(&opts.out);
    let inputs = [sweep.path.as_path()];
    // Only a regular file the user meant is replaced: never the input, a folder, a device, a
    // link; the journal's path likewise.
    check_target(&opts.out, true, &inputs)?;
    check_target(&journal, true, &inputs)?;
    if !opts.resume && !opts.force && opts.out.exists() {
        return Err(SweepRunError::Exists(opts.out.clone()));
    }
    let id = Identity {
        shard: opts.shard,
        ..Identity::of(sweep)
    };
    Ok(if opts.resume {
        match Journal::resume(&journal, &id, opts.allow_other_build, results) {
            Ok((j, r)) => (j, r, id),
            // A shard without a journal (a Slurm task started, or sent again after it was
            // done): it starts from what its file holds, or from nothing.
            Err(JournalError::NothingToResume(_)) if opts.shard.is_some() => {
                // The file is checked before a journal is created: a file of another sweep
                // leaves nothing behind. Its runs then go into the new journal (a later resume
                // reads the journal).
                let mut found = Vec::new();
                shard::results_in(&opts.out, &id, &mut |i, s, rec| found.push((i, s, rec)))
                    .map_err(SweepRunError::Shard)?;
                let mut j = Journal::start(&journal, &id, true)?;
                for (i, s, rec) in found {
                    j.append(i, &id.scene(i), &s, rec.as_ref())?;
                    results.insert(i, &s, rec);
                }
                (j, Resumed::default(), id)
            }
            Err(e) => return Err(e.into()),
        }
    } else {
        let j = Journal::start(&journal, &id, opts.force)?;
        (j, Resumed::default(), id)
    })
}

/// When the next snapshot of the file is due: [`CHECKPOINT_SECONDS`] after the last one, and
/// no sooner than its writing time over [`SNAPSHOT_TIME_SHARE`]. A snapshot rewrites the whole
/// file (its cost grows with the sweep's runs), so this keeps their total at most that share
/// of the sweep's time, whatever its size.
#[derive(Debug)]
struct Snapshots {
    last: Instant,
    cost: Duration,
}

impl Snapshots {
    fn due(&self) -> bool {
        let wait = CHECKPOINT_SECONDS.max(self.cost.as_secs_f64() / SNAPSHOT_TIME_SHARE);
        self.last.elapsed().as_secs_f64() >= wait
    }

    /// Writes a snapshot at the checkpoint of instant `at` and times it. The next is counted
    /// from `at`, so that a cheap file is written at every checkpoint interval.
    fn write(
        &mut self,
        at: Instant,
        write: impl FnOnce() -> Result<(), SweepRunError>,
    ) -> Result<(), SweepRunError> {
        let start = Instant::now();
        let written = write();
        self.last = at;
        self.cost = start.elapsed();
        written
    }
}

/// Runs `sweep`; stops starting new runs once `stop` is set.
pub fn run_sweep(
    sweep: &Sweep,
    opts: &SweepOptions,
    stop: &AtomicBool,
) -> Result<SweepOutcome, SweepRunError> {
    let start = Instant::now();
    let n = sweep.runs.len();
    // The backend's refusal comes before any output is created.
    opts.engine.check(&sweep.runs)?;
    let mut results = Results::of(sweep, opts.shard.is_some());
    let (mut journal, taken, id) = take_outputs(sweep, opts, &mut results)?;
    let journal_warning = taken.warning();
    let resumed = results.count_done();
    // This process's runs: all, or its shard's.
    let own = opts.shard.map_or_else(|| vec![true; n], |s| s.owned(sweep));
    let own_count = own.iter().filter(|&&o| o).count();
    let todo: Vec<usize> = (0..n).filter(|&i| own[i] && !results.is_done(i)).collect();
    let progress = Progress::new(opts.progress, own_count, resumed, results.failures());
    let mut last_checkpoint = Instant::now();
    let mut snapshots = Snapshots {
        last: Instant::now(),
        cost: Duration::ZERO,
    };
    let mut outcome_err: Option<SweepRunError> = None;
    let prov = opts.engine.provenance();
    // A fresh sweep runs every scene: no copy of them.
    let scenes: std::borrow::Cow<[_]> = if todo.len() == n {
        std::borrow::Cow::Borrowed(&sweep.runs)
    } else {
        todo.iter().map(|&i| sweep.runs[i]).collect()
    };
    let ran = opts.engine.run_scenes(
        &scenes,
        &mut |j, s, rec| {
            let i = todo[j];
            let failure = failed(&s);
            match journal.append(i, &id.scene(i), &s, rec.as_ref()) {
                Ok(()) => results.insert(i, &s, rec),
                Err(e) => {
                    outcome_err.get_or_insert(e.into());
                    stop.store(true, Ordering::Relaxed);
                }
            }
            progress.finished(failure);
            if last_checkpoint.elapsed().as_secs_f64() >= CHECKPOINT_SECONDS {
                last_checkpoint = Instant::now();
                let mut saved = journal.sync().map_err(SweepRunError::from);
                if saved.is_ok() && snapshots.due() {
                    saved = snapshots.write(last_checkpoint, || {
                        write_file(sweep, &results, opts, &id, &prov)
                    });
                }
                if let Err(e) = saved {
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
            let _ = journal.sync();
            let _ = write_file(sweep, &results, opts, &id, &prov);
        }
        return Err(e);
    }
    journal.sync()?;
    let not_run = (0..n).filter(|&i| own[i] && !results.is_done(i)).count();
    let counts = results.counts();
    let independence = results.independence().clone();
    let tree = file_tree(sweep, &results, opts, &id, &prov);
    // The columns go as they are written.
    drop(results);
    write_tree(&opts.out, tree)?;
    let stopped = not_run > 0;
    if !stopped {
        // Finished: the file is complete, the journal is no longer needed.
        journal.finish()?;
    }
    Ok(SweepOutcome {
        own: own_count,
        not_run,
        independence,
        stopped,
        counts,
        resumed,
        journal_warning,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// The file's tree of `results` so far (with a shard's `/shard` group).
fn file_tree(
    sweep: &Sweep,
    results: &Results,
    opts: &SweepOptions,
    id: &Identity,
    prov: &Provenance,
) -> crate::store::Group {
    let mut tree = sweep_group(sweep, results, prov);
    if let Some(s) = &opts.shard {
        tree.add(shard::shard_group(s, id, results));
    }
    tree
}

/// Writes the file of `results` so far.
fn write_file(
    sweep: &Sweep,
    results: &Results,
    opts: &SweepOptions,
    id: &Identity,
    prov: &Provenance,
) -> Result<(), SweepRunError> {
    write_tree(&opts.out, file_tree(sweep, results, opts, id, prov))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn after(secs: f64, cost: f64) -> Snapshots {
        Snapshots {
            last: Instant::now() - Duration::from_secs_f64(secs),
            cost: Duration::from_secs_f64(cost),
        }
    }

    #[test]
    fn snapshots_wait_for_the_checkpoint_interval_and_for_their_own_cost() {
        // A cheap file: every checkpoint interval.
        assert!(!after(0.5 * CHECKPOINT_SECONDS, 0.01).due());
        assert!(after(CHECKPOINT_SECONDS, 0.01).due());
        // A file that takes 2 s to write: no sooner than 2 s / share (40 s), so that at most
        // that share of the time goes to snapshots.
        let wait = 2.0 / SNAPSHOT_TIME_SHARE;
        assert!(wait > CHECKPOINT_SECONDS);
        assert!(!after(0.9 * wait, 2.0).due());
        assert!(after(1.01 * wait, 2.0).due());
    }

    #[test]
    fn a_cheap_snapshot_comes_at_every_checkpoint() {
        // Counted from the checkpoint that wrote it, not from the end of its write: the next
        // checkpoint, CHECKPOINT_SECONDS later, finds the next one due.
        let at = Instant::now() - Duration::from_secs_f64(CHECKPOINT_SECONDS);
        let mut s = after(100.0, 0.0);
        s.write(at, || {
            std::thread::sleep(Duration::from_millis(20));
            Ok(())
        })
        .unwrap();
        assert!(s.due());
    }

    #[test]
    fn a_snapshot_is_timed_even_when_it_fails() {
        let mut s = after(100.0, 0.0);
        let r = s.write(Instant::now(), || {
            std::thread::sleep(Duration::from_millis(20));
            Err(SweepRunError::Shard("refused".into()))
        });
        assert!(r.is_err());
        assert!(s.cost >= Duration::from_millis(20));
        assert!(!s.due());
    }
}
