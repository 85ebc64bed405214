//! Typed errors of the octree readers and writers.
use thiserror::Error;

/// What went wrong while reading or writing an OctoMap file, and where.
#[derive(Debug, Error)]
pub enum OctreeError {
    /// The underlying reader or writer failed.
    #[error("I/O error while {context}")]
    Io {
        /// What was being read or written.
        context: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text header of a `.bt`/`.ot` file is malformed.
    #[error("bad header at line {line}: {detail}")]
    Header {
        /// 1-based header line number.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// The file ended before the structure it announced was complete.
    #[error("truncated {what}: file ends at byte {offset} of the data section")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Byte offset (from the start of the data section) where it ended.
        offset: u64,
    },
    /// The data contradicts itself or the header.
    #[error("corrupt {what} at byte {offset}: {detail}")]
    Corrupt {
        /// What was being read.
        what: &'static str,
        /// Byte offset (from the start of the data section, or of the file for `.graph`).
        offset: u64,
        /// What is wrong.
        detail: String,
    },
    /// A parameter is out of its valid range.
    #[error("invalid parameter {name}: {detail}")]
    Param {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        detail: String,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, OctreeError>;
