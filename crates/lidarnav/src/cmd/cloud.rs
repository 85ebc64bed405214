//! `lidarnav cloud`.
use crate::ui::Ctx;

#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_ctx: &Ctx, _args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`lidarnav cloud` is not implemented yet")
}
