//! Terminal conventions shared by every subcommand: logging, progress bars, JSON summaries.
//!
//! - progress bars (indicatif) are drawn only when standard error is a terminal and neither
//!   `--quiet` nor `--json` is given;
//! - logs go through `tracing` to standard error, never to standard output, in colour only
//!   when standard error is a terminal and `NO_COLOR` is unset (or empty), so log files and
//!   captured output hold no escape codes;
//! - `--json` makes a command print exactly one JSON document (its summary) on standard output;
//! - errors are printed once, by `main`, as the whole cause chain ([`error_report`]).
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::cell::RefCell;
use std::io::IsTerminal;

pub struct Ctx {
    pub json: bool,
    pub quiet: bool,
    progress: bool,
    /// A summary that could not be written (reported by `main` as the command's error).
    summary_error: RefCell<Option<anyhow::Error>>,
}

/// Whether standard error may carry colour: a terminal, and `NO_COLOR` unset or empty
/// (<https://no-color.org>).
pub fn colour_on_stderr() -> bool {
    colour_allowed(
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    )
}

fn colour_allowed(terminal: bool, no_color: Option<&std::ffi::OsStr>) -> bool {
    terminal && no_color.is_none_or(|v| v.is_empty())
}

/// The message of an error: every cause once, outermost first, joined by `": "` (the
/// workspace convention, see `lidarnav_core::error`).
pub fn error_report(e: &anyhow::Error) -> String {
    let root: &(dyn std::error::Error + 'static) = e.as_ref();
    lidarnav_core::error_chain(root)
}

impl Ctx {
    pub fn new(json: bool, verbose: u8, quiet: bool) -> Self {
        let default = match (quiet, verbose) {
            (true, _) => "warn",
            (false, 0) => "warn",
            (false, 1) => "info",
            (false, 2) => "debug",
            _ => "trace",
        };
        let filter = tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
        let _ = tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_ansi(colour_on_stderr())
            .try_init();
        let progress = !quiet && !json && std::io::stderr().is_terminal();
        Ctx {
            json,
            quiet,
            progress,
            summary_error: RefCell::new(None),
        }
    }

    /// The error of a summary that could not be written, if one could not.
    pub fn take_summary_error(&self) -> Option<anyhow::Error> {
        self.summary_error.borrow_mut().take()
    }

    /// A progress bar over `len` units (hidden when not on a terminal).
    pub fn progress(&self, len: u64, what: &str) -> ProgressBar {
        if !self.progress {
            return ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::hidden());
        }
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template(
                "{msg:>12} [{bar:40}] {pos}/{len} ({percent}%, {per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        pb.set_message(what.to_string());
        pb
    }

    /// A spinner for work of unknown length (hidden when not on a terminal).
    #[allow(dead_code)]
    pub fn spinner(&self, what: &str) -> ProgressBar {
        if !self.progress {
            return ProgressBar::hidden();
        }
        let pb = ProgressBar::new_spinner();
        pb.set_message(what.to_string());
        pb.enable_steady_tick(std::time::Duration::from_millis(120));
        pb
    }

    /// Prints the summary: JSON on stdout with `--json`, otherwise the human text (unless quiet).
    pub fn summary<T: serde::Serialize>(&self, value: &T, human: impl FnOnce() -> String) {
        use std::io::Write;
        // a closed pipe (`| head`) is not an error worth a panic: the reader went away
        let mut out = std::io::stdout().lock();
        if self.json {
            match serde_json::to_string_pretty(value) {
                Ok(s) => {
                    let _ = writeln!(out, "{s}");
                }
                Err(e) => {
                    *self.summary_error.borrow_mut() =
                        Some(anyhow::Error::new(e).context("writing the JSON summary"));
                }
            }
        } else if !self.quiet {
            let _ = writeln!(out, "{}", human());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(colour_allowed(true, None));
        assert!(colour_allowed(true, Some(OsStr::new(""))));
        assert!(!colour_allowed(true, Some(OsStr::new("1"))));
        assert!(!colour_allowed(false, None));
        assert!(!colour_allowed(false, Some(OsStr::new("1"))));
    }
}
