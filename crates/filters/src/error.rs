//! Typed errors of the filters.
use thiserror::Error;

/// Why a filter could not run. Every variant names the filter and the offending value.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FilterError {
    /// A parameter is out of its valid range (for example a leaf size of 0 or NaN).
    #[error("{filter}: invalid parameter {name} = {value}: {reason}")]
    InvalidParameter {
        filter: &'static str,
        name: &'static str,
        value: String,
        reason: &'static str,
    },
    /// The input has fewer (finite) points than the filter needs.
    #[error("{filter}: needs at least {needed} finite points, got {got}")]
    TooFewPoints {
        filter: &'static str,
        needed: usize,
        got: usize,
    },
    /// A label or index slice does not match the cloud it describes.
    #[error("{what}: length {got} does not match the cloud's {expected} points")]
    LengthMismatch {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

pub(crate) fn invalid(
    filter: &'static str,
    name: &'static str,
    value: impl std::fmt::Display,
    reason: &'static str,
) -> FilterError {
    FilterError::InvalidParameter {
        filter,
        name,
        value: value.to_string(),
        reason,
    }
}
