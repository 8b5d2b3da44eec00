//! Sweeps larger than one machine (docs/cluster.md): `atwood sweep SWEEP.toml --shard I/N` runs
//! a deterministic share of the runs, balanced by their estimated cost, and writes a file of its
//! own (the sweep's layout, with `done = 0` for the runs of other shards) that also carries what
//! the merge needs (`/shard`: the sweep's identity and each finished run as exact JSON).
//! `atwood merge OUT.h5 SHARD.h5...` checks that the shards are of one sweep and hold every run
//! once, then writes the file the single-process sweep writes.

use super::journal::Identity;
use super::results::Results;
use super::{Sweep, run_cost};
use crate::events::series::Recorded;
use crate::store::read::{H5, ReadError};
use crate::store::{Attr, Group, Provenance};
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One shard of a sweep: share `index` of `count` (from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// Which share, `0..count`.
    pub index: usize,
    /// How many shares.
    pub count: usize,
}

impl Shard {
    /// `I/N` (`0 <= I < N`), or `slurm`: the share of this Slurm array task
    /// ([`Shard::from_slurm`]).
    pub fn parse(text: &str) -> Result<Shard, String> {
        if text == "slurm" {
            return Shard::from_slurm(|k| std::env::var(k).ok());
        }
        let bad = || format!("--shard {text}: give I/N with 0 <= I < N (e.g. 0/4), or slurm");
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The share of a Slurm array task, from `env`: `SLURM_ARRAY_TASK_ID` less
    /// `SLURM_ARRAY_TASK_MIN` (0 where unset) of `SLURM_ARRAY_TASK_COUNT` (or `MAX - MIN + 1`).
    pub fn from_slurm(env: impl Fn(&str) -> Option<String>) -> Result<Shard, String> {
        let num = |k: &str| -> Result<Option<usize>, String> {
            env(k)
                .map(|v| {
                    v.trim()
                        .parse()
                        .map_err(|_| format!("{k} = {v:?}: not a task number"))
                })
                .transpose()
        };
        let id = num("SLURM_ARRAY_TASK_ID")?.ok_or(
            "--shard slurm: SLURM_ARRAY_TASK_ID is not set (run inside a Slurm array task)",
        )?;
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let count = match (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MAX")?) {
            (Some(c), _) => c,
            (None, Some(max)) => max + 1 - min,
            (None, None) => {
                return Err(
                    "--shard slurm: neither SLURM_ARRAY_TASK_COUNT nor SLURM_ARRAY_TASK_MAX is set"
                        .into(),
                );
            }
        };
        let index = id.checked_sub(min).filter(|&i| i < count).ok_or_else(|| {
            format!("--shard slurm: task {id} is outside the array {min}..{min}+{count}")
        })?;
        Ok(Shard { index, count })
    }

    /// A shard's default output beside the sweep's: `NAME.shardIofN.h5`.
    pub fn default_out(&self, out: &Path) -> PathBuf {
        let stem = out.file_stem().unwrap_or_default().to_string_lossy();
        out.with_file_name(format!("{stem}.shard{}of{}.h5", self.index, self.count))
    }

    /// Whether each run of `sweep` is this shard's ([`shares`]).
    pub fn owned(&self, sweep: &Sweep) -> Vec<bool> {
        shares(sweep, self.count)
            .into_iter()
            .map(|k| k == self.index)
            .collect()
    }
}

/// The estimated cost of each run (node-steps, as `--dry-run` estimates them: [`run_cost`]).
pub fn run_costs(sweep: &Sweep) -> Vec<f64> {
    sweep.runs.iter().map(run_cost).collect()
}

/// The shard of each of `costs`' runs among `count` shards: the costliest first, each to the
/// least loaded shard so far (the lowest on a tie). Deterministic: the same sweep always splits
/// the same way. The largest load exceeds the smallest by at most the costliest run.
pub fn shares_of(costs: &[f64], count: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| costs[b].total_cmp(&costs[a]).then(a.cmp(&b)));
    let mut load = vec![0.0f64; count.max(1)];
    let mut out = vec![0; costs.len()];
    for r in order {
        let s = (0..load.len())
            .min_by(|&a, &b| load[a].total_cmp(&load[b]).then(a.cmp(&b)))
            .expect("at least one shard");
        load[s] += costs[r];
        out[r] = s;
    }
    out
}

/// The shard of each run of `sweep` among `count` shards ([`shares_of`] its costs).
pub fn shares(sweep: &Sweep, count: usize) -> Vec<usize> {
    shares_of(&run_costs(sweep), count)
}

/// One finished run as a shard's file carries it (`/shard/entries`, one JSON text each).
#[derive(Debug, Serialize, Deserialize)]
pub struct Entry {
    /// The run's index in the sweep.
    pub index: usize,
    /// Its summary.
    pub summary: RunSummary,
    /// The series it recorded.
    pub recorded: Option<Recorded>,
}

/// The `/shard` group of a shard's file: which shard of which sweep and engine build, and its
/// finished runs.
pub fn shard_group(shard: &Shard, id: &Identity, results: &Results) -> Group {
    let mut g = Group::new("shard");
    g.attr("index", Attr::U64(shard.index as u64));
    g.attr("count", Attr::U64(shard.count as u64));
    g.attr("runs", Attr::U64(id.runs as u64));
    g.attr("sweep_hash", Attr::Text(id.sweep_hash.clone()));
    g.attr("engine_version", Attr::Text(id.engine_version.clone()));
    g.attr("git_commit", Attr::Text(id.git_commit.clone()));
    let entries: Vec<std::sync::Arc<str>> = results
        .entries()
        .expect("a shard's results keep their entries")
        .values()
        .cloned()
        .collect();
    g.shared_texts(
        "entries",
        entries,
        "",
        "each finished run of this shard as JSON (index, summary, recorded), for atwood merge",
    );
    let n = g.datasets[0].shape()[0];
    g.name_dims(|_| vec!["entry".into()]);
    g.dimension("entry", n);
    g
}

/// The JSON of run `index` as `/shard/entries` holds it (an [`Entry`]).
pub fn entry_json(index: usize, summary: &RunSummary, recorded: Option<&Recorded>) -> String {
    // Borrowed: the same JSON as an owned Entry.
    serde_json::to_string(&EntryRef {
        index,
        summary,
        recorded,
    })
    .expect("a run serialises")
}

/// [`Entry`], borrowed.
#[derive(Serialize)]
struct EntryRef<'a> {
    index: usize,
    summary: &'a RunSummary,
    recorded: Option<&'a Recorded>,
}

/// Why shards could not be merged.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A shard file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A file is not a shard, or its entries do not parse.
    #[error("{path}: {why}")]
    NotAShard {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// The shards are not of one sweep and build.
    #[error("{path}: a shard of another {what} than {first}: {theirs} against {ours}")]
    Foreign {
        /// The file.
        path: PathBuf,
        /// The first shard given.
        first: PathBuf,
        /// `sweep`, `engine build` or `split`.
        what: &'static str,
        /// Its value.
        theirs: String,
        /// The first shard's.
        ours: String,
    },
    /// A run is in two shards.
    #[error("run {run} is in two shards: {a} and {b}; nothing written")]
    Duplicated {
        /// The run.
        run: usize,
        /// One file.
        a: PathBuf,
        /// The other.
        b: PathBuf,
    },
    /// Runs are in no shard given.
    #[error("{} of {runs} runs are in no shard given ({}); nothing written", missing.len(), list(missing))]
    Missing {
        /// The runs.
        missing: Vec<usize>,
        /// Runs of the sweep.
        runs: usize,
    },
    /// The sweep the shards carry does not resolve as it did for them.
    #[error("{0}")]
    Sweep(String),
    /// Writing the merged file failed.
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    /// The output may not be written there.
    #[error(transparent)]
    Target(#[from] crate::store::TargetError),
}

/// Up to 20 run numbers, and how many more.
fn list(runs: &[usize]) -> String {
    let head: Vec<String> = runs.iter().take(20).map(|r| r.to_string()).collect();
    if runs.len() > 20 {
        format!("runs {} and {} more", head.join(", "), runs.len() - 20)
    } else {
        format!("runs {}", head.join(", "))
    }
}

/// One shard file read back.
struct ShardFile {
    path: PathBuf,
    index: u64,
    count: u64,
    runs: u64,
    sweep_hash: String,
    build: String,
    sweep_text: String,
    backend: String,
    adapter: String,
    entries: Vec<Entry>,
}

/// Reads the shard file at `path`: its identity, and its entries where `entries` is set.
fn read_shard(path: &Path, entries: bool) -> Result<ShardFile, MergeError> {
    let h5 = H5::open(path)?;
    let not = |why: String| MergeError::NotAShard {
        path: path.to_path_buf(),
        why,
    };
    let attrs = h5
        .attrs("/shard")
        .map_err(|_| not("no /shard group: not written by atwood sweep --shard".into()))?;
    let text = |k: &str| -> Result<String, MergeError> {
        match attrs.get(k) {
            Some(hdf5_pure::AttrValue::VarLenString(s) | hdf5_pure::AttrValue::String(s)) => {
                Ok(s.clone())
            }
            _ => Err(not(format!("/shard has no text attribute {k}"))),
        }
    };
    let num = |k: &str| -> Result<u64, MergeError> {
        match attrs.get(k) {
            Some(hdf5_pure::AttrValue::U64(v)) => Ok(*v),
            _ => Err(not(format!("/shard has no number attribute {k}"))),
        }
    };
    let root = |k: &str| -> Result<String, MergeError> {
        Ok(h5.root_texts(k)?.into_iter().next().unwrap_or_default())
    };
    let entries = if entries {
        h5.texts("/shard/entries")?
            .iter()
            .enumerate()
            .map(|(k, t)| {
                serde_json::from_str::<Entry>(t)
                    .map_err(|e| not(format!("/shard/entries[{k}]: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()?
    } else {
        Vec::new()
    };
    Ok(ShardFile {
        path: path.to_path_buf(),
        index: num("index")?,
        count: num("count")?,
        runs: num("runs")?,
        sweep_hash: text("sweep_hash")?,
        build: super::journal::build_name(&text("engine_version")?, &text("git_commit")?),
        sweep_text: root("sweep")?,
        backend: root("backend")?,
        adapter: root("adapter")?,
        entries,
    })
}

/// Gives `each` the finished runs a shard's file at `out` holds for the shard `id` is of
/// (none where there is no file there). A file of another sweep, build or shard is an error
/// that says which.
pub fn results_in(
    out: &Path,
    id: &Identity,
    each: &mut dyn FnMut(usize, RunSummary, Option<Recorded>),
) -> Result<(), String> {
    if !out.exists() {
        return Ok(());
    }
    let f = read_shard(out, true)
        .map_err(|e| format!("{e}; resume it with its journal or pass --force"))?;
    let shard = id.shard.expect("a shard's identity");
    if f.sweep_hash != id.sweep_hash || f.runs as usize != id.runs || f.build != id.build() {
        return Err(format!(
            "{}: a shard of another sweep or engine build ({}, {}); pass --force to replace it",
            out.display(),
            f.sweep_hash,
            f.build
        ));
    }
    if f.count as usize != shard.count || f.index != shard.index as u64 {
        return Err(format!(
            "{}: shard {}/{}, not {}/{}; pass --force to replace it",
            out.display(),
            f.index,
            f.count,
            shard.index,
            shard.count
        ));
    }
    for e in f.entries {
        if e.index < id.runs {
            each(e.index, e.summary, e.recorded);
        }
    }
    Ok(())
}

/// What a merge made.
#[derive(Debug)]
pub struct Merged {
    /// Runs merged.
    pub runs: usize,
    /// Shards read.
    pub shards: usize,
}

/// Merges `shards` into `out` (an existing `out` only with `force`): checks that they are of
/// one sweep, engine build and split, and hold every run exactly once; writes nothing otherwise.
/// The file is the one the single-process sweep writes from the same results. Its provenance
/// (backend, adapter) is the first shard's.
pub fn merge(out: &Path, shards: &[PathBuf], force: bool) -> Result<Merged, MergeError> {
    let inputs: Vec<&Path> = shards.iter().map(|p| p.as_path()).collect();
    crate::store::check_target(out, force, &inputs)?;
    if shards.is_empty() {
        return Err(MergeError::Sweep("no shard files given".into()));
    }
    // First every shard's identity (no entries): a file that is no shard, or of another
    // sweep, build or split, is named before any run is read.
    let heads = shards
        .iter()
        .map(|p| read_shard(p, false))
        .collect::<Result<Vec<_>, _>>()?;
    let first = &heads[0];
    for f in &heads[1..] {
        let foreign = |what, theirs: String, ours: String| MergeError::Foreign {
            path: f.path.clone(),
            first: first.path.clone(),
            what,
            theirs,
            ours,
        };
        if f.sweep_hash != first.sweep_hash || f.runs != first.runs {
            return Err(foreign(
                "sweep",
                format!("{} runs, scenes {}", f.runs, f.sweep_hash),
                format!("{} runs, scenes {}", first.runs, first.sweep_hash),
            ));
        }
        if f.build != first.build {
            return Err(foreign(
                "engine build",
                f.build.clone(),
                first.build.clone(),
            ));
        }
        if f.count != first.count {
            return Err(foreign(
                "split",
                format!("{} shards", f.count),
                format!("{} shards", first.count),
            ));
        }
    }
    let sweep = Sweep::from_text(&first.path, &first.sweep_text)
        .map_err(|e| MergeError::Sweep(format!("the shards' sweep: {e}")))?;
    let id = Identity::of(&sweep);
    if id.sweep_hash != first.sweep_hash {
        return Err(MergeError::Sweep(format!(
            "the shards' sweep resolves to other scenes with this engine ({} against {}): merge with the build that ran them ({})",
            id.sweep_hash, first.sweep_hash, first.build
        )));
    }
    // Then the runs, one shard's entries in memory at a time, each into the columns.
    let n = first.runs as usize;
    let mut results = Results::of(&sweep, false);
    let mut from: Vec<Option<usize>> = vec![None; n];
    for (k, path) in shards.iter().enumerate() {
        let f = read_shard(path, true)?;
        for e in f.entries {
            if e.index >= n {
                return Err(MergeError::NotAShard {
                    path: f.path.clone(),
                    why: format!("run {} of a sweep of {n} runs", e.index),
                });
            }
            if let Some(j) = from[e.index] {
                return Err(MergeError::Duplicated {
                    run: e.index,
                    a: shards[j].clone(),
                    b: f.path.clone(),
                });
            }
            from[e.index] = Some(k);
            results.insert(e.index, &e.summary, e.recorded);
        }
    }
    let missing: Vec<usize> = (0..n).filter(|&r| from[r].is_none()).collect();
    if !missing.is_empty() {
        return Err(MergeError::Missing { missing, runs: n });
    }
    let prov = Provenance {
        backend: first.backend.clone(),
        adapter: first.adapter.clone(),
    };
    let tree = super::file::sweep_group(&sweep, &results, &prov);
    drop(results);
    crate::store::write_tree(out, tree)?;
    Ok(Merged {
        runs: n,
        shards: shards.len(),
    })
}
