//! `rsma-iov run | reproduce | sweep` (the coupled system; see crates/system).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rsma_system::run::RunProgress;
use rsma_system::sweep::{self, Point, Shard, SweepProgress, SweepSpec};
use rsma_system::Config;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// TOML configuration laid over the embedded default (examples/default.toml lists every key).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Exit with an error (after writing the outputs) when any result depends on a
    /// non-converged solve (BCD at its iteration limit, a failed NMPC step, an unconverged slot).
    #[arg(long)]
    pub strict: bool,
}

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Output directory (figures, CSVs, report.md); a rerun resumes.
    #[arg(long, default_value = "out/reproduce")]
    pub out: PathBuf,
    /// A reduced, faster reproduction (fewer sweep points and learning rounds).
    #[arg(long)]
    pub quick: bool,
    /// IDX data for Fig 4 (FEEL); Fig 4 is skipped, and the report says so, when it is absent.
    #[arg(long, default_value = "data/mnist")]
    pub data: PathBuf,
    /// Exit with an error (after writing the report) when any result depends on a
    /// non-converged solve.
    #[arg(long)]
    pub strict: bool,
    /// Refuse (instead of recomputing) a stored unit that was produced by other inputs.
    #[arg(long)]
    pub resume_only: bool,
}

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// Sweep file: [base] overrides and a [grid] of dotted keys (see examples/sweep.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output directory; finished points go to OUT/points/ and are skipped on a rerun.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Run only slice i of n (0 <= i < n) of the grid, for job arrays.
    #[arg(long, default_value = "0/1")]
    pub shard: String,
    /// Exit with an error when any point of this shard depends on a non-converged solve.
    #[arg(long)]
    pub strict: bool,
    /// Refuse (instead of recomputing) a stored point that was produced by other inputs.
    #[arg(long)]
    pub resume_only: bool,
}

#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Combine the points of several sweep output directories into OUT/sweep.csv and sweep.json.
    Merge {
        #[arg(long)]
        out: PathBuf,
        /// Sweep output directories (shards) to combine.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Write the merge even when some grid points have no result (a shard missing or not
        /// finished, failed points); without it an incomplete merge is an error.
        #[arg(long)]
        allow_partial: bool,
    },
}

pub fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    match path {
        None => Ok(Config::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read config {}", p.display()))?;
            let mut config =
                Config::from_toml_str(&text).with_context(|| format!("config {}", p.display()))?;
            config.resolve_paths(p.parent().unwrap_or(Path::new("")));
            Ok(config)
        }
    }
}

struct Messages(ProgressBar, std::time::Instant);

impl RunProgress for Messages {
    fn message(&self, text: &str) {
        if crate::verbosity::quiet() {
            return;
        }
        // Not a terminal (nohup, CI, a batch job): plain lines on stderr instead of a spinner,
        // each with the elapsed time.
        if self.0.is_hidden() {
            eprintln!("[{:>6.1} s] {text}", self.1.elapsed().as_secs_f64());
        } else {
            self.0.set_message(text.to_string());
            self.0.println(text);
        }
    }
}

fn spinner() -> Messages {
    let pb = if crate::verbosity::quiet() {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new_spinner();
        pb.enable_steady_tick(std::time::Duration::from_millis(200));
        pb
    };
    Messages(pb, std::time::Instant::now())
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let started = std::time::SystemTime::now();
    let config = load_config(args.config.as_deref())?;
    // Every path is checked before any computation.
    rsma_system::output::prepare_out_dir(&args.out)?;
    if config.feel.enabled {
        rsma_system::feel::check_data(&config).map_err(anyhow::Error::msg)?;
        // A checkpoint the FEEL stage could not resume is dealt with now, not after the BCD.
        let training = args.out.join("feel_training");
        match rsma_system::feel::prepare_checkpoint(&config, &training)
            .map_err(anyhow::Error::msg)?
        {
            rsma_system::feel::CheckpointState::Stale(why) => {
                eprintln!("note: {why}; removed it, FEEL training starts afresh");
            }
            rsma_system::feel::CheckpointState::Resumable { round } => {
                if !crate::verbosity::quiet() {
                    eprintln!(
                        "FEEL training resumes after round {round} from {}",
                        training.display()
                    );
                }
            }
            rsma_system::feel::CheckpointState::Absent => {}
        }
    }
    let progress = spinner();
    let model_bits = rsma_system::model_bits(&config);
    let run = rsma_system::run::run_coupled(&config, model_bits, &progress)?;
    let feel = if config.feel.enabled {
        let eval_every = config.feel.eval_every;
        let t0 = std::time::Instant::now();
        let stop = crate::interrupt::graceful();
        let rounds = rsma_system::feel::train_with_stop(
            &config,
            &args.out.join("feel_training"),
            eval_every,
            stop,
            |n, total, acc| {
                if n % eval_every == 0 || n == total || crate::verbosity::verbose() {
                    let el = t0.elapsed().as_secs_f64();
                    progress.message(&format!(
                        "feel: round {n}/{total}{}, {el:.0} s, ETA {:.0} s",
                        acc.map_or(String::new(), |a| format!(
                            ", test accuracy {:.2}%",
                            100.0 * a
                        )),
                        el / n as f64 * (total - n) as f64
                    ));
                }
            },
        );
        crate::interrupt::abrupt();
        if crate::interrupt::requested() {
            return Err(crate::Interrupted(format!(
                "FEEL training checkpointed in {}; rerun the same command to resume",
                args.out.join("feel_training").display()
            ))
            .into());
        }
        Some(rsma_system::feel_curves(
            &run,
            rounds.map_err(anyhow::Error::msg)?,
        ))
    } else {
        None
    };
    let provenance = rsma_system::output::Provenance {
        version: env!("CARGO_PKG_VERSION").to_string(),
        git_commit: git_commit(),
        command_line: std::env::args().collect(),
        config_digest: rsma_system::output::config_digest(&config),
        start_time: rsma_system::output::rfc3339(started),
        end_time: rsma_system::output::rfc3339(std::time::SystemTime::now()),
    };
    let files =
        rsma_system::output::write_run_with(&run, feel.as_ref(), &args.out, Some(provenance))?;
    for stale in rsma_system::output::remove_stale(&args.out, &files)? {
        if !crate::verbosity::quiet() {
            eprintln!(
                "removed {} (an earlier run's file this run does not write)",
                stale.display()
            );
        }
    }
    progress.0.finish_and_clear();
    for s in &run.schemes {
        println!(
            "{:>14}: FEEL latency {}, objective {}, BCD iterations {}, infeasible slots {}, failed NMPC steps {}, {:.1} s",
            s.scheme.label(),
            s.plan
                .latency
                .latency_s
                .map_or("not delivered within T".to_string(), |l| format!("{l:.3} s")),
            if s.objective.is_finite() { format!("{:.3}", s.objective) } else { "inf (model not delivered)".into() },
            s.bcd_iterations,
            s.plan.infeasible_slots,
            s.platoon.failed_steps,
            s.wall_seconds
        );
    }
    if let Some(acc) = feel.as_ref().and_then(|f| f.final_test_acc()) {
        println!(
            "FEEL: final test accuracy {:.2}% (whole test set)",
            100.0 * acc
        );
    }
    println!(
        "wrote {} files to {} (report.md explains them)",
        files.len(),
        args.out.display()
    );
    strict_check(&run.nonconverged(), args.strict)
}

/// Says on stderr which results depend on a non-converged solve; with `--strict` that is an
/// error (non-zero exit).
fn strict_check(nonconverged: &[String], strict: bool) -> anyhow::Result<()> {
    if nonconverged.is_empty() {
        return Ok(());
    }
    eprintln!(
        "warning: {} results depend on a non-converged solve:",
        nonconverged.len()
    );
    for n in nonconverged {
        eprintln!("  {n}");
    }
    if strict {
        anyhow::bail!(
            "--strict: {} results depend on a non-converged solve (listed above; the outputs are written and say so)",
            nonconverged.len()
        );
    }
    Ok(())
}

/// `git rev-parse HEAD` in the working directory, when git and a checkout are there.
fn git_commit() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
}

pub fn reproduce(args: ReproduceArgs) -> anyhow::Result<()> {
    let progress = spinner();
    let pb = progress.0.clone();
    let data = args.data.is_dir().then_some(args.data.as_path());
    if data.is_none() {
        progress.message(&format!(
            "no data at {}: Fig 4 (FEEL) is skipped (run scripts/fetch-data)",
            args.data.display()
        ));
    }
    let t0 = std::time::Instant::now();
    let options = rsma_system::reproduce::ReproduceOptions {
        stale: if args.resume_only {
            rsma_system::store::StalePolicy::Refuse
        } else {
            rsma_system::store::StalePolicy::Recompute
        },
    };
    let outcome = rsma_system::reproduce::reproduce_with(
        &args.out,
        &rsma_system::reproduce::Plan::new(args.quick),
        data,
        options,
        &progress,
    )?;
    pb.finish_and_clear();
    println!(
        "reproduction finished in {:.0} s: {}",
        t0.elapsed().as_secs_f64(),
        outcome.report.display()
    );
    strict_check(&outcome.nonconverged, args.strict)
}

struct Bar(ProgressBar);

impl Bar {
    fn println(&self, text: String) {
        if self.0.is_hidden() {
            eprintln!("{text}");
        } else {
            self.0.println(text);
        }
    }
}

impl SweepProgress for Bar {
    fn start(&self, total: usize, already_done: usize) {
        self.0.set_length(total as u64);
        self.0.set_position(already_done as u64);
        if already_done > 0 {
            self.println(format!(
                "resuming: {already_done} of {total} points already done"
            ));
        }
    }
    fn note(&self, text: &str) {
        self.println(text.to_string());
    }
    fn finished(&self, point: &Point, ok: bool) {
        if !ok {
            self.println(format!(
                "point {} ({}) failed; see its file",
                point.id,
                point.label()
            ));
        }
        self.0.inc(1);
        // Not a terminal (a SLURM log): one line per point with the elapsed time and the ETA.
        if self.0.is_hidden() && !crate::verbosity::quiet() {
            eprintln!(
                "point {}/{} {} ({}) {}; elapsed {:.0} s, ETA {:.0} s",
                self.0.position(),
                self.0.length().unwrap_or(0),
                point.id,
                point.label(),
                if ok { "done" } else { "failed" },
                self.0.elapsed().as_secs_f64(),
                self.0.eta().as_secs_f64()
            );
        }
    }
}

fn bar() -> ProgressBar {
    let pb = ProgressBar::new(0);
    if let Ok(style) = ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} points {msg}",
    ) {
        pb.set_style(style);
    }
    pb
}

pub fn sweep(args: SweepArgs) -> anyhow::Result<()> {
    if let Some(SweepCommand::Merge {
        out,
        inputs,
        allow_partial,
    }) = args.command
    {
        // Every input must be a sweep output folder; expected vs found points per shard, and
        // an incomplete merge is an error unless --allow-partial (sweep::merge_checked).
        let report = sweep::merge_checked(&inputs, &out, allow_partial)?;
        if !crate::verbosity::quiet() {
            for shard in &report.shards {
                eprintln!("sweep merge: {shard}");
            }
        }
        if !report.complete() {
            eprintln!(
                "warning: partial merge (--allow-partial): {}",
                report.describe()
            );
        }
        println!(
            "merged {} points ({}) into {}",
            report.merged,
            report.describe(),
            out.join("sweep.csv").display()
        );
        return Ok(());
    }
    let path = args
        .config
        .context("`sweep` needs --config FILE (a sweep file, see examples/sweep.toml)")?;
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read sweep file {}", path.display()))?;
    let spec = SweepSpec::from_toml_str(&text)
        .with_context(|| format!("sweep file {}", path.display()))?;
    let shard: Shard = args.shard.parse()?;
    let pb = bar();
    let policy = if args.resume_only {
        rsma_system::store::StalePolicy::Refuse
    } else {
        rsma_system::store::StalePolicy::Recompute
    };
    let summary = sweep::run_sweep_with(
        &spec,
        &args.out,
        shard,
        policy,
        rsma_system::evaluate_point,
        &Bar(pb.clone()),
    )?;
    pb.finish_and_clear();
    println!(
        "sweep: {} points in this shard, {} already done, {} computed, {} failed; results in {}",
        summary.points_in_shard,
        summary.skipped,
        summary.computed,
        summary.failed,
        args.out.join("points").display()
    );
    if summary.failed > 0 {
        anyhow::bail!(
            "{} sweep points failed (their errors are in their point files); rerun to retry them",
            summary.failed
        );
    }
    let nonconverged = sweep::shard_nonconverged(&spec, &args.out, shard)?;
    strict_check(&nonconverged, args.strict)
}
