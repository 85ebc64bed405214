//! Terminal conventions shared by every subcommand: logging, progress bars, JSON summaries.
//!
//! - progress bars (indicatif) are drawn only when standard error is a terminal and neither
//!   `--quiet` nor `--json` is given;
//! - logs go through `tracing` to standard error;
//! - `--json` makes a command print exactly one JSON document (its summary) on standard output.
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

pub struct Ctx {
    pub json: bool,
    pub quiet: bool,
    progress: bool,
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
            .try_init();
        let progress = !quiet && !json && std::io::stderr().is_terminal();
        Ctx {
            json,
            quiet,
            progress,
        }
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
                Err(e) => eprintln!("error: cannot serialise summary: {e}"),
            }
        } else if !self.quiet {
            let _ = writeln!(out, "{}", human());
        }
    }
}
