//! HDF5 output (through the pure-Rust `hdf5-pure`): a file is a tree of [`Group`]s holding
//! datasets of plain columns (numbers with a shape, or texts), each with `units` and
//! `description` attributes, and the root attributes every file carries ([`root`]). The
//! store knows neither sweeps nor work-precision tables: each file kind builds its tree
//! ([`run`] here for a run file, `crate::sweep::file` for a sweep, `crate::report::converge`
//! for a converge table) and [`encode`]s it; [`write_atomic`] puts the bytes in place so that
//! a reader never sees half a file. The layouts are described in docs/output.md.

pub mod read;
pub mod run;

use hdf5_pure::{AttrValue, FileBuilder, GroupBuilder};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// Why a file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The HDF5 encoder refused the content.
    #[error("HDF5 encoding: {0}")]
    Encode(String),
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The reason.
        source: std::io::Error,
    },
}

/// An attribute value.
#[derive(Debug, Clone, PartialEq)]
pub enum Attr {
    /// A text (stored as a variable-length string, which h5py reads as `str`).
    Text(String),
    /// A list of texts.
    Texts(Vec<String>),
    /// An unsigned integer.
    U64(u64),
    /// A list of unsigned integers.
    U64s(Vec<u64>),
}

/// What a dataset holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Data {
    /// Numbers in row-major order with their shape (NaN where missing).
    F64 {
        /// The values (shared: a sweep's columns are written without a copy).
        values: Arc<Vec<f64>>,
        /// The shape (its product is the number of values).
        shape: Vec<u64>,
    },
    /// Texts (a 1-D dataset of variable-length strings).
    Text(Vec<String>),
    /// Texts shared with their owner (written without a copy).
    SharedText(Vec<Arc<str>>),
    /// Texts given as codes into a table of distinct texts (the same dataset as
    /// [`Data::Text`] of `table[codes[i]]`, without a string per row in memory).
    Coded {
        /// Each row's code.
        codes: Arc<Vec<u32>>,
        /// The distinct texts.
        table: Arc<Vec<String>>,
    },
}

/// One dataset with its `units` and `description`.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Its name in the group.
    pub name: String,
    /// Its content.
    pub data: Data,
    /// Units (`1`: dimensionless; empty for texts).
    pub units: String,
    /// What it holds.
    pub description: String,
}

/// A group: attributes, datasets and subgroups, in the order they were added.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Group {
    /// Its name in the parent (ignored for the root).
    pub name: String,
    /// Its attributes.
    pub attrs: Vec<(String, Attr)>,
    /// Its datasets.
    pub datasets: Vec<Dataset>,
    /// Its subgroups.
    pub groups: Vec<Group>,
}

impl Group {
    /// An empty group named `name`.
    pub fn new(name: impl Into<String>) -> Group {
        Group {
            name: name.into(),
            ..Group::default()
        }
    }

    /// Sets the attribute `name`.
    pub fn attr(&mut self, name: &str, value: Attr) {
        self.attrs.push((name.to_string(), value));
    }

    /// Adds a dataset of numbers of `shape`.
    pub fn numbers(
        &mut self,
        name: &str,
        values: Vec<f64>,
        shape: &[u64],
        units: &str,
        description: &str,
    ) {
        self.shared_numbers(name, Arc::new(values), shape, units, description);
    }

    /// [`Group::numbers`] of values shared with their owner (written without a copy).
    pub fn shared_numbers(
        &mut self,
        name: &str,
        values: Arc<Vec<f64>>,
        shape: &[u64],
        units: &str,
        description: &str,
    ) {
        debug_assert_eq!(values.len() as u64, shape.iter().product::<u64>(), "{name}");
        self.datasets.push(Dataset {
            name: name.to_string(),
            data: Data::F64 {
                values,
                shape: shape.to_vec(),
            },
            units: units.to_string(),
            description: description.to_string(),
        });
    }

    /// Adds a 1-D dataset of numbers.
    pub fn column(&mut self, name: &str, values: Vec<f64>, units: &str, description: &str) {
        let n = values.len() as u64;
        self.numbers(name, values, &[n], units, description);
    }

    /// Adds a 1-D dataset of texts.
    pub fn texts(&mut self, name: &str, values: Vec<String>, units: &str, description: &str) {
        self.datasets.push(Dataset {
            name: name.to_string(),
            data: Data::Text(values),
            units: units.to_string(),
            description: description.to_string(),
        });
    }

    /// Adds a 1-D dataset of texts shared with their owner ([`Data::SharedText`]).
    pub fn shared_texts(
        &mut self,
        name: &str,
        values: Vec<Arc<str>>,
        units: &str,
        description: &str,
    ) {
        self.datasets.push(Dataset {
            name: name.to_string(),
            data: Data::SharedText(values),
            units: units.to_string(),
            description: description.to_string(),
        });
    }

    /// Adds a 1-D dataset of texts given as codes into `table` ([`Data::Coded`]).
    pub fn coded_texts(
        &mut self,
        name: &str,
        codes: Arc<Vec<u32>>,
        table: Arc<Vec<String>>,
        units: &str,
        description: &str,
    ) {
        self.datasets.push(Dataset {
            name: name.to_string(),
            data: Data::Coded { codes, table },
            units: units.to_string(),
            description: description.to_string(),
        });
    }

    /// Adds a subgroup.
    pub fn add(&mut self, group: Group) {
        self.groups.push(group);
    }
}

/// Which path computed a file's runs: `backend` is `cpu` or `gpu`, `adapter` names the
/// GPU adapter (`none` on the CPU path).
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// The adapter: name, device type and graphics backend.
    pub adapter: String,
}

impl Default for Provenance {
    fn default() -> Self {
        Provenance {
            backend: "cpu".into(),
            adapter: "none".into(),
        }
    }
}

/// The root of a file: engine, version, commit, backend, adapter, precision, creation time,
/// and the input's text as the attribute `input_name` (`scene`, `sweep`, `converge`).
pub fn root(input_name: &str, input_text: &str, prov: &Provenance) -> Group {
    let mut g = Group::new("/");
    for (k, v) in [
        ("engine", "atwood"),
        ("engine_version", env!("CARGO_PKG_VERSION")),
        (
            "git_commit",
            option_env!("ATWOOD_GIT_COMMIT").unwrap_or("unknown"),
        ),
        ("backend", prov.backend.as_str()),
        ("adapter", prov.adapter.as_str()),
        ("precision", "f64"),
        (input_name, input_text),
    ] {
        g.attr(k, Attr::Text(v.to_string()));
    }
    let created = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    g.attr("created_unix_s", Attr::U64(created));
    g
}

fn attr_value(a: &Attr) -> AttrValue {
    match a {
        Attr::Text(t) => AttrValue::VarLenString(t.clone()),
        Attr::Texts(t) => AttrValue::VarLenStringArray(t.clone()),
        Attr::U64(v) => AttrValue::U64(*v),
        Attr::U64s(v) => AttrValue::U64Array(v.clone()),
    }
}

/// Writes the datasets and subgroups of `g` into `gb`, each dataset's values dropped once
/// the builder holds them (so a big tree is never held twice over).
fn build(gb: &mut GroupBuilder, g: Group) {
    for (k, v) in &g.attrs {
        gb.set_attr(k, attr_value(v));
    }
    for d in g.datasets {
        stage(gb.create_dataset(&d.name), d);
    }
    for sub in g.groups {
        let mut sb = gb.create_group(&sub.name);
        build(&mut sb, sub);
        gb.add_group(sb.finish());
    }
}

/// The file builder of the tree `root` (root datasets are not used).
fn builder(root: Group) -> FileBuilder {
    let mut fb = FileBuilder::new();
    for (k, v) in &root.attrs {
        fb.set_attr(k, attr_value(v));
    }
    for sub in root.groups {
        let mut gb = fb.create_group(&sub.name);
        build(&mut gb, sub);
        fb.add_group(gb.finish());
    }
    fb
}

/// The bytes of the HDF5 file whose root group is `root` (root datasets are not used).
pub fn encode(root: Group) -> Result<Vec<u8>, StoreError> {
    builder(root)
        .finish()
        .map_err(|e| StoreError::Encode(e.to_string()))
}

/// Datasets above this size (bytes of values) are added to a file one at a time after the
/// rest is written ([`write_tree`]), so that no more than one of them is in memory twice.
pub const DEFERRED_DATASET_BYTES: usize = 1 << 16;

/// Takes out of `g` (at `path`) the datasets above [`DEFERRED_DATASET_BYTES`], with their
/// paths in the file.
fn take_big(g: &mut Group, path: &str, out: &mut Vec<(String, Dataset)>) {
    let (big, small): (Vec<Dataset>, Vec<Dataset>) = std::mem::take(&mut g.datasets)
        .into_iter()
        .partition(|d| d.data.bytes() > DEFERRED_DATASET_BYTES);
    g.datasets = small;
    out.extend(big.into_iter().map(|d| (format!("{path}{}", d.name), d)));
    for sub in &mut g.groups {
        let p = format!("{path}{}/", sub.name);
        take_big(sub, &p, out);
    }
}

impl Data {
    /// Bytes of its values in memory (texts: their rows' bytes).
    fn bytes(&self) -> usize {
        match self {
            Data::F64 { values, .. } => 8 * values.len(),
            Data::Text(t) => t.iter().map(|s| s.len() + 16).sum(),
            Data::SharedText(t) => t.iter().map(|s| s.len() + 16).sum(),
            Data::Coded { codes, .. } => 16 * codes.len(),
        }
    }
}

/// Stages `d` into `ds` with its attributes, dropping its values once the builder holds them
/// (where the tree held the last reference to them).
fn stage(ds: &mut hdf5_pure::DatasetBuilder, d: Dataset) {
    match d.data {
        Data::F64 { values, shape } => {
            ds.with_f64_data(&values).with_shape(&shape);
        }
        Data::Text(texts) => {
            let refs: Vec<&str> = texts.iter().map(String::as_str).collect();
            ds.with_vlen_strings(&refs);
        }
        Data::SharedText(texts) => {
            let refs: Vec<&str> = texts.iter().map(|t| &**t).collect();
            ds.with_vlen_strings(&refs);
        }
        Data::Coded { codes, table } => {
            let refs: Vec<&str> = codes.iter().map(|&c| table[c as usize].as_str()).collect();
            ds.with_vlen_strings(&refs);
        }
    }
    ds.set_attr("units", AttrValue::VarLenString(d.units));
    ds.set_attr("description", AttrValue::VarLenString(d.description));
}

/// Writes the HDF5 file of the tree `root` to `path` atomically, as [`write_atomic`] does,
/// streaming it to disk: the tree's values are held once (by the encoder), never also as the
/// file's bytes. The datasets above [`DEFERRED_DATASET_BYTES`] are added after the rest, one
/// commit each, so a reader finds the same groups, datasets, values and attributes as in
/// [`encode`]'s file, though not the same bytes, nor the same creation order of the links.
/// An encoding error comes back as the temporary file's I/O error, naming it.
pub fn write_tree(path: &Path, mut root: Group) -> Result<(), StoreError> {
    let mut big = Vec::new();
    take_big(&mut root, "", &mut big);
    let fb = builder(root);
    let h5 = |e: hdf5_pure::Error| match e {
        hdf5_pure::Error::Io(io) => io,
        other => std::io::Error::other(format!("HDF5 encoding: {other}")),
    };
    write_atomic_at(path, |tmp| {
        fb.write(tmp).map_err(h5)?;
        if big.is_empty() {
            return Ok(());
        }
        // The temporary file is this process's alone: no lock (which some cluster file
        // systems refuse), no fsync per commit (the file goes to disk once, before the rename),
        // and never a whole-file mirror.
        let props = hdf5_pure::FileAccessProperties::new()
            .with_locking(hdf5_pure::FileLocking::Disabled)
            .with_memory_strategy(hdf5_pure::MemoryStrategy::Bounded)
            .with_sync_policy(hdf5_pure::SyncPolicy::OnClose);
        let file = hdf5_pure::File::open_rw_with_options(tmp, props).map_err(h5)?;
        for (at, d) in big {
            file.root()
                .create_dataset(&at, |b| stage(b, d))
                .map_err(h5)?;
            file.commit().map_err(h5)?;
        }
        file.close().map_err(h5)
    })
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, flushed to disk, then
/// renamed over the target. On any error the temporary file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    write_atomic_at(path, |tmp| std::fs::File::create(tmp)?.write_all(bytes))
}

/// [`write_atomic`] of what `write` puts at the temporary path it is given.
fn write_atomic_at(
    path: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<(), StoreError> {
    let io = |source| StoreError::Io {
        path: path.display().to_string(),
        source,
    };
    let file_name = path
        .file_name()
        .map_or("out.h5".into(), |f| f.to_string_lossy().to_string());
    let tmp = path.with_file_name(format!(".{file_name}.tmp-{}", std::process::id()));
    let written = (|| {
        write(&tmp)?;
        std::fs::File::open(&tmp)?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(io)
}

/// Why an output may not be written.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    /// The path is a directory.
    #[error("{0}: is a directory; give a file name")]
    Directory(String),
    /// The path is a device, a FIFO or a socket: never replaced, with or without `--force`.
    #[error("{path}: is {kind}, not a regular file; an output replaces only a regular file")]
    NotRegular {
        /// The path.
        path: String,
        /// What it is.
        kind: &'static str,
    },
    /// The path is a symbolic link: the output would replace the link, not write its target.
    #[error(
        "{path}: is a symbolic link (to {target}); the output would replace the link by a file: give the target's path instead"
    )]
    Symlink {
        /// The path.
        path: String,
        /// Where it points.
        target: String,
    },
    /// The path is one of the command's inputs.
    #[error("{0}: is the input file of this command; give another output")]
    IsInput(String),
    /// The file exists and `--force` was not given.
    #[error("{0}: exists; pass --force to overwrite it")]
    Exists(String),
    /// The folder does not exist.
    #[error("{path}: no folder {folder}")]
    NoFolder {
        /// The output.
        path: String,
        /// Its folder.
        folder: String,
    },
    /// The file system refused to say what the path is.
    #[error("{path}: {source}")]
    Io {
        /// The output.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Whether `a` and `b` are the same file (the same inode; both must exist).
fn same_file(a: &std::fs::Metadata, b: &Path) -> bool {
    let Ok(mb) = std::fs::metadata(b) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        a.dev() == mb.dev() && a.ino() == mb.ino()
    }
    #[cfg(not(unix))]
    {
        let _ = (a, mb);
        false
    }
}

/// What a file type that is neither a file, a folder nor a link is, in words.
fn kind_of(t: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_block_device() || t.is_char_device() {
            return "a device";
        }
    }
    let _ = t;
    "not a regular file"
}

/// Checks, before anything runs, that an output may be written at `path`: only ever a
/// regular file the user meant. Refused with or without `force`: a directory, a device, a
/// FIFO or a socket, a symbolic link (the output would replace the link), one of `inputs`, a
/// path in a folder that does not exist. An existing regular file needs `force`.
pub fn check_target(path: &Path, force: bool, inputs: &[&Path]) -> Result<(), TargetError> {
    let show = || path.display().to_string();
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
            if let Some(p) = parent
                && !p.is_dir()
            {
                return Err(TargetError::NoFolder {
                    path: show(),
                    folder: p.display().to_string(),
                });
            }
            Ok(())
        }
        Err(source) => Err(TargetError::Io {
            path: show(),
            source,
        }),
        Ok(m) if m.file_type().is_symlink() => Err(TargetError::Symlink {
            path: show(),
            target: std::fs::read_link(path).map_or("?".into(), |t| t.display().to_string()),
        }),
        Ok(m) if m.is_dir() => Err(TargetError::Directory(show())),
        Ok(m) if !m.is_file() => Err(TargetError::NotRegular {
            path: show(),
            kind: kind_of(m.file_type()),
        }),
        Ok(m) if inputs.iter().any(|i| same_file(&m, i)) => Err(TargetError::IsInput(show())),
        Ok(_) if !force => Err(TargetError::Exists(show())),
        Ok(_) => Ok(()),
    }
}
