//! Accounting of input that was skipped: bad input is never silently dropped.
//!
//! Every decoder and reader counts what it skips, by reason, and keeps the first few examples
//! with their position so `lidarnav inspect` can show them.
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Why an item of input was skipped. `kind` is a short stable identifier
/// (`"bad_checksum"`, `"truncated"`, …), `detail` a human sentence.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkipReason {
    pub kind: String,
    /// Byte offset, packet index or other position in the input, as the producer documents.
    pub position: u64,
    pub detail: String,
}

/// Counts of skipped items by kind, plus the first [`SkipStats::EXAMPLES`] examples.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkipStats {
    pub counts: BTreeMap<String, u64>,
    pub examples: Vec<SkipReason>,
}

impl SkipStats {
    /// How many examples are kept.
    pub const EXAMPLES: usize = 20;

    pub fn new() -> Self {
        Self::default()
    }

    /// Counts one skip (and logs it at debug level through the caller's logger, if any).
    pub fn record(&mut self, kind: &str, position: u64, detail: impl Into<String>) {
        *self.counts.entry(kind.to_string()).or_insert(0) += 1;
        if self.examples.len() < Self::EXAMPLES {
            self.examples.push(SkipReason {
                kind: kind.to_string(),
                position,
                detail: detail.into(),
            });
        }
    }

    /// Counts `n` skips of a kind without an example.
    pub fn add(&mut self, kind: &str, n: u64) {
        if n > 0 {
            *self.counts.entry(kind.to_string()).or_insert(0) += n;
        }
    }

    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }

    pub fn count(&self, kind: &str) -> u64 {
        self.counts.get(kind).copied().unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    /// Adds another set of counts into this one.
    pub fn merge(&mut self, other: &SkipStats) {
        for (k, v) in &other.counts {
            *self.counts.entry(k.clone()).or_insert(0) += v;
        }
        for e in &other.examples {
            if self.examples.len() >= Self::EXAMPLES {
                break;
            }
            self.examples.push(e.clone());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn counts_and_examples() {
        let mut s = SkipStats::new();
        for i in 0..30 {
            s.record("bad_checksum", i, "x");
        }
        s.add("truncated", 2);
        assert_eq!(s.count("bad_checksum"), 30);
        assert_eq!(s.total(), 32);
        assert_eq!(s.examples.len(), SkipStats::EXAMPLES);
        let mut t = SkipStats::new();
        t.merge(&s);
        assert_eq!(t, s);
    }
}
