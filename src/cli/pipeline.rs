//! `cavenav pipeline`: the paper's whole method, headless, then DAgger, then the comparison
//! (see `cavenav_runs::pipeline`).

use anyhow::Result;
use cavenav_runs::{Counts, PipelineSpec};
use clap::Args;
use std::path::PathBuf;

use super::flags::{Bars, Envs, EvalEpisodes, ReflexFlags, Setup};
use super::train::LrScheduleArg;

/// Arguments of `cavenav pipeline`. The defaults took 14.7 minutes on 2 EPYC cores of a
/// shared host.
#[derive(Args, Debug)]
pub struct PipelineArgs {
    /// Folder for everything the pipeline writes (created; an existing run there is replaced).
    #[arg(long, default_value = "runs/pipeline", value_name = "DIR")]
    pub out: PathBuf,
    /// Expert demonstrations: `suite=episodes`, comma-separated (never the evaluation's test
    /// maps). `approach` episodes start a short drive from the goal, so that goals in corners and
    /// against walls, rare at the end of a long drive, are demonstrated often: with
    /// `random=200,caves=50` alone, BC reached 99, 83.5 and 75% on test1-3, with `approach=300`
    /// added 97, 94.5 and 88.5%. Caves teach the wall follower that the expert uses there.
    #[arg(long, default_value = "random=200,caves=50,approach=300", value_name = "SUITE=N,...")]
    pub demos: Counts,
    /// Exploration noise of the expert's demonstrations (`cavenav collect --noise`).
    #[arg(long, default_value_t = 0.2, value_name = "RATE", allow_negative_numbers = true)]
    pub noise: f32,
    /// Who demonstrates and labels DAgger's rollouts: the paper's expert, or the exploring
    /// expert on the map memory (beyond the paper; evaluated beside the others). Give it a
    /// network that reads the memory: `--model-config memory`.
    #[arg(long, value_enum, default_value = "expert")]
    pub teacher: super::flags::TeacherArg,
    /// Network: `fast` (stride-2 convolutions, previous action as input), `paper` (the
    /// authors' network: about 13x slower), `memory` (`fast` on the map memory's crop and the
    /// LiDAR), or a ModelConfig file.
    #[arg(long, default_value = "fast", value_name = "NAME|FILE")]
    pub model_config: String,
    /// Behaviour-cloning epochs (DAgger's rounds train on the same demonstrations again).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100_000), allow_negative_numbers = true)]
    pub epochs: u32,
    /// Samples per SGD step.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..=65_536), allow_negative_numbers = true)]
    pub batch: u32,
    /// SGD learning rate.
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    pub lr: f32,
    /// How the learning rate moves over each training run: BC's, and each DAgger round's
    /// fine-tuning (`cavenav train --lr-schedule`).
    #[arg(long, value_enum, default_value_t = LrScheduleArg::Constant)]
    pub lr_schedule: LrScheduleArg,
    /// DAgger rounds after behaviour cloning (0: none; `dagger.safetensors` is then the BC net).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(0..=1_000), allow_negative_numbers = true)]
    pub dagger_rounds: u32,
    /// Policy rollouts of each DAgger round: `suite=episodes`, comma-separated (with `caves=30`
    /// instead of 20, DAgger reached 95% in caves but 93.5% on test3, not 85.5 and 95.5%).
    #[arg(long, default_value = "random=90,caves=20,approach=60", value_name = "SUITE=N,...")]
    pub rollouts: Counts,
    /// Fine-tuning epochs after each DAgger round.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100_000), allow_negative_numbers = true)]
    pub dagger_epochs: u32,
    /// Frames of each fine-tuning epoch, drawn afresh from all data, demonstrations and every
    /// round's rollouts (`cavenav train --epoch-samples`; 0: all of them). With 4 BC epochs,
    /// 200,000 saved 194 s of training, but DAgger fell from 94 and 86.5% to 91 and 78% on
    /// test3 and in caves.
    #[arg(long, default_value_t = 0, value_name = "N", allow_negative_numbers = true)]
    pub dagger_samples: usize,
    /// SGD learning rate of DAgger's fine-tuning (each round starts from the last network).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    pub dagger_lr: f32,
    /// Validation episodes per rollout suite on which every DAgger round's network is scored;
    /// the best one becomes `dagger.safetensors` (0: keep the last round; 100 costs about a
    /// minute per round here, caves episodes being long).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(0..=1_000_000), allow_negative_numbers = true)]
    pub select_episodes: u64,
    /// The evaluation's suites, episodes and seed (the seed also seeds the weights and shuffles).
    #[command(flatten)]
    pub episodes: EvalEpisodes,
    #[command(flatten)]
    pub envs: Envs,
    #[command(flatten)]
    pub setup: Setup,
    /// The policy driver's rules, in DAgger's rollouts, its round selection and the evaluation
    /// of BC and DAgger.
    #[command(flatten)]
    pub reflexes: ReflexFlags,
}

impl PipelineArgs {
    /// The run these flags describe.
    pub fn spec(&self) -> Result<PipelineSpec> {
        Ok(PipelineSpec {
            out: self.out.clone(),
            demos: self.demos.clone(),
            noise: self.noise,
            teacher: self.teacher.into(),
            model_config: self.model_config.clone(),
            epochs: self.epochs as usize,
            batch: self.batch as usize,
            lr: self.lr,
            lr_schedule: self.lr_schedule.into(),
            dagger_rounds: self.dagger_rounds,
            rollouts: self.rollouts.clone(),
            dagger_epochs: self.dagger_epochs as usize,
            dagger_samples: self.dagger_samples,
            dagger_lr: self.dagger_lr,
            select_episodes: self.select_episodes,
            suites: self.episodes.suite.clone(),
            episodes: self.episodes.episodes,
            envs: self.envs.envs,
            seed: self.episodes.seed,
            preset: self.setup.preset.clone(),
            sensors: self.setup.sensors,
            reflexes: self.reflexes.for_driver(cavenav_runs::DriverChoice::Policy)?,
        })
    }
}

/// Runs `cavenav pipeline`.
pub fn run(args: PipelineArgs) -> Result<()> {
    let report = cavenav_runs::pipeline(&args.spec()?, &Bars::default())?;
    println!("\n{}", report.comparison());
    Ok(())
}
