//! `cavenav render`: offscreen frame dumps of one episode.

use anyhow::Result;
use cavenav_runs::RenderSpec;
use clap::Args;
use std::path::PathBuf;

use super::flags::{Bars, DriverArg, ReflexFlags, Setup};

/// Arguments of `cavenav render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Suite of the episode (test1, test2, test3, random, caves, approach, a mine family such as
    /// ramps, handdrawn, or a map file).
    #[arg(long, conflicts_with = "map", required_unless_present = "map")]
    pub suite: Option<String>,
    /// Index of the episode within the suite (as in `cavenav eval`).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub episode: u64,
    /// A map file to run instead of a suite (its goal, or one drawn from the seed).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Who drives.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// The network that drives with `--driver policy` (a checkpoint, as in `cavenav eval`).
    #[arg(long, value_name = "FILE", required_if_eq("driver", "policy"))]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub reflexes: ReflexFlags,
    /// Frames to dump at most (the episode may end sooner).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=10_000_000), allow_negative_numbers = true)]
    pub steps: u32,
    /// Dump every N-th frame.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..), allow_negative_numbers = true)]
    pub every: u32,
    /// Master seed (as in `cavenav eval`).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    #[command(flatten)]
    pub setup: Setup,
    /// Camera image scale (nearest neighbour), 1 to 64.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=64), allow_negative_numbers = true)]
    pub scale: u32,
    /// Pixels per cell of the top-down view, 1 to 64.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=64), allow_negative_numbers = true)]
    pub cell_px: u32,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `cavenav render`.
pub fn run(args: RenderArgs) -> Result<()> {
    let suite = match (&args.suite, &args.map) {
        (Some(name), None) => name.clone(),
        (None, Some(path)) => path.to_string_lossy().into_owned(),
        _ => anyhow::bail!("give either --suite or --map"),
    };
    let spec = RenderSpec {
        suite,
        episode: args.episode,
        driver: args.driver.into(),
        model: args.model.clone(),
        reflexes: args.reflexes.for_driver(args.driver.into())?,
        steps: args.steps,
        every: args.every,
        seed: args.seed,
        preset: args.setup.preset.clone(),
        sensors: args.setup.sensors,
        scale: args.scale,
        cell_px: args.cell_px,
        out: args.out.clone(),
    };
    let report = cavenav_runs::render(&spec, &Bars::default())?;
    match &report.ended {
        Some(r) => eprintln!("episode ended: {:?} after {} steps", r.outcome, r.steps),
        None => eprintln!("episode still running after {} steps", args.steps),
    }
    eprintln!("wrote {} frames to {}", report.frames, args.out.display());
    Ok(())
}
