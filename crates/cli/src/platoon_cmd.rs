//! `rsma-iov platoon ...` (owned by the platoon controller; see crates/platoon).

use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub enum PlatoonCommand {
    /// Closed-loop NMPC simulation of a scenario.
    Simulate {
        #[arg(long)]
        scenario: String,
    },
}

pub fn run(cmd: PlatoonCommand) -> anyhow::Result<()> {
    anyhow::bail!("`platoon {cmd:?}` is not implemented yet")
}
