//! `cavenav lofo`: leave one family out (see `cavenav_runs::lofo`).

use anyhow::Result;
use cavenav_runs::{LofoSpec, PipelineSpec};
use clap::Args;
use std::path::PathBuf;

use super::flags::{Bars, Envs, Setup, TeacherArg, MAX_EPISODES};

/// Arguments of `cavenav lofo`.
#[derive(Args, Debug)]
pub struct LofoArgs {
    /// Folder of the run: each fold's pipeline in `DIR/FAMILY`, the table in `DIR/report.md`.
    #[arg(long, default_value = "runs/lofo", value_name = "DIR")]
    pub out: PathBuf,
    /// The families, comma-separated, each left out in turn (generated suites: random, caves,
    /// pillars, drifts, loops, chambers, ramps, pinches, mixed).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "random,caves,pillars,drifts,loops,chambers,ramps,pinches,mixed",
        value_name = "FAMILY,..."
    )]
    pub families: Vec<String>,
    /// Demonstrations of each family trained on.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=MAX_EPISODES), allow_negative_numbers = true)]
    pub demos: u64,
    /// DAgger rollouts of each family trained on, per round.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=MAX_EPISODES), allow_negative_numbers = true)]
    pub rollouts: u64,
    /// Who demonstrates and labels: the exploring expert (it copes with every family) or the
    /// paper's expert.
    #[arg(long, value_enum, default_value = "explorer")]
    pub teacher: TeacherArg,
    /// Network: `memory` (the map memory's crop and the LiDAR), `fast`, `paper` or a file.
    #[arg(long, default_value = "memory", value_name = "NAME|FILE")]
    pub model_config: String,
    /// Behaviour-cloning epochs of each fold.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100_000), allow_negative_numbers = true)]
    pub epochs: u32,
    /// DAgger rounds of each fold.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=100), allow_negative_numbers = true)]
    pub dagger_rounds: u32,
    /// Evaluation episodes of the family left out.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=MAX_EPISODES), allow_negative_numbers = true)]
    pub episodes: u64,
    /// Master seed of the evaluation episodes, the weights and the shuffles.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    #[command(flatten)]
    pub envs: Envs,
    #[command(flatten)]
    pub setup: Setup,
}

/// Runs `cavenav lofo`.
pub fn run(args: LofoArgs) -> Result<()> {
    let spec = LofoSpec {
        families: args.families.clone(),
        demos: args.demos,
        rollouts: args.rollouts,
        pipeline: PipelineSpec {
            out: args.out.clone(),
            teacher: args.teacher.into(),
            model_config: args.model_config.clone(),
            epochs: args.epochs as usize,
            dagger_rounds: args.dagger_rounds,
            episodes: args.episodes,
            seed: args.seed,
            envs: args.envs.envs,
            preset: args.setup.preset.clone(),
            sensors: args.setup.sensors,
            ..PipelineSpec::default()
        },
    };
    let report = cavenav_runs::lofo(&spec, &Bars::default())?;
    println!("\n{}", report.markdown());
    Ok(())
}
