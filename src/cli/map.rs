//! `cavenav map`: generate a map and write it.

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

use cavenav_runs::assets;

/// Arguments of `cavenav map`.
#[derive(Args, Debug)]
pub struct MapArgs {
    /// Generator: winding (the paper's) or caves.
    #[arg(long, default_value = "winding")]
    pub generator: String,
    /// Seed of the map.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also place a goal, drawn from the seed as in an episode.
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
    let generator: cavenav_world::Generator = args.generator.parse()?;
    let mut map = generator.generate(&preset, args.seed)?;
    if args.goal {
        cavenav_world::place_goal(&mut map, args.seed, preset.agent.radius)?;
    }
    cavenav_world::save_map(&map, &args.out).with_context(|| format!("cannot write map {}", args.out.display()))?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}
