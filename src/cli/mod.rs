//! Subcommands of `cavenav`, one file each: each parses its flags, builds a spec of
//! `cavenav_runs`, calls it and prints what it returns.

mod bench;
mod collect;
mod eval;
mod flags;
mod lofo;
mod map;
mod pipeline;
mod render;
mod report;
mod teleop;
mod train;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

pub use flags::Bars;

/// Cave navigation: simulate, teach, learn, and judge robots that look for a target in caves.
#[derive(Parser, Debug)]
#[command(name = "cavenav", version, about, propagate_version = true)]
pub struct Cli {
    /// Worker threads, 1 to 1024 (default: all cores). Results do not depend on it.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=1024), allow_negative_numbers = true)]
    pub threads: Option<u16>,
    /// Log more (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// What to do.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Monte-Carlo evaluation of a driver over suites of episodes.
    Eval(eval::EvalArgs),
    /// Offscreen frame dumps (camera and top-down view) of one episode, as PNG.
    Render(render::RenderArgs),
    /// Generate a map, or convert a map file, and write it as text or PNG.
    Map(map::MapArgs),
    /// Measure simulation speed (agent-steps per second) at several environment counts.
    Bench(bench::BenchArgs),
    /// Record demonstrations (observation, action) of a scripted driver into a dataset.
    Collect(collect::CollectArgs),
    /// Train the policy network on a dataset (behaviour cloning); writes a checkpoint.
    Train(train::TrainArgs),
    /// Work with evaluation reports: merge the shards of a run, compare drivers.
    Report(report::ReportArgs),
    /// The whole method: expert demonstrations, behaviour cloning, DAgger, and the evaluation
    /// of the expert, the oracle and both policies (the paper's Table 2) into one report.
    Pipeline(pipeline::PipelineArgs),
    /// Leave one family out: for each map family, the pipeline trained on the others and
    /// evaluated on it, beside its teacher and the oracle, in one table.
    Lofo(lofo::LofoArgs),
    /// Teach by driving: a live window (keyboard, gamepad) with the paper's five controls, or headless.
    Teleop(teleop::TeleopArgs),
}

/// The message of an error that stops the command: the error, then each cause in the chain
/// that its message does not already give (library errors spell out their source, and anyhow's
/// chain would repeat it).
pub fn message(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    init_logging(cli.verbose);
    // 0: rayon's default (RAYON_NUM_THREADS, else one thread per core).
    let pool = rayon::ThreadPoolBuilder::new().num_threads(cli.threads.map_or(0, usize::from));
    match cli.command {
        // The window's event loop wants the main thread; the pool is rayon's global one.
        Command::Teleop(args) => {
            pool.build_global().context("cannot start the worker threads")?;
            teleop::run(args)
        }
        // Every other command runs on a worker of the pool, so that its parallel loops start
        // there rather than being handed to the pool one by one, the caller sleeping until each
        // ends (evaluations ran 10-25% faster on 2 cores).
        command => pool.build().context("cannot start the worker threads")?.install(|| run_command(command)),
    }
}

fn run_command(command: Command) -> Result<()> {
    match command {
        Command::Eval(args) => eval::run(args),
        Command::Render(args) => render::run(args),
        Command::Map(args) => map::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Collect(args) => collect::run(args),
        Command::Train(args) => train::run(args),
        Command::Report(args) => report::run(args),
        Command::Pipeline(args) => pipeline::run(args),
        Command::Lofo(args) => lofo::run(args),
        Command::Teleop(args) => teleop::run(args),
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
