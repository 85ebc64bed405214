//! `lidarnav decode`.
use crate::ui::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_ctx: &Ctx, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`lidarnav decode` is not implemented yet")
}
