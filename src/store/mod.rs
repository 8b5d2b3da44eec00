//! HDF5 output (through the pure-Rust `hdf5-pure`): a file is a tree of [`Group`]s holding
//! datasets of plain columns (numbers with a shape, or texts), each with `units` and
//! `description` attributes, and the root attributes every file carries ([`root`]). The
//! store knows neither sweeps nor work-precision tables: each file kind builds its tree
//! ([`run`] here for a run file, `crate::sweep::file` for a sweep, `crate::report::converge`
//! for a converge table) and [`encode`]s it; [`write_atomic`] puts the bytes in place so that
//! a reader never sees half a file. The layouts are described in docs/output.md.

pub mod read;
pub mod run;
pub mod scales;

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
    /// A fixed-width, null-terminated ASCII text (as the HDF5 library writes `CLASS` and
    /// `NAME` on a dimension scale).
    Ascii(String),
    /// A fixed-width UTF-8 text. Unlike [`Attr::Text`] it needs no global heap collection
    /// (4 KiB each in this encoder), but h5py reads it as `bytes` (xarray as `str`): for the
    /// attributes xarray reads, `long_name` and `coordinates`.
    Fixed(String),
    /// A value as the encoder takes it (the dimension scales' placeholders).
    Encoded(AttrValue),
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

/// One dataset with its `units` and `description` (also written as `long_name`, which
/// xarray puts on a plot's axes).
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
    /// The name of the dimension of each axis (empty: none named). Each names a scale of
    /// the same group: a dataset whose dimensions are its own name alone (a coordinate), or
    /// a [`Group::dimension`].
    pub dims: Vec<String>,
    /// Further attributes (a `long_name` here replaces the description as `long_name`).
    pub attrs: Vec<(String, Attr)>,
}

impl Dataset {
    fn new(name: &str, data: Data, units: &str, description: &str) -> Dataset {
        Dataset {
            name: name.to_string(),
            data,
            units: units.to_string(),
            description: description.to_string(),
            dims: Vec::new(),
            attrs: Vec::new(),
        }
    }

    /// Its shape.
    pub fn shape(&self) -> Vec<u64> {
        match &self.data {
            Data::F64 { shape, .. } => shape.clone(),
            Data::Text(t) => vec![t.len() as u64],
            Data::SharedText(t) => vec![t.len() as u64],
            Data::Coded { codes, .. } => vec![codes.len() as u64],
        }
    }

    /// Whether it is the coordinate of its own dimension (a dimension scale).
    pub fn is_coordinate(&self) -> bool {
        self.dims.len() == 1 && self.dims[0] == self.name
    }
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
    /// Its dimensions without coordinate values: name and size.
    pub dimensions: Vec<(String, u64)>,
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
        let data = Data::F64 {
            values,
            shape: shape.to_vec(),
        };
        self.datasets
            .push(Dataset::new(name, data, units, description));
    }

    /// Adds a 1-D dataset of numbers.
    pub fn column(&mut self, name: &str, values: Vec<f64>, units: &str, description: &str) {
        let n = values.len() as u64;
        self.numbers(name, values, &[n], units, description);
    }

    /// Adds a 1-D dataset of texts.
    pub fn texts(&mut self, name: &str, values: Vec<String>, units: &str, description: &str) {
        self.datasets
            .push(Dataset::new(name, Data::Text(values), units, description));
    }

    /// Adds a 1-D dataset of texts shared with their owner ([`Data::SharedText`]).
    pub fn shared_texts(
        &mut self,
        name: &str,
        values: Vec<Arc<str>>,
        units: &str,
        description: &str,
    ) {
        self.datasets.push(Dataset::new(
            name,
            Data::SharedText(values),
            units,
            description,
        ));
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
        self.datasets.push(Dataset::new(
            name,
            Data::Coded { codes, table },
            units,
            description,
        ));
    }

    /// Adds a 1-D dataset of the indices `0..n` (dimensionless): a dimension's coordinate
    /// where its only values are positions (a run, a node, a row).
    pub fn indices(&mut self, name: &str, n: u64, description: &str) {
        self.column(name, (0..n).map(|i| i as f64).collect(), "1", description);
    }

    /// Adds a subgroup.
    pub fn add(&mut self, group: Group) {
        self.groups.push(group);
    }

    /// Adds a dimension of `size` without coordinate values (netCDF's dimension that is not
    /// a variable: a dataset of the indices `0..size` that netCDF readers do not list).
    pub fn dimension(&mut self, name: &str, size: u64) {
        self.dimensions.push((name.to_string(), size));
    }

    /// Names the dimensions of each dataset of the group: `dims` gives them for a dataset,
    /// one per axis (none: leave it without).
    pub fn name_dims(&mut self, dims: impl Fn(&Dataset) -> Vec<String>) {
        for d in &mut self.datasets {
            d.dims = dims(d);
        }
    }

    /// The dataset `name`.
    pub fn dataset_mut(&mut self, name: &str) -> Option<&mut Dataset> {
        self.datasets.iter_mut().find(|d| d.name == name)
    }
}

/// Turns the dimensions named in the tree under `g` (at `path`, `""` for the root or
/// `name/` below) into the dimension scales' attributes and their placeholders
/// ([`scales`]), recording in `plan` what [`scales::attach`] fills in once the file is
/// written.
fn prepare(g: &mut Group, path: &str, plan: &mut scales::Plan) -> Result<(), StoreError> {
    let bad = |what: String| StoreError::Encode(format!("/{path}: {what}"));
    for (name, size) in std::mem::take(&mut g.dimensions) {
        if g.datasets.iter().any(|d| d.name == name) {
            return Err(bad(format!("dimension {name}: a dataset has its name")));
        }
        g.indices(&name, size, &format!("index along the dimension {name}"));
        let d = g.datasets.last_mut().expect("just added");
        d.dims = vec![name.clone()];
        let label = format!("{}{size:10}", scales::DIMENSION_ONLY_NAME);
        d.attrs.push(("NAME".into(), Attr::Ascii(label)));
    }
    let sizes: std::collections::HashMap<String, u64> = g
        .datasets
        .iter()
        .filter(|d| d.is_coordinate())
        .map(|d| match d.shape()[..] {
            [n] => Ok((d.name.clone(), n)),
            ref shape => Err(bad(format!(
                "{}: a coordinate of rank {}",
                d.name,
                shape.len()
            ))),
        })
        .collect::<Result<_, _>>()?;
    for d in g.datasets.iter_mut() {
        if d.dims.is_empty() || d.is_coordinate() {
            continue;
        }
        let shape = d.shape();
        if shape.len() != d.dims.len() {
            return Err(bad(format!(
                "{}: {} dimensions for rank {}",
                d.name,
                d.dims.len(),
                shape.len()
            )));
        }
        for (dim, n) in d.dims.iter().zip(&shape) {
            match sizes.get(dim) {
                Some(m) if m == n => {}
                Some(m) => {
                    return Err(bad(format!(
                        "{}: dimension {dim} of {m}, axis of {n}",
                        d.name
                    )));
                }
                None => return Err(bad(format!("{}: no scale {dim} in the group", d.name))),
            }
        }
        let tokens = plan.add(
            &format!("{path}{}", d.name),
            d.dims.iter().map(|s| format!("{path}{s}")).collect(),
        );
        d.attrs.push((
            "DIMENSION_LIST".into(),
            Attr::Encoded(AttrValue::VarLenAsciiCharArray(tokens)),
        ));
    }
    for d in g.datasets.iter_mut().filter(|d| d.is_coordinate()) {
        plan.scale(&format!("{path}{}", d.name));
        d.attrs
            .insert(0, ("CLASS".into(), Attr::Ascii(scales::SCALE_CLASS.into())));
        if !d.attrs.iter().any(|(k, _)| k == "NAME") {
            d.attrs.push(("NAME".into(), Attr::Ascii(d.name.clone())));
        }
        let uses = plan.uses(&format!("{path}{}", d.name));
        if uses > 0 {
            d.attrs.push((
                "REFERENCE_LIST".into(),
                Attr::Encoded(AttrValue::U8Array(scales::reference_list_placeholder(uses))),
            ));
        }
    }
    for sub in &mut g.groups {
        let p = format!("{path}{}/", sub.name);
        prepare(sub, &p, plan)?;
    }
    Ok(())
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
        Attr::Ascii(t) => AttrValue::ascii_string_sized(t, t.len() as u32 + 1)
            .expect("a width one above the text's length holds it"),
        Attr::Fixed(t) => AttrValue::String(t.clone()),
        Attr::Encoded(v) => v.clone(),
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
pub fn encode(mut root: Group) -> Result<Vec<u8>, StoreError> {
    let mut plan = scales::Plan::default();
    prepare(&mut root, "", &mut plan)?;
    let mut bytes = builder(root)
        .finish()
        .map_err(|e| StoreError::Encode(e.to_string()))?;
    scales::attach(&mut bytes, &plan).map_err(|e| StoreError::Encode(e.to_string()))?;
    Ok(bytes)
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
    for (k, v) in &d.attrs {
        ds.set_attr(k, attr_value(v));
    }
    ds.set_attr("units", AttrValue::VarLenString(d.units));
    if !d.attrs.iter().any(|(k, _)| k == "long_name") {
        ds.set_attr("long_name", AttrValue::String(d.description.clone()));
    }
    ds.set_attr("description", AttrValue::VarLenString(d.description));
}

/// Writes the HDF5 file of the tree `root` to `path` atomically, as [`write_atomic`] does,
/// streaming it to disk: the tree's values are held once (by the encoder), never also as the
/// file's bytes. The datasets above [`DEFERRED_DATASET_BYTES`] are added after the rest, one
/// commit each, so a reader finds the same groups, datasets, values and attributes as in
/// [`encode`]'s file, though not the same bytes, nor the same creation order of the links.
/// An encoding error comes back as the temporary file's I/O error, naming it.
pub fn write_tree(path: &Path, mut root: Group) -> Result<(), StoreError> {
    let mut plan = scales::Plan::default();
    prepare(&mut root, "", &mut plan)?;
    let mut big = Vec::new();
    take_big(&mut root, "", &mut big);
    let fb = builder(root);
    let h5 = |e: hdf5_pure::Error| match e {
        hdf5_pure::Error::Io(io) => io,
        other => std::io::Error::other(format!("HDF5 encoding: {other}")),
    };
    let attach = |tmp: &Path| -> std::io::Result<()> {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(tmp)?;
        scales::attach(&mut file, &plan).map_err(|e| match e {
            scales::ScaleError::Io(io) => io,
            other => std::io::Error::other(other.to_string()),
        })
    };
    write_atomic_at(path, |tmp| {
        fb.write(tmp).map_err(h5)?;
        if big.is_empty() {
            return attach(tmp);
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
        file.close().map_err(h5)?;
        attach(tmp)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A group `g` with a coordinate `t` [3], a dimension `xy` [2] and `v` [3, 2] over both.
    fn tree(dims: &[&str]) -> Group {
        let mut r = Group::new("/");
        let mut g = Group::new("g");
        g.column("t", vec![0.0, 0.5, 1.0], "s", "time");
        g.numbers("v", vec![1.0; 6], &[3, 2], "1", "values");
        g.dimension("xy", 2);
        g.dataset_mut("t").unwrap().dims = vec!["t".into()];
        g.dataset_mut("v").unwrap().dims = dims.iter().map(|d| d.to_string()).collect();
        r.add(g);
        r
    }

    #[test]
    fn a_tree_with_dimensions_encodes_and_reads_back() {
        let bytes = encode(tree(&["t", "xy"])).unwrap();
        let f = hdf5_pure::File::from_bytes(bytes).unwrap();
        assert_eq!(f.dataset("g/v").unwrap().read_f64().unwrap(), vec![1.0; 6]);
        assert_eq!(
            f.dataset("g/xy").unwrap().read_f64().unwrap(),
            vec![0.0, 1.0]
        );
    }

    #[test]
    fn an_empty_dimension_encodes() {
        let mut r = Group::new("/");
        let mut g = Group::new("g");
        g.texts("entries", vec![], "", "none");
        g.name_dims(|_| vec!["entry".into()]);
        g.dimension("entry", 0);
        r.add(g);
        let f = hdf5_pure::File::from_bytes(encode(r).unwrap()).unwrap();
        assert!(
            f.dataset("g/entries")
                .unwrap()
                .read_string()
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn dimensions_that_do_not_fit_are_refused_with_the_dataset() {
        let e = |dims: &[&str]| encode(tree(dims)).unwrap_err().to_string();
        assert!(
            e(&["t"]).contains("/g/: v: 1 dimensions for rank 2"),
            "{}",
            e(&["t"])
        );
        assert!(
            e(&["xy", "t"]).contains("v: dimension xy of 2, axis of 3"),
            "{}",
            e(&["xy", "t"])
        );
        let mut t = tree(&["t", "xy"]);
        t.groups[0].dimension("v", 3);
        let named = encode(t).unwrap_err().to_string();
        assert!(
            named.contains("dimension v: a dataset has its name"),
            "{named}"
        );
        assert!(
            e(&["t", "node"]).contains("v: no scale node in the group"),
            "{}",
            e(&["t", "node"])
        );
    }

    #[test]
    fn attach_refuses_a_placeholder_it_did_not_write() {
        let mut root = tree(&["t", "xy"]);
        let mut plan = scales::Plan::default();
        prepare(&mut root, "", &mut plan).unwrap();
        let mut bytes = builder(root).finish().unwrap();
        let mut other = plan.clone();
        other.datasets[0].tokens[1] = "99999999".into();
        let e = scales::attach(&mut bytes.clone(), &other).unwrap_err();
        assert!(
            e.to_string().contains("/g/v: axis 1's placeholder text"),
            "{e}"
        );
        // A flipped byte in a header fails its checksum before anything is written.
        let at = bytes
            .windows(14)
            .position(|w| w == b"DIMENSION_LIST")
            .unwrap();
        let mut broken = bytes.clone();
        broken[at] ^= 1;
        let before = broken.clone();
        let e = scales::attach(&mut broken, &plan).unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        assert!(broken == before, "nothing written");
        scales::attach(&mut bytes, &plan).unwrap();
    }
}
