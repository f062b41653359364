//! Rewrites the fixed test maps `assets/maps/test1.txt` .. `test3.txt` from their seeds
//! ([`cavenav_world::TEST_MAPS`]).
//!
//! `cargo run -p cavenav_world --example make_test_maps [-- <maps dir>]`; the directory defaults
//! to the workspace's `assets/maps`.

use std::path::PathBuf;

use cavenav_world::{WorldError, TEST_MAPS};

fn main() -> Result<(), WorldError> {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/maps"));
    let dir = dir.canonicalize().unwrap_or(dir);
    for t in TEST_MAPS {
        let path = dir.join(t.file_name());
        let text = t.file_text()?;
        std::fs::write(&path, text).map_err(|source| WorldError::Write { path: path.display().to_string(), source })?;
        println!("wrote {} (seed {}, {} segments)", path.display(), t.seed, t.segments);
    }
    Ok(())
}
