//! Reading atwood's own HDF5 files back (hdf5-pure's reader), for the pictures and the merge
//! of sweep shards: the few accessors they need, each error naming the file and the dataset.

use hdf5_pure::{AttrValue, File};
use std::path::{Path, PathBuf};

/// Why a file could not be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {what}")]
pub struct ReadError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub what: String,
}

/// An HDF5 file opened for reading.
pub struct H5 {
    file: File,
    path: PathBuf,
}

/// Which of atwood's files a file is, from its root attributes (docs/output.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// `atwood sweep`: root attribute `sweep`.
    Sweep,
    /// `atwood run --out`: root attribute `scene`.
    Run,
    /// `atwood converge --out`: root attribute `converge`.
    Converge,
}

impl H5 {
    /// Opens `path`.
    pub fn open(path: &Path) -> Result<H5, ReadError> {
        let file = File::open(path).map_err(|e| ReadError {
            path: path.to_path_buf(),
            what: e.to_string(),
        })?;
        Ok(H5 {
            file,
            path: path.to_path_buf(),
        })
    }

    /// The file's kind, or an error that says it is none of atwood's.
    pub fn kind(&self) -> Result<FileKind, ReadError> {
        let attrs = self.file.root().attrs().map_err(|e| self.error("/", e))?;
        let has = |k: &str| attrs.contains_key(k);
        match (has("engine"), has("sweep"), has("scene"), has("converge")) {
            (true, true, _, _) => Ok(FileKind::Sweep),
            (true, _, true, _) => Ok(FileKind::Run),
            (true, _, _, true) => Ok(FileKind::Converge),
            _ => Err(ReadError {
                path: self.path.clone(),
                what: "not a file atwood wrote (no root attributes engine and sweep, scene or \
                       converge)"
                    .into(),
            }),
        }
    }

    /// The root attribute `name` as texts (one for a scalar text).
    pub fn root_texts(&self, name: &str) -> Result<Vec<String>, ReadError> {
        let attrs = self.file.root().attrs().map_err(|e| self.error("/", e))?;
        match attrs.get(name) {
            Some(AttrValue::VarLenString(s) | AttrValue::String(s)) => Ok(vec![s.clone()]),
            Some(AttrValue::VarLenStringArray(v) | AttrValue::StringArray(v)) => Ok(v.clone()),
            Some(other) => Err(self.error(name, format!("not a text attribute: {other:?}"))),
            None => Err(self.error(name, "no such root attribute")),
        }
    }

    /// The attributes of the group `path`.
    pub fn attrs(
        &self,
        path: &str,
    ) -> Result<std::collections::HashMap<String, AttrValue>, ReadError> {
        let g = self.file.group(path).map_err(|e| self.error(path, e))?;
        g.attrs().map_err(|e| self.error(path, e))
    }

    /// Whether the dataset `path` exists.
    pub fn has(&self, path: &str) -> bool {
        self.file.dataset(path).is_ok()
    }

    /// The numbers of the dataset `path`, row-major, and its shape.
    pub fn numbers(&self, path: &str) -> Result<(Vec<f64>, Vec<usize>), ReadError> {
        let d = self.file.dataset(path).map_err(|e| self.error(path, e))?;
        let shape = d.shape().map_err(|e| self.error(path, e))?;
        let v = d.read_f64().map_err(|e| self.error(path, e))?;
        Ok((v, shape.into_iter().map(|n| n as usize).collect()))
    }

    /// The numbers of the dataset `path`, flat.
    pub fn column(&self, path: &str) -> Result<Vec<f64>, ReadError> {
        Ok(self.numbers(path)?.0)
    }

    /// The texts of the string dataset `path`.
    pub fn texts(&self, path: &str) -> Result<Vec<String>, ReadError> {
        let d = self.file.dataset(path).map_err(|e| self.error(path, e))?;
        d.read_string().map_err(|e| self.error(path, e))
    }

    fn error(&self, what: &str, e: impl std::fmt::Display) -> ReadError {
        ReadError {
            path: self.path.clone(),
            what: format!("{what}: {e}"),
        }
    }
}
