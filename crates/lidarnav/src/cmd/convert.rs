//! `lidarnav convert`: `.bt` ↔ `.ot` (and rewriting either), bytes as OctoMap writes them.
//!
//! `.bt → .ot`: leaves get the clamping thresholds of OctoMap's default sensor model, as
//! `readBinary` gives them. `.ot → .bt`: maximum likelihood, pruned (`writeBinary`).
use crate::ui::Ctx;
use anyhow::{bail, Context};
use std::io::BufWriter;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input .bt or .ot.
    pub input: PathBuf,
    /// Output .bt or .ot (by extension).
    pub output: PathBuf,
}

#[derive(serde::Serialize)]
struct Summary {
    input: String,
    input_format: &'static str,
    output: String,
    output_format: &'static str,
    tree_size_in: usize,
    tree_size_out: usize,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    let (mut tree, in_fmt) = super::map_info::read_tree(&args.input)?;
    let size_in = tree.size();
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let f = || {
        std::fs::File::create(&args.output)
            .map(BufWriter::new)
            .with_context(|| format!("creating {}", args.output.display()))
    };
    let out_fmt = match ext.as_deref() {
        Some("bt") => {
            tree.write_bt(f()?)
                .with_context(|| format!("writing {}", args.output.display()))?;
            "bt"
        }
        Some("ot") => {
            tree.write_ot(f()?)
                .with_context(|| format!("writing {}", args.output.display()))?;
            "ot"
        }
        _ => bail!("output {} must end in .bt or .ot", args.output.display()),
    };
    let s = Summary {
        input: args.input.display().to_string(),
        input_format: in_fmt,
        output: args.output.display().to_string(),
        output_format: out_fmt,
        tree_size_in: size_in,
        tree_size_out: tree.size(),
    };
    ctx.summary(&s, || {
        format!(
            "{} ({}, {} nodes) -> {} ({}, {} nodes)",
            s.input, s.input_format, s.tree_size_in, s.output, s.output_format, s.tree_size_out
        )
    });
    Ok(())
}
