//! The workspace's error convention.
//!
//! Every error type (thiserror) says in its `Display` only its own layer — what was being
//! done and where (file, offset, what was expected) — and hands its cause out as
//! `source()` (`#[source]` / `#[from]`), never both: a `Display` that also prints `{source}`
//! makes every reader of the chain say the cause twice. A message for people is the whole
//! chain, outermost first, joined by `": "` ([`error_chain`]; anyhow's `{:#}` is the same).
//! Wherever an error has to become a string (a skip record, an error variant holding text),
//! it goes through [`error_chain`] so the causes are kept.

/// `e` and its causes, outermost first, joined by `": "`. A cause whose text the message
/// before it already ends with (third-party errors that print their source themselves) is
/// left out, so each cause is said once.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !t.is_empty() && !out.ends_with(&t) {
            out.push_str(": ");
            out.push_str(&t);
        }
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct E(&'static str, Option<Box<E>>);
    impl std::fmt::Display for E {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }
    impl std::error::Error for E {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            self.1.as_deref().map(|e| e as _)
        }
    }

    #[test]
    fn chain_is_outermost_first_and_says_each_cause_once() {
        let root = E("No such file or directory (os error 2)", None);
        let mid = E("I/O error while opening the file", Some(Box::new(root)));
        let top = E("x.pcap", Some(Box::new(mid)));
        assert_eq!(
            error_chain(&top),
            "x.pcap: I/O error while opening the file: No such file or directory (os error 2)"
        );
        // a third-party error that prints its source itself: the source is not said again
        let root = E("bad byte", None);
        let wrapper = E("parse error: bad byte", Some(Box::new(root)));
        assert_eq!(error_chain(&wrapper), "parse error: bad byte");
    }
}
