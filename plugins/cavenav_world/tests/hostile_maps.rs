//! Hostile map files: sizes from a file are bounded before anything is allocated from them,
//! and arbitrary or mutated text and PNG maps never panic: they load (a valid map) or give an
//! error naming the file.

use std::io::Cursor;

use cavenav_core::{CaveMap, Cell, Preset};
use cavenav_world::{
    check_map, load_map, parse_text, to_image, to_text, Location, MapFileProblem, WorldError, MAX_MAP_FILE_BYTES,
    MAX_MAP_SIDE, TEST_MAPS,
};
use image::ImageFormat;
use proptest::prelude::*;

fn small_map() -> CaveMap {
    parse_text("########\n#S.....#\n#..##..#\n#.....G#\n########\n", "m").unwrap()
}

fn png_bytes(map: &CaveMap) -> Vec<u8> {
    let mut bytes = Cursor::new(Vec::new());
    to_image(map).write_to(&mut bytes, ImageFormat::Png).unwrap();
    bytes.into_inner()
}

/// Loads `bytes` as the file `name` in a fresh directory.
fn load(name: &str, bytes: &[u8]) -> Result<CaveMap, WorldError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    load_map(&path)
}

fn assert_names_the_file(result: &Result<CaveMap, WorldError>, name: &str) {
    match result {
        Ok(map) => assert!(map.validate().is_ok(), "a map that loads is valid"),
        Err(e) => assert!(e.to_string().contains(name), "{e}"),
    }
}

#[test]
fn a_row_wider_than_the_limit_stops_at_the_limit() {
    let row = "#".repeat(MAX_MAP_SIDE + 1);
    let err = parse_text(&format!("{row}\n"), "wide.txt").unwrap_err();
    match err {
        WorldError::MapFile {
            location: Location::Text { line: 1, column },
            problem: MapFileProblem::TooLarge { .. },
            ..
        } => {
            assert_eq!(column, MAX_MAP_SIDE + 1);
        }
        other => panic!("{other}"),
    }
}

#[test]
fn a_huge_file_is_refused_before_it_is_read() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["huge.txt", "huge.png"] {
        let path = dir.path().join(name);
        std::fs::File::create(&path).unwrap().set_len(MAX_MAP_FILE_BYTES + 1).unwrap();
        let err = load_map(&path).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("at most"), "{err}");
    }
}

/// A PNG whose header says `width x height` (a valid 1 x 1 image with its IHDR rewritten).
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut bytes = png_bytes(&CaveMap::filled(1, 1, Cell::Free));
    // Signature (8), IHDR length (4), "IHDR" (4), then width and height, then 5 bytes, then CRC.
    bytes[16..20].copy_from_slice(&width.to_be_bytes());
    bytes[20..24].copy_from_slice(&height.to_be_bytes());
    let crc = crc32fast::hash(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    bytes
}

#[test]
fn a_png_claiming_a_huge_size_is_refused_from_its_header() {
    let err = load("big.png", &png_claiming(100_000, 100_000)).unwrap_err();
    assert!(
        matches!(&err, WorldError::MapFile { problem: MapFileProblem::TooLarge { width: 100_000, .. }, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("big.png"), "{err}");
    // Within the limit the header passes and the (missing) pixels are the error.
    let err = load("short.png", &png_claiming(64, 64)).unwrap_err();
    assert!(matches!(err, WorldError::Image { .. }), "{err}");
}

/// `bytes` with each `(position, value)` written over (positions wrap around).
fn overwrite(mut bytes: Vec<u8>, edits: &[(usize, u8)]) -> Vec<u8> {
    for &(at, value) in edits {
        let at = at % bytes.len();
        bytes[at] = value;
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_maps_never_panic(text in "([#.GS \t\r\n;=,-]|[0-9]|heading|start|cavenav map v1){0,120}") {
        let result = parse_text(&text, "fuzz.txt");
        assert_names_the_file(&result, "fuzz.txt");
        if let Ok(map) = result {
            let _ = check_map(&map, &Preset::paper(), "fuzz.txt");
        }
    }

    #[test]
    fn mutated_test_maps_never_panic(edits in prop::collection::vec((any::<usize>(), prop::sample::select(b"#.GS\n;= x\r".to_vec())), 1..12)) {
        let text = TEST_MAPS[0].file_text().unwrap();
        let bytes = overwrite(text.into_bytes(), &edits);
        let result = load("fuzz.txt", &bytes);
        assert_names_the_file(&result, "fuzz.txt");
        if let Ok(map) = result {
            let _ = check_map(&map, &Preset::paper(), "fuzz.txt");
        }
    }

    #[test]
    fn arbitrary_and_mutated_pngs_never_panic(
        noise in prop::collection::vec(any::<u8>(), 0..200),
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
    ) {
        assert_names_the_file(&load("noise.png", &noise), "noise.png");
        let bytes = overwrite(png_bytes(&small_map()), &edits);
        assert_names_the_file(&load("fuzz.png", &bytes), "fuzz.png");
    }

    #[test]
    fn the_map_check_never_panics(
        w in 1u32..12, h in 1u32..12, walls in prop::collection::vec(any::<bool>(), 144),
        sx in 0.0f32..12.0, sy in 0.0f32..12.0, goal in any::<Option<(u32, u32)>>(), radius in 0.05f32..3.0,
    ) {
        let mut map = CaveMap::filled(w, h, Cell::Free);
        for y in 0..h {
            for x in 0..w {
                if walls[(y * 12 + x) as usize] {
                    map.set(x, y, Cell::Wall);
                }
            }
        }
        if let Some((gx, gy)) = goal {
            map.set_goal(glam::UVec2::new(gx % w, gy % h));
        }
        map.start = glam::Vec2::new(sx, sy);
        let mut preset = Preset::paper();
        preset.agent.radius = radius;
        if let Err(e) = check_map(&map, &preset, "grid.txt") {
            prop_assert!(e.to_string().starts_with("grid.txt") || matches!(e, WorldError::BadRadius(_)), "{}", e);
        } else {
            // What passed really is a map an episode can start on.
            prop_assert!(map.validate().is_ok());
            let text = to_text(&map);
            prop_assert!(parse_text(&text, "m").is_ok() || !map.start_heading_deg.is_finite());
        }
    }
}
