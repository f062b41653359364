//! Writes maps of a mine family as text and prints what each holds.
//!
//! `cargo run -p cavenav_world --example mine_maps -- DIR FAMILY SEED...`, with FAMILY one of
//! pillars, drifts, loops, chambers, ramps, pinches, mixed; the maps are drawn under the paper
//! preset and written to `DIR/FAMILY_SEED.txt`.

use std::path::Path;

use cavenav_core::Preset;
use cavenav_world::{MineMap, WorldError};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, family, seeds @ ..] = args.as_slice() else {
        return Err("usage: mine_maps DIR FAMILY SEED...".into());
    };
    let generate: fn(&Preset, u64) -> Result<MineMap, WorldError> = match family.as_str() {
        "pillars" => cavenav_world::generate_pillars,
        "drifts" => cavenav_world::generate_drifts,
        "loops" => cavenav_world::generate_loops,
        "chambers" => cavenav_world::generate_chambers,
        "ramps" => cavenav_world::generate_ramps,
        "pinches" => cavenav_world::generate_pinches,
        "mixed" => cavenav_world::generate_mixed,
        other => return Err(format!("no mine family `{other}`").into()),
    };
    let preset = Preset::paper();
    for seed in seeds {
        let m = generate(&preset, seed.parse()?)?;
        let path = Path::new(dir).join(format!("{family}_{seed}.txt"));
        cavenav_world::save_map(&m.map, &path)?;
        let l = &m.layout;
        println!(
            "{}: attempt {}, {} pillars, {} dead ends, {} rings, {} passages, {} switchbacks, {} pinches, parts {:?}",
            path.display(),
            m.attempt,
            l.pillars,
            l.dead_ends.len(),
            l.rings.len(),
            l.passages.len(),
            l.switchbacks.len(),
            l.pinches.len(),
            l.parts
        );
    }
    Ok(())
}
