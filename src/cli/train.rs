//! `cavenav train`: behaviour cloning of a dataset's (observation, action) pairs.

use anyhow::Result;
use cavenav_runs::{LrSchedule, TrainSpec};
use clap::{Args, ValueEnum};
use std::path::PathBuf;

use super::flags::Bars;

/// How the learning rate moves over a run.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LrScheduleArg {
    /// `--lr` at every step.
    Constant,
    /// From `--lr` down to 0 along half a cosine, over all the run's steps.
    Cosine,
}

impl From<LrScheduleArg> for LrSchedule {
    fn from(s: LrScheduleArg) -> Self {
        match s {
            LrScheduleArg::Constant => LrSchedule::Constant,
            LrScheduleArg::Cosine => LrSchedule::Cosine,
        }
    }
}

/// Arguments of `cavenav train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset directory (written by `cavenav collect`). Repeat it to train on several at once
    /// (e.g. the expert's demonstrations and DAgger data); their sensors must agree.
    #[arg(long, value_name = "DIR", required = true)]
    pub data: Vec<PathBuf>,
    /// Network: `paper` (the authors'), `fast` (stride-2 convolutions and the previous action as
    /// an input, 13x fewer FLOPs), or the path of a TOML or JSON ModelConfig (missing fields take
    /// the paper's values). Default: `paper`, or the config of `--init`.
    #[arg(long, value_name = "NAME|FILE")]
    pub model_config: Option<String>,
    /// Start from this checkpoint's weights instead of a fresh initialisation (fine-tuning, as
    /// in DAgger's later rounds).
    #[arg(long, value_name = "FILE")]
    pub init: Option<PathBuf>,
    /// Passes over the training set.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000), allow_negative_numbers = true)]
    pub epochs: u32,
    /// Frames of each epoch: the first N of that epoch's shuffle of the training set, so
    /// that every epoch draws a fresh sample (default: all of them).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..), allow_negative_numbers = true)]
    pub epoch_samples: Option<u64>,
    /// Samples per SGD step (the paper: 1).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=65_536), allow_negative_numbers = true)]
    pub batch: u32,
    /// SGD learning rate (the paper: 0.01).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub lr: f32,
    /// How the learning rate moves over the run's steps (the paper: constant).
    #[arg(long, value_enum, default_value_t = LrScheduleArg::Constant)]
    pub lr_schedule: LrScheduleArg,
    /// Weight of each action class (forward,left,right) in the cross-entropy, e.g. `1,2,2` to
    /// count a missed turn twice (default: all 1, as the paper).
    #[arg(long, value_name = "F,L,R", value_delimiter = ',', allow_hyphen_values = true)]
    pub class_weights: Vec<f32>,
    /// Seed of the initial weights, the validation split and the shuffles.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    /// Share of the EPISODES held out for validation, in [0, 1).
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub val: f64,
    /// Checkpoint to write (safetensors); `FILE` with extension `.svg` gets the loss curve and
    /// `.metrics.json` the per-epoch metrics.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Runs `cavenav train`.
pub fn run(args: TrainArgs) -> Result<()> {
    anyhow::ensure!(args.lr.is_finite() && args.lr > 0.0, "--lr must be a positive number, not {}", args.lr);
    anyhow::ensure!(
        (0.0..1.0).contains(&args.val),
        "--val must be in [0, 1) (a share of the episodes), not {}",
        args.val
    );
    let spec = TrainSpec {
        data: args.data,
        model_config: args.model_config,
        init: args.init,
        epochs: args.epochs as usize,
        epoch_samples: args.epoch_samples.map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
        batch: args.batch as usize,
        lr: args.lr,
        lr_schedule: args.lr_schedule.into(),
        class_weights: args.class_weights,
        seed: args.seed,
        val: args.val,
        out: args.out,
    };
    cavenav_runs::train(&spec, &Bars::default())?;
    Ok(())
}
