//! `rsma-iov`: the command-line front end.
//!
//! Each domain owns one module here (argument types and the thin I/O around the
//! library crate); this file only wires them into one `clap` command tree and turns
//! every error into a message on stderr and a non-zero exit code, never a panic.

mod downlink_cmd;
mod feel_cmd;
mod platoon_cmd;
mod system_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "rsma-iov",
    version,
    about = "RSMA downlink, platoon NMPC and federated edge learning for vehicular platoons"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// RSMA / MU-LP / NOMA downlink: per-slot precoder optimisation and FEEL latency.
    #[command(subcommand)]
    Downlink(downlink_cmd::DownlinkCommand),
    /// Platoon control: receding-horizon NMPC for scenarios S1 and S2.
    #[command(subcommand)]
    Platoon(platoon_cmd::PlatoonCommand),
    /// Federated edge learning: a CNN trained by FedSGD / FedAvg across the followers.
    #[command(subcommand)]
    Feel(feel_cmd::FeelCommand),
    /// The coupled system (BCD over downlink and platoon, FEEL on top): the main job.
    Run(system_cmd::RunArgs),
    /// Reproduce every figure and table of the paper's case studies.
    Reproduce(system_cmd::ReproduceArgs),
    /// Parameter sweeps over the coupled system, resumable and shardable.
    Sweep(system_cmd::SweepArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Downlink(cmd) => downlink_cmd::run(cmd),
        Command::Platoon(cmd) => platoon_cmd::run(cmd),
        Command::Feel(cmd) => feel_cmd::run(cmd),
        Command::Run(args) => system_cmd::run(args),
        Command::Reproduce(args) => system_cmd::reproduce(args),
        Command::Sweep(args) => system_cmd::sweep(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
