//! `lidarnav simulate`.
use crate::ui::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_ctx: &Ctx, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`lidarnav simulate` is not implemented yet")
}
