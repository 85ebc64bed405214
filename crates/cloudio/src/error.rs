//! The one error type of the crate.
use std::path::PathBuf;

/// A cloud file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    Pcd,
    Ply,
    Las,
    Laz,
}

impl Format {
    /// The format a file name's extension names (`.pcd`, `.ply`, `.las`, `.laz`, any case).
    pub fn from_path(path: &std::path::Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "pcd" => Some(Format::Pcd),
            "ply" => Some(Format::Ply),
            "las" => Some(Format::Las),
            "laz" => Some(Format::Laz),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Format::Pcd => "PCD",
            Format::Ply => "PLY",
            Format::Las => "LAS",
            Format::Laz => "LAZ",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// An I/O error while doing `what`.
    #[error("I/O error while {what}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
    /// A malformed header line (`line` is 1-based).
    #[error("{format} header, line {line}: {msg}")]
    Header {
        format: Format,
        line: usize,
        msg: String,
    },
    /// Malformed point data at byte `offset` of the file (or line, for ASCII data: see `msg`).
    #[error("{format} data at byte {offset}: {msg}")]
    Data {
        format: Format,
        offset: u64,
        msg: String,
    },
    /// The file ends before `what`, which starts at byte `offset`.
    #[error("{format} file truncated: it ends inside {what} (starting at byte {offset})")]
    Truncated {
        format: Format,
        what: String,
        offset: u64,
    },
    /// Corrupt LZF data of a PCD `binary_compressed` file.
    #[error("corrupt LZF data at compressed byte {offset}: {msg}")]
    Lzf { offset: usize, msg: String },
    /// An error from the `las` crate (LAS/LAZ reading and writing).
    #[error("LAS/LAZ error")]
    Las(#[from] las::Error),
    /// A point the format cannot hold (e.g. a coordinate outside the LAS integer range).
    #[error("{format}: point {index} cannot be written: {msg}")]
    Unwritable {
        format: Format,
        index: u64,
        msg: String,
    },
    /// Bad writer options.
    #[error("invalid options: {0}")]
    Options(String),
    /// The file name has no extension this crate knows.
    #[error("{0}: unknown cloud file extension (expected .pcd, .ply, .las or .laz)")]
    UnknownExtension(PathBuf),
    /// `write_points` or `finish` after `finish`.
    #[error("the writer was already finished")]
    Finished,
    /// An error in the file at `path`.
    #[error("{}", path.display())]
    AtPath {
        path: PathBuf,
        #[source]
        source: Box<CloudError>,
    },
}

impl CloudError {
    pub(crate) fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        CloudError::Io {
            what: what.into(),
            source,
        }
    }
    pub(crate) fn at(self, path: &std::path::Path) -> Self {
        CloudError::AtPath {
            path: path.to_path_buf(),
            source: Box::new(self),
        }
    }
    /// The innermost error (looking through [`CloudError::AtPath`]).
    pub fn root(&self) -> &CloudError {
        match self {
            CloudError::AtPath { source, .. } => source.root(),
            e => e,
        }
    }
}

pub type Result<T, E = CloudError> = std::result::Result<T, E>;
