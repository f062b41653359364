//! The plain-text map format, version 1: one character per cell, editable by hand. The
//! format is described on [`parse_text`].

use std::path::Path;

use cavenav_core::{CaveMap, Cell};
use glam::{UVec2, Vec2};

use crate::{Location, MapFileProblem, WorldError};

/// The first line of every saved text map.
pub const TEXT_HEADER: &str = "; cavenav map v1";

/// The largest width or height a map file may have, in cells.
pub const MAX_MAP_SIDE: usize = 4096;

/// The largest map file read, text or PNG, in bytes: a text grid of [`MAX_MAP_SIDE`] squared
/// cells with `\r\n` line ends is 16.8 MB, and leaves room for comments.
pub const MAX_MAP_FILE_BYTES: u64 = 64 << 20;

/// Renders `map` in the text format (see [`parse_text`]).
pub fn to_text(map: &CaveMap) -> String {
    to_text_with_notes(map, &[])
}

/// Renders `map` with `notes` written as `; <note>` comment lines after the header. A note that
/// itself reads `heading = ...` or `start = ...` would be taken as metadata on load: avoid them.
pub fn to_text_with_notes(map: &CaveMap, notes: &[&str]) -> String {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let mut out = String::with_capacity((w + 1) * h + 128);
    out.push_str(TEXT_HEADER);
    out.push('\n');
    for note in notes {
        for line in note.lines() {
            out.push_str("; ");
            out.push_str(line);
            out.push('\n');
        }
    }
    out.push_str(&format!("; heading = {}\n", map.start_heading_deg));
    let start_cell = start_cell(map);
    let on_goal = start_cell.is_some_and(|c| map.get(c.x as i32, c.y as i32) == Cell::Goal);
    let centred = map.start.fract() == Vec2::splat(0.5);
    if start_cell.is_none() || on_goal || !centred {
        out.push_str(&format!("; start = {} {}\n", map.start.x, map.start.y));
    }
    for y in 0..h {
        for x in 0..w {
            let cell = map.get(x as i32, y as i32);
            let ch = match cell {
                Cell::Wall => '#',
                Cell::Goal => 'G',
                Cell::Free if start_cell == Some(UVec2::new(x as u32, y as u32)) => 'S',
                Cell::Free => '.',
            };
            out.push(ch);
        }
        out.push('\n');
    }
    out
}

/// The grid cell holding the start, if the start lies inside the grid.
fn start_cell(map: &CaveMap) -> Option<UVec2> {
    let p = map.start;
    let inside = p.is_finite() && p.x >= 0.0 && p.y >= 0.0 && p.x < map.width() as f32 && p.y < map.height() as f32;
    inside.then(|| p.floor().as_uvec2())
}

/// Reads a text map file.
pub fn load_text(path: &Path) -> Result<CaveMap, WorldError> {
    let shown = path.display().to_string();
    let text = cavenav_core::read_capped_to_string(path, MAX_MAP_FILE_BYTES)
        .map_err(|source| WorldError::Read { path: shown.clone(), source })?;
    parse_text(&text, &shown)
}

/// Writes `map` as a text map file. Errors if the map is invalid (see `CaveMap::validate`) or its
/// heading is not finite, so that what is saved can be loaded again.
pub fn save_text(map: &CaveMap, path: &Path) -> Result<(), WorldError> {
    let shown = path.display().to_string();
    check_savable(map, &shown)?;
    std::fs::write(path, to_text(map)).map_err(|source| WorldError::Write { path: shown, source })
}

/// Refuses maps that would not load back.
pub(crate) fn check_savable(map: &CaveMap, path: &str) -> Result<(), WorldError> {
    map.validate().map_err(|e| WorldError::file(path, Location::Whole, e.into()))?;
    if !map.start_heading_deg.is_finite() {
        return Err(WorldError::Unrepresentable { path: path.into(), why: "the start heading is not a finite number" });
    }
    Ok(())
}

/// Where the grid is while reading.
#[derive(Clone, Copy, PartialEq)]
enum GridState {
    Before,
    Inside,
    /// A blank line (this one) ended the grid.
    After(usize),
}

/// Metadata read so far.
#[derive(Default)]
struct Meta {
    heading: Option<f32>,
    /// The exact start and the line that gave it.
    start: Option<(Vec2, usize)>,
}

/// Parses a text map; `path` names the source in errors (use `<text>` for a string).
///
/// The format, version 1, one character per cell:
///
/// ```text
/// ; cavenav map v1
/// ; heading = -90
/// ; start = 3.25 1.5
/// #######
/// #..S..#
/// #....G#
/// #######
/// ```
///
/// - Cells: `#` wall, `.` free, `G` goal (at most one), `S` start (a free cell; at most one).
///   Every grid row has the same length. Trailing spaces and tabs are ignored, and so are blank
///   lines before and after the grid (not inside it). `\r\n` line ends and a UTF-8 byte-order
///   mark are accepted.
/// - Lines starting with `;` (after optional spaces) are metadata or comments, anywhere in the
///   file. Recognised metadata (keys are case-insensitive):
///   - `; cavenav map v1`: the format version (written on save; optional on load, and any
///     other version is refused).
///   - `; heading = <degrees>`: the start heading (default -90, screen up).
///   - `; start = <x> <y>`: the exact continuous start, in cells (a comma may separate the two
///     numbers). It overrides the centre of the `S` cell and must lie inside it; with no `S`
///     it alone gives the start. Saving writes it when the start is not a cell centre, or when
///     the start cell is the goal (which is then written `G`).
///
///   Any other `;` line is a comment and is ignored.
///
/// Errors name the file, line and column ([`WorldError::MapFile`]).
pub fn parse_text(text: &str, path: &str) -> Result<CaveMap, WorldError> {
    let err = |location, problem| WorldError::file(path, location, problem);
    let at = |line, column| Location::Text { line, column };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);

    let mut meta = Meta::default();
    let mut cells: Vec<Cell> = Vec::new();
    let mut width = 0usize;
    let mut height = 0usize;
    let mut state = GridState::Before;
    let mut start: Option<(UVec2, Location)> = None;
    let mut goal: Option<(UVec2, Location)> = None;

    for (n, raw) in text.split('\n').enumerate() {
        let line_no = n + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        if let Some(content) = line.trim_start().strip_prefix(';') {
            read_metadata(content, line_no, &mut meta).map_err(|p| err(at(line_no, 1), p))?;
            continue;
        }
        let row = line.trim_end_matches([' ', '\t']);
        if row.is_empty() {
            if state == GridState::Inside {
                state = GridState::After(line_no);
            }
            continue;
        }
        if let GridState::After(blank) = state {
            return Err(err(at(blank, 1), MapFileProblem::BlankLineInGrid));
        }
        state = GridState::Inside;
        let y = height;
        let mut x = 0usize;
        for ch in row.chars() {
            let column = x + 1;
            if height > 0 && x == width {
                let found = row.chars().count();
                return Err(err(at(line_no, column), MapFileProblem::Ragged { expected: width, found }));
            }
            if x == MAX_MAP_SIDE {
                let problem =
                    MapFileProblem::TooLarge { width: row.chars().count(), height: height + 1, max: MAX_MAP_SIDE };
                return Err(err(at(line_no, column), problem));
            }
            let cell = match ch {
                '#' => Cell::Wall,
                '.' => Cell::Free,
                'G' => {
                    if let Some((_, first)) = goal {
                        return Err(err(at(line_no, column), MapFileProblem::TwoGoals { first }));
                    }
                    goal = Some((UVec2::new(x as u32, y as u32), at(line_no, column)));
                    Cell::Goal
                }
                'S' => {
                    if let Some((_, first)) = start {
                        return Err(err(at(line_no, column), MapFileProblem::TwoStarts { first }));
                    }
                    start = Some((UVec2::new(x as u32, y as u32), at(line_no, column)));
                    Cell::Free
                }
                other => return Err(err(at(line_no, column), MapFileProblem::UnknownChar(other))),
            };
            cells.push(cell);
            x += 1;
        }
        if height == 0 {
            width = x;
        } else if x < width {
            return Err(err(at(line_no, x + 1), MapFileProblem::Ragged { expected: width, found: x }));
        }
        height += 1;
        if width > MAX_MAP_SIDE || height > MAX_MAP_SIDE {
            return Err(err(at(line_no, 1), MapFileProblem::TooLarge { width, height, max: MAX_MAP_SIDE }));
        }
    }
    if height == 0 {
        return Err(err(Location::Whole, MapFileProblem::Empty));
    }

    let mut map = CaveMap::filled(width as u32, height as u32, Cell::Wall);
    for (i, cell) in cells.iter().enumerate() {
        map.set((i % width) as u32, (i / width) as u32, *cell);
    }
    map.start_heading_deg = meta.heading.unwrap_or(-90.0);
    map.start = match (start, meta.start) {
        (None, None) => return Err(err(Location::Whole, MapFileProblem::NoStart)),
        (Some((cell, _)), None) => cell.as_vec2() + Vec2::splat(0.5),
        (cell, Some((p, line))) => {
            let bad = |why| err(at(line, 1), MapFileProblem::StartInWall { x: p.x, y: p.y, why });
            let inside = p.x >= 0.0 && p.y >= 0.0 && p.x < width as f32 && p.y < height as f32;
            if !inside {
                return Err(bad("outside the map"));
            }
            if let Some((cell, _)) = cell
                && p.floor().as_uvec2() != cell
            {
                return Err(bad("outside the 'S' cell"));
            }
            if map.at_point(p) == Cell::Wall {
                return Err(bad("inside a wall"));
            }
            p
        }
    };
    map.validate().map_err(|e| err(Location::Whole, e.into()))?;
    Ok(map)
}

/// Reads one `;` line (without the `;`) into `meta`; comments are ignored.
fn read_metadata(content: &str, line_no: usize, meta: &mut Meta) -> Result<(), MapFileProblem> {
    let content = content.trim();
    // `cavenav map v<digits>` is the version line; other text after "cavenav map" is a comment.
    if let Some(version) = content.strip_prefix("cavenav map").map(str::trim) {
        let digits = version.strip_prefix('v').unwrap_or("");
        if !digits.is_empty() && digits.chars().all(|c| c.is_ascii_digit()) {
            return if digits == "1" { Ok(()) } else { Err(MapFileProblem::UnsupportedVersion(version.into())) };
        }
    }
    let Some((key, value)) = content.split_once('=') else { return Ok(()) };
    let (key, value) = (key.trim().to_ascii_lowercase(), value.trim());
    let bad = |why| MapFileProblem::BadMetadata { key: key.clone(), value: value.into(), why };
    let number = |s: &str| s.parse::<f32>().ok().filter(|v| v.is_finite());
    match key.as_str() {
        "heading" => {
            if meta.heading.is_some() {
                return Err(bad("given twice"));
            }
            meta.heading = Some(number(value).ok_or_else(|| bad("want a finite number of degrees"))?);
        }
        "start" => {
            if meta.start.is_some() {
                return Err(bad("given twice"));
            }
            let parts: Vec<&str> = value.split([' ', '\t', ',']).filter(|s| !s.is_empty()).collect();
            let xy = match parts.as_slice() {
                [x, y] => number(x).zip(number(y)),
                _ => None,
            };
            let (x, y) = xy.ok_or_else(|| bad("want two finite numbers `x y`, in cells"))?;
            meta.start = Some((Vec2::new(x, y), line_no));
        }
        _ => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_winding, place_goal};
    use cavenav_core::{MapError, Preset};

    fn problem(text: &str) -> (Location, MapFileProblem) {
        match parse_text(text, "m.txt") {
            Err(WorldError::MapFile { location, problem, .. }) => (location, problem),
            other => panic!("expected a map file error, got {other:?}"),
        }
    }

    #[test]
    fn reads_cells_start_goal_and_heading() {
        let m = parse_text("; cavenav map v1\n; a comment\n; heading = 30\n####\n#S.#\n#.G#\n####\n", "m").unwrap();
        assert_eq!((m.width(), m.height()), (4, 4));
        assert_eq!(m.start, Vec2::new(1.5, 1.5));
        assert_eq!(m.start_heading_deg, 30.0);
        assert_eq!(m.goal(), Some(UVec2::new(2, 2)));
        assert_eq!(m.get(2, 1), Cell::Free);
        assert_eq!(m.get(0, 1), Cell::Wall);
        // Defaults, CRLF, trailing spaces, blank lines around the grid.
        let m = parse_text("\r\n###  \r\n#S#\r\n###\r\n\r\n", "m").unwrap();
        assert_eq!((m.start_heading_deg, m.height()), (-90.0, 3));
    }

    #[test]
    fn the_documented_example_parses() {
        let m = parse_text(
            "; cavenav map v1\n; heading = -90\n; start = 3.25 1.5\n#######\n#..S..#\n#....G#\n#######\n",
            "doc",
        )
        .unwrap();
        assert_eq!((m.start, m.goal()), (Vec2::new(3.25, 1.5), Some(UVec2::new(5, 2))));
    }

    #[test]
    fn round_trip_is_exact() {
        let mut map = generate_winding(&Preset::paper(), 3).unwrap().map;
        place_goal(&mut map, 8, 1.0).unwrap();
        let text = to_text(&map);
        assert!(text.starts_with("; cavenav map v1\n"));
        assert!(!text.contains("; start"), "a centred start needs no start line");
        assert_eq!(parse_text(&text, "m").unwrap(), map);
        // An off-centre start and an odd heading survive too.
        map.start += Vec2::new(0.123_456_7, -0.3);
        map.start_heading_deg = 12.345_678;
        let text = to_text(&map);
        assert!(text.contains("; start = "));
        assert_eq!(parse_text(&text, "m").unwrap(), map);
    }

    #[test]
    fn start_on_the_goal_round_trips() {
        let mut map = parse_text("####\n#S.#\n####\n", "m").unwrap();
        map.set_goal(UVec2::new(1, 1));
        let text = to_text(&map);
        assert!(text.contains("#G.#") && text.contains("; start = 1.5 1.5"), "{text}");
        assert_eq!(parse_text(&text, "m").unwrap(), map);
    }

    #[test]
    fn errors_name_line_and_column() {
        assert_eq!(
            problem("###\n#S?\n###\n"),
            (Location::Text { line: 2, column: 3 }, MapFileProblem::UnknownChar('?'))
        );
        assert_eq!(
            problem("###\n#S#.\n###\n"),
            (Location::Text { line: 2, column: 4 }, MapFileProblem::Ragged { expected: 3, found: 4 })
        );
        assert_eq!(
            problem("####\n#S#\n####\n"),
            (Location::Text { line: 2, column: 4 }, MapFileProblem::Ragged { expected: 4, found: 3 })
        );
        assert_eq!(problem("###\n#.#\n###\n"), (Location::Whole, MapFileProblem::NoStart));
        assert_eq!(
            problem("####\n#SS#\n####\n"),
            (
                Location::Text { line: 2, column: 3 },
                MapFileProblem::TwoStarts { first: Location::Text { line: 2, column: 2 } }
            )
        );
        assert_eq!(
            problem("####\n#SG#\n#G.#\n####\n"),
            (
                Location::Text { line: 3, column: 2 },
                MapFileProblem::TwoGoals { first: Location::Text { line: 2, column: 3 } }
            )
        );
        assert_eq!(problem(""), (Location::Whole, MapFileProblem::Empty));
        assert_eq!(problem("; only comments\n\n"), (Location::Whole, MapFileProblem::Empty));
        assert_eq!(problem("###\n\n#S#\n"), (Location::Text { line: 2, column: 1 }, MapFileProblem::BlankLineInGrid));
        assert!(matches!(problem("; cavenav map v2\n#S#\n").1, MapFileProblem::UnsupportedVersion(v) if v == "v2"));
        assert!(parse_text("; cavenav map drawn by hand\n#S#\n", "m").is_ok(), "a comment, not a version");
    }

    #[test]
    fn bad_starts_and_metadata_are_refused() {
        let (loc, p) = problem("; start = 0.5 0.5\n###\n#S#\n###\n");
        assert_eq!(loc, Location::Text { line: 1, column: 1 });
        assert!(matches!(p, MapFileProblem::StartInWall { why: "outside the 'S' cell", .. }), "{p:?}");
        let (_, p) = problem("; start = 0.5 0.5\n###\n#.#\n###\n");
        assert!(matches!(p, MapFileProblem::StartInWall { why: "inside a wall", .. }), "{p:?}");
        let (_, p) = problem("; start = 9 1\n###\n#.#\n###\n");
        assert!(matches!(p, MapFileProblem::StartInWall { why: "outside the map", .. }), "{p:?}");
        let (loc, p) = problem("###\n#S#\n; heading = up\n");
        assert_eq!(loc, Location::Text { line: 3, column: 1 });
        assert!(matches!(p, MapFileProblem::BadMetadata { ref key, .. } if key == "heading"), "{p:?}");
        assert!(matches!(problem("; start = 1\n#S#\n").1, MapFileProblem::BadMetadata { .. }));
        assert!(matches!(problem("; heading = 1\n; HEADING = 2\n#S#\n").1, MapFileProblem::BadMetadata { .. }));
        // A goal but no free cell: the start metadata sits on the goal.
        assert_eq!(problem("; start = 1.5 0.5\n#G#\n").1, MapFileProblem::Invalid(MapError::NoFreeCell));
    }

    #[test]
    fn error_messages_read_well() {
        let err = parse_text("###\n#S?\n", "maps/a.txt").unwrap_err().to_string();
        assert!(err.starts_with("maps/a.txt:2:3: unknown character '?'"), "{err}");
        let err = parse_text("#SS#\n", "a.txt").unwrap_err().to_string();
        assert!(err.contains("the first is at line 1, column 2"), "{err}");
    }

    #[test]
    fn files_load_and_save() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.txt");
        let map = generate_winding(&Preset::paper(), 1).unwrap().map;
        save_text(&map, &path).unwrap();
        assert_eq!(load_text(&path).unwrap(), map);
        let missing = load_text(&dir.path().join("none.txt")).unwrap_err().to_string();
        assert!(missing.contains("none.txt"), "{missing}");
        let mut bad = map.clone();
        bad.start_heading_deg = f32::NAN;
        assert!(matches!(save_text(&bad, &path), Err(WorldError::Unrepresentable { .. })));
    }
}
