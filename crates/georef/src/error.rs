//! Errors of georeferencing.

/// What went wrong, and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeorefError {
    /// A configuration value is out of range.
    #[error("configuration key `{key}`: {why}")]
    Config { key: &'static str, why: String },
    /// The `[sync]` section is invalid.
    #[error(transparent)]
    Sync(#[from] lidarnav_sync::ConfigError),
}

impl GeorefError {
    pub(crate) fn config(key: &'static str, why: impl Into<String>) -> Self {
        GeorefError::Config {
            key,
            why: why.into(),
        }
    }
}
