//! `lidarnav demo`: the embedded default — the on-the-fly benches experiment.
use crate::cmd::experiment::{on_the_fly, print_summary, OnTheFlyArgs};
use crate::ui::Ctx;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder.
    #[arg(short, long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Seed of the simulation and the planner.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Give up after this much simulated time, s.
    #[arg(long, default_value_t = 180.0)]
    pub max_time: f64,
    #[command(flatten)]
    pub gcs: crate::gcs::GcsArgs,
}

pub fn run(ctx: &Ctx, args: Args) -> anyhow::Result<()> {
    if !ctx.json && !ctx.quiet {
        eprintln!(
            "lidarnav demo: a simulated rover explores the benches scene (granite benches around a \
             rectangle, a 60 cm flowerbed inside) on the fly, from raw VLP-16/MIP/SBP bytes through \
             georeferencing, filters, the octree map and RRT* to its waypoints."
        );
    }
    let a = OnTheFlyArgs {
        scenario: "benches".into(),
        out: args.out,
        seed: args.seed,
        max_time: args.max_time,
        no_recording: false,
        car: Default::default(),
        on_unreachable: crate::cmd::experiment::Unreachable::Skip,
        patience: 5.0,
        cloud: crate::cmd::experiment::CloudOut::Las,
        cloud_voxel: 0.0,
        gcs: args.gcs,
    };
    let r = on_the_fly(ctx, &a)?;
    print_summary(ctx, &r, &a.out);
    Ok(())
}
