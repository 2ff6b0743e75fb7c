//! `rsma-iov downlink ...` (owned by the downlink engine; see crates/downlink and
//! docs/model/downlink.md for the JSON interface).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Subcommand;
use rsma_downlink::{io, rates, solve_latency, solve_slot, SolverSettings};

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
        /// Deterministic cold starts of the multi-start SCA.
        #[arg(long, default_value_t = SolverSettings::default().starts)]
        starts: usize,
    },
    /// Solve a multi-slot FEEL latency problem over a sequence of slots.
    Latency {
        /// Sequence JSON {"scheme", "dt", "model_bits", "slots": [...]}.
        #[arg(long)]
        input: PathBuf,
        /// Result JSON; stdout when absent.
        #[arg(long)]
        output: Option<PathBuf>,
        /// Deterministic cold starts per slot.
        #[arg(long, default_value_t = SolverSettings::default().starts)]
        starts: usize,
    },
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read --input {}", path.display()))
}

fn write(output: Option<&Path>, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    match output {
        Some(p) => {
            // write to a temporary file first so that a failure never leaves partial output
            let tmp = p.with_extension("json.partial");
            std::fs::write(&tmp, text + "\n")
                .with_context(|| format!("cannot write {}", tmp.display()))?;
            std::fs::rename(&tmp, p)
                .with_context(|| format!("cannot write --output {}", p.display()))?;
        }
        None => println!("{text}"),
    }
    Ok(())
}

pub fn run(cmd: DownlinkCommand) -> anyhow::Result<()> {
    match cmd {
        DownlinkCommand::Solve {
            input,
            output,
            starts,
        } => {
            let text = read(&input)?;
            let problem =
                io::parse_slot_case(&text).with_context(|| format!("in {}", input.display()))?;
            let settings = SolverSettings::builder().starts(starts).threads(0).build();
            let sol = solve_slot(&problem, &settings)?;
            if let (true, Some(p)) = (sol.feasible, &sol.precoders) {
                // the reported C0 must be what the returned precoders achieve, from scratch
                let check = rates::evaluate(&problem, p)?;
                let tol = 1e-9 * check.multicast_bps.abs().max(1.0);
                if (check.multicast_bps - sol.multicast_bps).abs() > tol || !check.feasible {
                    bail!(
                        "internal consistency check failed: reported C0 {} bit/s, precoders achieve {} bit/s",
                        sol.multicast_bps,
                        check.multicast_bps
                    );
                }
            }
            write(output.as_deref(), &io::solution_json(&sol))
        }
        DownlinkCommand::Latency {
            input,
            output,
            starts,
        } => {
            let text = read(&input)?;
            let case =
                io::parse_latency_case(&text).with_context(|| format!("in {}", input.display()))?;
            let settings = SolverSettings::builder().starts(starts).build();
            let sol = solve_latency(&case.slots, case.model_bits, case.dt, &settings)?;
            write(output.as_deref(), &io::latency_json(&sol))
        }
    }
}
