//! `cavenav collect`: demonstrations of a scripted driver (or DAgger data of a network),
//! recorded into a dataset.

use anyhow::Result;
use cavenav_runs::{CollectSpec, DEFAULT_COLLECT_SEED};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

use super::flags::{Bars, DriverArg, Envs, ReflexFlags, Setup, TeacherArg, MAX_EPISODES};

/// Arguments of `cavenav collect`.
#[derive(Args, Debug)]
pub struct CollectArgs {
    /// Who demonstrates. `policy`: the network of `--model` drives and the expert labels every
    /// frame (DAgger data: the dataset gets an `expert_action` column, which training learns).
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// With `--driver policy`: the checkpoint that drives.
    #[arg(long, value_name = "FILE", required_if_eq("driver", "policy"))]
    pub model: Option<PathBuf>,
    /// The policy driver's rules beyond the network (as `eval`'s); the labels stay the expert's.
    #[command(flatten)]
    pub reflexes: ReflexFlags,
    /// Suites, comma-separated: test1, test2, test3, random, caves, approach, the mine families
    /// (pillars, drifts, loops, chambers, ramps, pinches, mixed), handdrawn, or map files.
    #[arg(long, value_delimiter = ',', default_value = "random", value_name = "SUITE,...")]
    pub suite: Vec<String>,
    /// Episodes per suite.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=MAX_EPISODES), allow_negative_numbers = true)]
    pub episodes: u64,
    /// Master seed of the episodes. The default (1000) differs from `eval`'s (0), so that a
    /// policy is evaluated on episodes it was not trained on.
    #[arg(long, default_value_t = DEFAULT_COLLECT_SEED, allow_negative_numbers = true)]
    pub seed: u64,
    #[command(flatten)]
    pub envs: Envs,
    #[command(flatten)]
    pub setup: Setup,
    /// Exploration noise: the share of 10-tick windows that start with a burst of random
    /// actions (about half of it is the share of random ticks). With noise, the dataset gets
    /// the expert's label of every frame, which training learns (recovery from the states the
    /// noise leads to). 0: none.
    #[arg(long, default_value_t = 0.0, value_name = "RATE", allow_negative_numbers = true)]
    pub noise: f32,
    /// Dataset directory: created, or continued when it holds a dataset.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Who labels the frames when they are labelled (`--driver policy`, or noise): the paper's
    /// expert, or the exploring expert (the dataset then records the map memory too).
    #[arg(long, value_enum, default_value = "expert")]
    pub teacher: TeacherArg,
}

/// Runs `cavenav collect`.
pub fn run(args: CollectArgs) -> Result<()> {
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.noise),
        "--noise must be in [0, 1] (a share of windows), not {}",
        args.noise
    );
    let spec = CollectSpec {
        driver: args.driver.into(),
        model: args.model.clone(),
        reflexes: args.reflexes.for_driver(args.driver.into())?,
        suites: args.suite.clone(),
        episodes: args.episodes,
        envs: args.envs.envs,
        seed: args.seed,
        preset: args.setup.preset.clone(),
        sensors: args.setup.sensors,
        noise: args.noise,
        out: args.out.clone(),
        teacher: args.teacher.into(),
    };
    let started = Instant::now();
    let report = cavenav_runs::collect(&spec, &Bars::default())?;
    let seconds = started.elapsed().as_secs_f64();
    println!("| suite | episodes | frames | goal | crash | timeout |");
    println!("|-------|---------:|-------:|-----:|------:|--------:|");
    let mut frames = 0;
    for c in &report.suites {
        let o = c.outcomes;
        println!("| {} | {} | {} | {} | {} | {} |", c.name, c.episodes, c.frames, o.goal, o.crash, o.timeout);
        frames += c.frames;
    }
    println!(
        "{} demonstrations (seed {}) -> {}: now {} episodes, {} frames",
        report.driver,
        report.seed,
        args.out.display(),
        report.dataset_episodes,
        report.dataset_frames
    );
    eprintln!("took {seconds:.1} s ({:.0} frames/s)", frames as f64 / seconds.max(1e-9));
    Ok(())
}
