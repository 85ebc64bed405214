//! `lidarnav scenario`: list, dump and draw simulation scenarios.
use crate::ui::Ctx;
use anyhow::Context;
use lidarnav_sim::builtin::{builtin, describe, BUILTINS};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// The built-in scenarios.
    List,
    /// Print a built-in scenario as TOML (every default spelled out), to edit and load.
    Dump {
        /// Built-in name (`random:N` for a random one).
        name: String,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Draw a scenario from above.
    Show {
        /// A scenario TOML file or a built-in name.
        scenario: String,
        /// Where to write the picture.
        #[arg(long)]
        png: PathBuf,
        /// Resolution, pixels per metre.
        #[arg(long, default_value_t = 30.0)]
        px_per_m: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    match args.what {
        What::List => {
            let list: Vec<_> = BUILTINS
                .iter()
                .map(|n| serde_json::json!({"name": n, "description": describe(n)}))
                .collect();
            ctx.summary(&list, || {
                BUILTINS
                    .iter()
                    .map(|n| format!("{n:<8} {}", describe(n)))
                    .collect::<Vec<_>>()
                    .join("\n")
            });
        }
        What::Dump { name, seed } => {
            let sc = builtin(&name, seed)?;
            let text = sc.to_toml()?;
            if ctx.json {
                ctx.summary(&sc, String::new);
            } else {
                print!("{text}");
            }
        }
        What::Show {
            scenario,
            png,
            px_per_m,
            seed,
        } => {
            let sc = lidarnav_sim::load_scenario(&scenario, seed)?;
            let bytes = lidarnav_sim::picture::render_png(&sc, px_per_m)?;
            std::fs::write(&png, &bytes).with_context(|| format!("writing {}", png.display()))?;
            let summary = serde_json::json!({
                "scenario": sc.name, "png": png, "bytes": bytes.len(),
                "objects": sc.objects.len(), "movers": sc.movers.len(),
                "waypoints": sc.mission.waypoints.len(),
            });
            ctx.summary(&summary, || {
                format!(
                    "{}: {} objects, {} movers, {} waypoints → {}",
                    sc.name,
                    sc.objects.len(),
                    sc.movers.len(),
                    sc.mission.waypoints.len(),
                    png.display()
                )
            });
        }
    }
    Ok(())
}
