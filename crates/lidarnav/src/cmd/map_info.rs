//! `lidarnav map-info`.
use crate::ui::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_ctx: &Ctx, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`lidarnav map-info` is not implemented yet")
}
