//! `rsma-iov downlink ...` (owned by the downlink engine; see crates/downlink).

use clap::Subcommand;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum DownlinkCommand {
    /// Solve one slot: maximise the multicast rate under unicast demands.
    Solve {
        /// Case JSON (see docs/model/downlink.md).
        #[arg(long)]
        input: PathBuf,
        /// Result JSON; stdout when absent.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Solve a multi-slot FEEL latency problem over a sequence of slots.
    Latency {
        #[arg(long)]
        input: PathBuf,
        #[arg(long)]
        output: Option<PathBuf>,
    },
}

pub fn run(cmd: DownlinkCommand) -> anyhow::Result<()> {
    anyhow::bail!("`downlink {cmd:?}` is not implemented yet")
}
