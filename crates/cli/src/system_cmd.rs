//! `rsma-iov run | reproduce | sweep` (owned by the coupled system; see crates/system).

use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// TOML configuration; the embedded default when absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// A reduced, faster reproduction.
    #[arg(long)]
    pub quick: bool,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    anyhow::bail!("`run {args:?}` is not implemented yet")
}

pub fn reproduce(args: ReproduceArgs) -> anyhow::Result<()> {
    anyhow::bail!("`reproduce {args:?}` is not implemented yet")
}

pub fn sweep(args: SweepArgs) -> anyhow::Result<()> {
    anyhow::bail!("`sweep {args:?}` is not implemented yet")
}
