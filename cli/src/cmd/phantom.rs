//! `pinna phantom`: see issue 2.
use anyhow::Result;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(_args: Args) -> Result<()> {
    anyhow::bail!("not implemented yet")
}
