//! `lidarnav experiment`.
use crate::ui::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_ctx: &Ctx, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`lidarnav experiment` is not implemented yet")
}
