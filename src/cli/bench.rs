//! `cavenav bench`: agent-steps per second of the whole tick at several environment counts.

use anyhow::Result;
use cavenav_runs::report::write_atomic;
use cavenav_runs::{BenchDriver, BenchSpec};
use clap::Args;
use std::path::PathBuf;

use super::flags::{Bars, Setup};

/// Arguments of `cavenav bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Environment counts to measure, comma-separated, each 1 to 65536.
    #[arg(long, value_delimiter = ',', default_value = "1,16,64,256,1024",
          value_parser = clap::value_parser!(u32).range(1..=65_536), allow_negative_numbers = true)]
    pub envs: Vec<u32>,
    /// Agent-steps to time at each count (after a warm-up of a tenth as many).
    #[arg(long, default_value_t = 400_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000), allow_negative_numbers = true)]
    pub agent_steps: u64,
    /// Suite the episodes come from.
    #[arg(long, default_value = "random")]
    pub suite: String,
    /// Who drives: the expert, the oracle, or random actions handed in from outside before
    /// each tick (as the Python environments do: the simulator's own cost).
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: BenchDriverArg,
    #[command(flatten)]
    pub setup: Setup,
    /// Write the figures as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// Who drives a bench.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum BenchDriverArg {
    /// The scripted expert (sees only its own sensors).
    Expert,
    /// The planner that knows the map and the goal.
    Oracle,
    /// Uniformly random actions from a fixed seed, handed in before each tick.
    External,
}

impl From<BenchDriverArg> for BenchDriver {
    fn from(d: BenchDriverArg) -> Self {
        match d {
            BenchDriverArg::Expert => BenchDriver::Expert,
            BenchDriverArg::Oracle => BenchDriver::Oracle,
            BenchDriverArg::External => BenchDriver::External,
        }
    }
}

/// Runs `cavenav bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let spec = BenchSpec {
        envs: args.envs,
        agent_steps: args.agent_steps,
        suite: args.suite,
        driver: args.driver.into(),
        preset: args.setup.preset,
        sensors: args.setup.sensors,
    };
    let report = cavenav_runs::bench(&spec, &Bars::default())?;
    print!("{}", report.table());
    if let Some(path) = &args.json {
        write_atomic(path, (serde_json::to_string_pretty(&report)? + "\n").as_bytes())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
