//! Writes mine maps as text: `cargo run -p cavenav_world --example mine_maps -- DIR FAMILY SEED...`.
use cavenav_core::Preset;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dir, family) = (&args[0], args[1].as_str());
    let preset = Preset::paper();
    for seed in &args[2..] {
        let seed: u64 = seed.parse().unwrap();
        let m = match family {
            "pillars" => cavenav_world::generate_pillars(&preset, seed),
            "drifts" => cavenav_world::generate_drifts(&preset, seed),
            "loops" => cavenav_world::generate_loops(&preset, seed),
            "chambers" => cavenav_world::generate_chambers(&preset, seed),
            "ramps" => cavenav_world::generate_ramps(&preset, seed),
            "pinches" => cavenav_world::generate_pinches(&preset, seed),
            _ => cavenav_world::generate_mixed(&preset, seed),
        }
        .unwrap();
        let path = format!("{dir}/{family}_{seed}.txt");
        cavenav_world::save_map(&m.map, std::path::Path::new(&path)).unwrap();
        let l = &m.layout;
        println!(
            "{path}: attempt {} pillars {} dead_ends {} rings {} passages {} switchbacks {} pinches {} parts {:?}",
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
}
