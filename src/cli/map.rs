//! `cavenav map`: generate a map, or convert a map file, and write it as text or PNG.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

use cavenav_runs::assets;

/// Arguments of `cavenav map`.
#[derive(Args, Debug)]
pub struct MapArgs {
    /// Generator: winding (the paper's), caves, or a mine family: pillars (room-and-pillar),
    /// drifts (dead-end branches), loops (round pillar blocks), chambers (narrow passages),
    /// ramps (switchbacks), pinches (3-cell pinch points), mixed (all of them, 120 x 90). Each
    /// mine family's map has the size its preset section gives.
    #[arg(long, default_value = "winding", conflicts_with = "from")]
    pub generator: String,
    /// Seed of the map (and of its goal, with `--goal`).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
    /// Convert this map file (`.txt` or `.png`) instead of generating one.
    #[arg(long, value_name = "FILE")]
    pub from: Option<PathBuf>,
    /// Also place a goal, drawn from the seed as in an episode (on a converted map without one).
    #[arg(long)]
    pub goal: bool,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Output file: `.txt` (editable text) or `.png`.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Runs `cavenav map`.
pub fn run(args: MapArgs) -> Result<()> {
    let preset = assets::load_preset(&args.preset)?;
    let mut map = match &args.from {
        Some(path) => cavenav_world::load_map(path)?,
        None => {
            let generator: cavenav_world::Generator = args.generator.parse()?;
            generator.generate(&preset, args.seed).with_context(|| format!("preset {}", args.preset))?
        }
    };
    if args.goal && map.goal().is_none() {
        cavenav_world::place_goal(&mut map, args.seed, preset.agent.radius)
            .with_context(|| format!("preset {}", args.preset))?;
    }
    cavenav_world::save_map(&map, &args.out).with_context(|| format!("cannot write map {}", args.out.display()))?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
