//! Subcommands of `cavenav`, one file each.

mod background;
mod bench;
mod collect;
mod eval;
mod frames;
mod map;
mod pipeline;
mod render;
mod report;
mod teleop;
mod train;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use cavenav_gpu::SensorChoice;
use indicatif::{ProgressBar, ProgressStyle};

/// Cave navigation: simulate, teach, learn, and judge robots that look for a target in caves.
#[derive(Parser, Debug)]
#[command(name = "cavenav", version, about, propagate_version = true)]
pub struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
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
    /// Generate a map and write it as text or PNG.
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
    /// Teach by driving: a live window (keyboard, gamepad) with the paper's five controls, or headless.
    Teleop(teleop::TeleopArgs),
}

/// Drivers selectable on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriverArg {
    /// The scripted expert (sees only its own sensors).
    Expert,
    /// The planner that knows the map and the goal.
    Oracle,
    /// A trained network (`--model FILE`), from the agent's own camera and LiDAR.
    Policy,
}

impl From<DriverArg> for cavenav_core::Driver {
    fn from(d: DriverArg) -> Self {
        match d {
            DriverArg::Expert => cavenav_core::Driver::Expert,
            DriverArg::Oracle => cavenav_core::Driver::Oracle,
            DriverArg::Policy => cavenav_core::Driver::Policy,
        }
    }
}

/// The sensor backend of a run: `--sensors` when given, else the preset's `sensors.backend`.
pub(crate) fn resolve_sensors(flag: Option<SensorChoice>, preset: &cavenav_core::Preset) -> SensorChoice {
    flag.unwrap_or(preset.sensors.backend)
}

/// Checks that the sensor backend asked for can be had: `gpu` without a usable adapter is an
/// error here, before any work starts; `auto` and `cpu` always can.
pub(crate) fn check_sensors(choice: SensorChoice) -> Result<()> {
    if choice == SensorChoice::Gpu {
        let gpu = cavenav_gpu::GpuSensors::new()
            .context("--sensors gpu: no usable GPU (try --sensors auto or cpu)")?;
        eprintln!("sensors: GPU on {}", gpu.adapter());
    }
    Ok(())
}

/// Adds the sensor backend to a run's App: the CPU caster is always there; `gpu` and `auto`
/// add the wgpu caster, which takes over when it opens (`auto` falls back to the CPU, logged).
pub(crate) fn add_sensors(app: &mut bevy_app::App, choice: SensorChoice) {
    if choice != SensorChoice::Cpu {
        app.add_plugins(cavenav_gpu::GpuSensorsPlugin { choice });
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    init_logging(cli.verbose);
    anyhow::ensure!(cli.threads != Some(0), "--threads must be at least 1");
    // 0: rayon's default (RAYON_NUM_THREADS, else one thread per core).
    let pool = rayon::ThreadPoolBuilder::new().num_threads(cli.threads.unwrap_or(0));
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

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub(crate) fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}
