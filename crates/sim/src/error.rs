//! Errors of the simulator.
use thiserror::Error;

/// Everything that can go wrong while loading a scenario or running a simulation.
#[derive(Debug, Error)]
pub enum SimError {
    /// The scenario text is not valid TOML or does not match the schema.
    #[error("scenario {source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    /// A scenario value is out of its allowed range.
    #[error("scenario: {what} is invalid: {why}")]
    Invalid { what: String, why: String },
    /// No built-in scenario of this name.
    #[error("no built-in scenario named {0:?} (try `lidarnav scenario list`)")]
    UnknownBuiltin(String),
    /// A trajectory file line could not be read.
    #[error("trajectory line {line}: {why}")]
    Trajectory { line: usize, why: String },
    /// A wire encoder refused a value (a simulator bug: the values are in range by design).
    #[error("encoding: {0}")]
    Encode(String),
    /// Writing the output failed.
    #[error("output: {0}")]
    Output(String),
    #[error("I/O error")]
    Io(#[from] std::io::Error),
    /// A file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Result with a [`SimError`].
pub type Result<T> = std::result::Result<T, SimError>;

pub(crate) fn invalid(what: impl Into<String>, why: impl Into<String>) -> SimError {
    SimError::Invalid {
        what: what.into(),
        why: why.into(),
    }
}
