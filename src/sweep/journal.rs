//! The journal of a sweep (`OUT.h5.journal` beside the output): what it has finished, in a form
//! that proves what it holds, and the lock that keeps one writer per output.
//!
//! Every line is `SUM JSON`: `SUM` is the first 128 bits of the SHA-256 of the `JSON` text, in
//! hex. The first record is the [`Identity`] of the sweep (the engine's version and commit, a
//! hash of the fully resolved scene list, the number of runs, the sweep file's text); then a
//! `holder` record with the process id of each process that took the journal; then one `entry`
//! per finished run: its index, the hash of its scene, its summary and its series.
//!
//! `--resume` ([`Journal::resume`]) refuses a journal of another sweep (naming what differs) or
//! of another engine build (unless allowed), and takes an entry only where its checksum and its
//! scene hash match: other lines are counted and reported, and their runs run again. The
//! process that holds the journal holds an advisory lock on it for the whole sweep; a second
//! process refuses at once, naming the holder's pid.

use super::Sweep;
use super::results::Results;
use crate::events::series::Recorded;
use crate::summary::RunSummary;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, Write};
use std::path::{Path, PathBuf};

/// Version of the journal's format.
pub const FORMAT: u32 = 1;

/// The first 128 bits of the SHA-256 of `text`, in hex.
pub fn digest(text: &str) -> String {
    hex(&digest_bytes(text))
}

/// The first 128 bits of the SHA-256 of `text`.
pub fn digest_bytes(text: &str) -> [u8; 16] {
    let d = Sha256::digest(text.as_bytes());
    let mut out = [0; 16];
    out.copy_from_slice(&d[..16]);
    out
}

/// Bytes in hex.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// An engine build as the journal and the shards name it: `atwood VERSION (commit COMMIT)`.
pub fn build_name(engine_version: &str, git_commit: &str) -> String {
    format!("atwood {engine_version} (commit {git_commit})")
}

/// What a journal belongs to: the engine build and the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// The journal's format ([`FORMAT`]).
    pub format: u32,
    /// The engine's version.
    pub engine_version: String,
    /// The commit the engine was built from (`unknown` outside a git checkout).
    pub git_commit: String,
    /// Digest of the fully resolved scene list, in order.
    pub sweep_hash: String,
    /// Runs of the sweep.
    pub runs: usize,
    /// The sweep file's text (to say what changed).
    pub sweep_text: String,
    /// Digest of each run's scene ([`Identity::scene`]; not written: each entry carries its
    /// own). 16 bytes a run.
    #[serde(skip)]
    pub scenes: Vec<[u8; 16]>,
    /// The share of the runs this journal's sweep runs (`--shard`; none: all).
    #[serde(default)]
    pub shard: Option<super::shard::Shard>,
}

impl Identity {
    /// The identity of `sweep` as this engine runs it.
    pub fn of(sweep: &Sweep) -> Identity {
        let scenes: Vec<[u8; 16]> = sweep
            .runs
            .iter()
            .map(|s| digest_bytes(&serde_json::to_string(s).expect("a scene serialises")))
            .collect();
        Identity {
            format: FORMAT,
            engine_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: option_env!("ATWOOD_GIT_COMMIT")
                .unwrap_or("unknown")
                .to_string(),
            sweep_hash: digest(&scenes.iter().map(|d| hex(d)).collect::<String>()),
            runs: sweep.runs.len(),
            sweep_text: sweep.text.clone(),
            scenes,
            shard: None,
        }
    }

    /// The digest of run `i`'s scene, in hex (as a journal entry carries it).
    pub fn scene(&self, i: usize) -> String {
        hex(&self.scenes[i])
    }

    /// The engine build it names ([`build_name`]).
    pub fn build(&self) -> String {
        build_name(&self.engine_version, &self.git_commit)
    }

    /// What differs between the sweep this journal was written for and `other` (`None`: the
    /// same sweep).
    fn sweep_difference(&self, other: &Identity) -> Option<String> {
        if self.runs != other.runs {
            return Some(format!(
                "it has {} runs, this sweep {}",
                self.runs, other.runs
            ));
        }
        if self.shard != other.shard {
            let say = |s: &Option<super::shard::Shard>| {
                s.map_or("the whole sweep".to_string(), |s| {
                    format!("shard {}/{}", s.index, s.count)
                })
            };
            return Some(format!(
                "it is of {}, this of {}",
                say(&self.shard),
                say(&other.shard)
            ));
        }
        if self.sweep_hash == other.sweep_hash {
            return None;
        }
        let (a, b): (Vec<&str>, Vec<&str>) = (
            self.sweep_text.lines().collect(),
            other.sweep_text.lines().collect(),
        );
        let line = (0..a.len().max(b.len())).find(|&i| a.get(i) != b.get(i));
        Some(match line {
            Some(i) => format!(
                "the sweep file differs from line {}: it was {:?}, it is {:?}",
                i + 1,
                a.get(i).copied().unwrap_or(""),
                b.get(i).copied().unwrap_or("")
            ),
            None => {
                "the sweep file is the same but its scenes resolve differently (the engine's defaults changed)"
                    .into()
            }
        })
    }
}

/// One finished run.
#[derive(Debug, Serialize, Deserialize)]
struct Entry {
    index: usize,
    scene: String,
    summary: RunSummary,
    recorded: Option<Recorded>,
}

/// A record of the journal.
#[derive(Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Record {
    Identity(Identity),
    Holder { pid: u32 },
    Entry(Box<Entry>),
}

/// [`Entry`], borrowed: the same JSON.
#[derive(Serialize)]
struct EntryRef<'a> {
    index: usize,
    scene: &'a str,
    summary: &'a RunSummary,
    recorded: Option<&'a Recorded>,
}

/// The entry record, borrowed: the same JSON as [`Record::Entry`].
#[derive(Serialize)]
#[serde(rename_all = "snake_case")]
enum RecordRef<'a> {
    Entry(EntryRef<'a>),
}

/// Why a journal cannot be taken.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// Another process holds the journal.
    #[error(
        "{path}: another atwood process ({holder}) is writing this sweep's output; wait for it to end or stop it"
    )]
    InUse {
        /// The journal.
        path: PathBuf,
        /// `pid N`, or what is known of the holder.
        holder: String,
    },
    /// A journal of an interrupted sweep is there and neither resume nor replace was asked.
    #[error(
        "{0}: the journal of an interrupted sweep is there; pass --resume to continue it or --force to start over"
    )]
    Exists(PathBuf),
    /// No journal to resume.
    #[error(
        "{0}: no journal of an interrupted sweep to resume (the sweep finished, or never started)"
    )]
    NothingToResume(PathBuf),
    /// The journal is not one this engine writes (no readable identity record).
    #[error(
        "{0}: not a journal of this engine (no readable first record); pass --force to start over"
    )]
    NotAJournal(PathBuf),
    /// The journal is of another sweep.
    #[error("{path}: the journal is of another sweep: {what}; pass --force to start over")]
    OtherSweep {
        /// The journal.
        path: PathBuf,
        /// What differs.
        what: String,
    },
    /// The journal was written by another engine build.
    #[error(
        "{path}: the journal was written by {journal}, this is {this}: results of another build are not resumed unless --allow-other-build is given"
    )]
    OtherBuild {
        /// The journal.
        path: PathBuf,
        /// Its build.
        journal: String,
        /// This build.
        this: String,
    },
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The journal.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// What [`Journal::resume`] read, besides the results.
#[derive(Debug, Default)]
pub struct Resumed {
    /// Lines that could not be trusted (a checksum that does not match, a line cut short or
    /// not a record): their runs run again.
    pub bad_lines: usize,
    /// The first of them (1-based).
    pub first_bad_line: Option<usize>,
    /// Entries whose scene is not this sweep's run of that index: their runs run again.
    pub foreign_entries: usize,
}

impl Resumed {
    /// What was not trusted, in one line (`None` where every line was).
    pub fn warning(&self) -> Option<String> {
        let mut parts = Vec::new();
        if let Some(first) = self.first_bad_line {
            parts.push(format!(
                "{} line(s) of the journal could not be trusted (a checksum that does not match, or a line cut short; the first is line {first})",
                self.bad_lines
            ));
        }
        if self.foreign_entries > 0 {
            parts.push(format!(
                "{} entr(ies) are of another scene than this sweep's run of that index",
                self.foreign_entries
            ));
        }
        (!parts.is_empty()).then(|| format!("{}: their runs run again", parts.join("; ")))
    }
}

/// A journal held by this process: it holds the lock until dropped.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
}

fn line(record: &impl Serialize) -> String {
    let body = serde_json::to_string(record).expect("journal records serialise");
    format!("{} {body}\n", digest(&body))
}

/// The record of a line, where its checksum matches.
fn parse(text: &str) -> Option<Record> {
    let (sum, body) = text.split_once(' ')?;
    (digest(body) == sum)
        .then(|| serde_json::from_str(body).ok())
        .flatten()
}

impl Journal {
    fn io(path: &Path) -> impl Fn(std::io::Error) -> JournalError + '_ {
        move |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// Takes the lock of an open journal, or says who holds it.
    fn lock(path: &Path, file: &File) -> Result<(), JournalError> {
        match file.try_lock() {
            Ok(()) => Ok(()),
            Err(std::fs::TryLockError::WouldBlock) => Err(JournalError::InUse {
                path: path.to_path_buf(),
                holder: holder_of(path),
            }),
            Err(std::fs::TryLockError::Error(e)) => Err(Self::io(path)(e)),
        }
    }

    /// Starts the journal of a fresh sweep at `path`; an existing journal is replaced only with
    /// `replace` (`--force`), and never while another process holds it.
    pub fn start(path: &Path, id: &Identity, replace: bool) -> Result<Journal, JournalError> {
        let io = Self::io(path);
        let file = match OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(path)
        {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let f = OpenOptions::new()
                    .read(true)
                    .write(true)
                    .open(path)
                    .map_err(&io)?;
                Self::lock(path, &f)?;
                if !replace {
                    return Err(JournalError::Exists(path.to_path_buf()));
                }
                f.set_len(0).map_err(&io)?;
                f
            }
            Err(e) => return Err(io(e)),
        };
        Self::lock(path, &file)?;
        let mut j = Journal {
            path: path.to_path_buf(),
            file,
        };
        j.write(&Record::Identity(id.clone()))?;
        j.write(&Record::Holder {
            pid: std::process::id(),
        })?;
        Ok(j)
    }

    /// Takes the journal at `path` to resume the sweep `id`: refuses another sweep's, or another
    /// build's unless `allow_other_build`; puts the runs its entries prove into `results`.
    /// The journal is read a line at a time: no more than one entry is held at once.
    pub fn resume(
        path: &Path,
        id: &Identity,
        allow_other_build: bool,
        results: &mut Results,
    ) -> Result<(Journal, Resumed), JournalError> {
        let io = Self::io(path);
        let file = match OpenOptions::new().read(true).write(true).open(path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(JournalError::NothingToResume(path.to_path_buf()));
            }
            Err(e) => return Err(io(e)),
        };
        Self::lock(path, &file)?;
        let mut out = Resumed::default();
        let mut identity = None;
        for (k, text) in BufReader::new(&file).split(b'\n').enumerate() {
            let text = text.map_err(&io)?;
            let record = std::str::from_utf8(&text).ok().and_then(parse);
            match (record, &identity) {
                (Some(Record::Identity(j)), None) => {
                    if let Some(what) = j.sweep_difference(id) {
                        return Err(JournalError::OtherSweep {
                            path: path.to_path_buf(),
                            what,
                        });
                    }
                    if j.build() != id.build() && !allow_other_build {
                        return Err(JournalError::OtherBuild {
                            path: path.to_path_buf(),
                            journal: j.build(),
                            this: id.build(),
                        });
                    }
                    identity = Some(j);
                }
                (_, None) => return Err(JournalError::NotAJournal(path.to_path_buf())),
                (Some(Record::Holder { .. }), Some(_)) => {}
                (Some(Record::Entry(e)), Some(_)) => {
                    if e.index < id.runs && e.scene == id.scene(e.index) {
                        results.insert(e.index, &e.summary, e.recorded);
                    } else {
                        out.foreign_entries += 1;
                    }
                }
                (Some(Record::Identity(_)), Some(_)) | (None, Some(_)) => {
                    out.bad_lines += 1;
                    out.first_bad_line.get_or_insert(k + 1);
                }
            }
        }
        if identity.is_none() {
            return Err(JournalError::NotAJournal(path.to_path_buf()));
        }
        let mut j = Journal {
            path: path.to_path_buf(),
            file,
        };
        // A line cut short by a kill ends without a newline: the next record starts on a line
        // of its own.
        let len = j.file.seek(std::io::SeekFrom::End(0)).map_err(&io)?;
        if len > 0 {
            let mut last = [0u8];
            j.file.seek(std::io::SeekFrom::End(-1)).map_err(&io)?;
            std::io::Read::read_exact(&mut j.file, &mut last).map_err(&io)?;
            if last[0] != b'\n' {
                j.file.write_all(b"\n").map_err(&io)?;
            }
        }
        j.write(&Record::Holder {
            pid: std::process::id(),
        })?;
        Ok((j, out))
    }

    fn write(&mut self, record: &impl Serialize) -> Result<(), JournalError> {
        self.file
            .seek(std::io::SeekFrom::End(0))
            .map_err(Self::io(&self.path))?;
        self.file
            .write_all(line(record).as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(Self::io(&self.path))
    }

    /// Appends the finished run `index` of scene digest `scene`.
    pub fn append(
        &mut self,
        index: usize,
        scene: &str,
        summary: &RunSummary,
        recorded: Option<&Recorded>,
    ) -> Result<(), JournalError> {
        self.write(&RecordRef::Entry(EntryRef {
            index,
            scene,
            summary,
            recorded,
        }))
    }

    /// Flushes the journal to disk.
    pub fn sync(&self) -> Result<(), JournalError> {
        self.file.sync_data().map_err(Self::io(&self.path))
    }

    /// The sweep is complete and its file written: the journal is removed (under the lock).
    pub fn finish(self) -> Result<(), JournalError> {
        std::fs::remove_file(&self.path).map_err(Self::io(&self.path))
    }

    /// The journal's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Who holds the journal at `path`: the pid of its last holder record.
fn holder_of(path: &Path) -> String {
    let pid = File::open(path).ok().and_then(|f| {
        BufReader::new(f)
            .lines()
            .map_while(Result::ok)
            .filter_map(|l| match parse(&l) {
                Some(Record::Holder { pid }) => Some(pid),
                _ => None,
            })
            .last()
    });
    pid.map_or("its pid not yet written".to_string(), |p| {
        format!("pid {p}")
    })
}

/// The journal path beside an output.
pub fn journal_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map_or("out".into(), |f| f.to_string_lossy().to_string());
    out.with_file_name(format!("{name}.journal"))
}
