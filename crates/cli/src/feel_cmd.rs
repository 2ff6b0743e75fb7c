//! `rsma-iov feel ...` (owned by the learning crate; see crates/learning).

use clap::Subcommand;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum FeelCommand {
    /// Federated training of the CNN on IDX data.
    Train {
        #[arg(long)]
        data: PathBuf,
    },
}

pub fn run(cmd: FeelCommand) -> anyhow::Result<()> {
    anyhow::bail!("`feel {cmd:?}` is not implemented yet")
}
