//! Errors of map generation, map files and goal placement.

use std::fmt;

use cavenav_core::MapError;

/// Where in a map file a problem is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// The file as a whole (no single place is at fault).
    Whole,
    /// A text map: 1-based line and column (columns count characters).
    Text {
        /// Line number, from 1.
        line: usize,
        /// Column number, from 1.
        column: usize,
    },
    /// A PNG map: the pixel (= cell) at column `x`, row `y`, from 0.
    Pixel {
        /// Column, from 0.
        x: u32,
        /// Row, from 0.
        y: u32,
    },
}

impl Location {
    /// The location in words: `line 3, column 7`, `pixel (4, 9)` or `the whole file`.
    pub fn describe(&self) -> String {
        match self {
            Location::Whole => "the whole file".into(),
            Location::Text { line, column } => format!("line {line}, column {column}"),
            Location::Pixel { x, y } => format!("pixel ({x}, {y})"),
        }
    }
}

/// Formats as a suffix of the file name: `:line:column`, ` pixel (x, y)`, or nothing.
impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Whole => Ok(()),
            Location::Text { line, column } => write!(f, ":{line}:{column}"),
            Location::Pixel { x, y } => write!(f, " pixel ({x}, {y})"),
        }
    }
}

/// What is wrong with the contents of a map file.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MapFileProblem {
    /// The file holds no grid row at all.
    #[error("the file holds no map rows")]
    Empty,
    /// A character that is not one of `#`, `.`, `G`, `S`.
    #[error("unknown character {0:?} (a cell is one of '#' wall, '.' free, 'G' goal, 'S' start)")]
    UnknownChar(char),
    /// A grid row whose length differs from the first row's.
    #[error("row has {found} cells but the first row has {expected}")]
    Ragged {
        /// Cells in the first row.
        expected: usize,
        /// Cells in this row.
        found: usize,
    },
    /// A blank line between grid rows.
    #[error("blank line inside the grid")]
    BlankLineInGrid,
    /// The map is larger than [`crate::MAX_MAP_SIDE`] in some direction.
    #[error("the map is {width} x {height} cells; at most {max} per side are allowed")]
    TooLarge {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// The limit per side.
        max: usize,
    },
    /// Neither an `S` cell nor a `; start` line.
    #[error("no start: mark a cell 'S' (text) or green (PNG)")]
    NoStart,
    /// A second start cell.
    #[error("a second start; the first is at {}", .first.describe())]
    TwoStarts {
        /// Where the first start is.
        first: Location,
    },
    /// A second goal cell.
    #[error("a second goal; the first is at {}", .first.describe())]
    TwoGoals {
        /// Where the first goal is.
        first: Location,
    },
    /// The exact start given by metadata is inside a wall or outside the map.
    #[error("the start ({x}, {y}) is {why}")]
    StartInWall {
        /// Start x in cells.
        x: f32,
        /// Start y in cells.
        y: f32,
        /// Inside a wall, outside the map, or away from the `S` cell.
        why: &'static str,
    },
    /// A metadata line (`; heading = ...`, `; start = ...`) that cannot be read.
    #[error("bad metadata `{key}` = `{value}`: {why}")]
    BadMetadata {
        /// The key.
        key: String,
        /// The value as written.
        value: String,
        /// What a valid value looks like.
        why: &'static str,
    },
    /// A `; cavenav map vN` header with a version this build does not read.
    #[error("unsupported map format version `{0}` (this build reads v1)")]
    UnsupportedVersion(String),
    /// A PNG pixel whose colour is not near any colour of the palette.
    #[error(
        "colour ({}, {}, {}) is not in the palette (wall dark grey 64,64,64 or black, free white, \
         goal red 255,0,0, start green 0,200,0)",
        .0[0], .0[1], .0[2]
    )]
    UnknownColour([u8; 3]),
    /// The body at the start touches a wall: every episode would crash at its first step.
    #[error(
        "the body (radius {radius} cells) at the start ({x}, {y}) touches the wall cell ({}, {}): \
         every episode would crash at once; move the start away from walls",
        .cell[0], .cell[1]
    )]
    StartTouchesWall {
        /// Start x in cells.
        x: f32,
        /// Start y in cells.
        y: f32,
        /// The body radius.
        radius: f32,
        /// The nearest wall cell touched (outside the grid for the rock around it).
        cell: [i32; 2],
    },
    /// No cell centre of the map has room for the body.
    #[error("a body of radius {radius} cells fits at no cell centre of the map")]
    NoRoomForBody {
        /// The body radius.
        radius: f32,
    },
    /// The body fits at the start, but at no cell centre within one cell of it, where the
    /// reachability check starts.
    #[error(
        "the body (radius {radius} cells) fits at the start ({x}, {y}) but at no cell centre within \
         one cell of it, so nothing is known to be reachable from it; put the start in a roomier place"
    )]
    StartBoxedIn {
        /// Start x in cells.
        x: f32,
        /// Start y in cells.
        y: f32,
        /// The body radius.
        radius: f32,
    },
    /// The map has no goal, and every cell the body can reach touches it at the start: a
    /// drawn goal would end every episode at its first step.
    #[error(
        "the map has no goal (G), and the body (radius {radius} cells) touches every cell it can reach \
         from where it starts: a goal drawn there would end each episode at once; give it more room, or mark a goal"
    )]
    NoRoomForGoal {
        /// The body radius.
        radius: f32,
    },
    /// The body cannot touch the map's goal cell from the start: every episode would time out.
    #[error(
        "the goal cell ({}, {}) cannot be reached by a body of radius {radius} cells from the start: \
         every episode would time out",
        .cell[0], .cell[1]
    )]
    GoalUnreachable {
        /// The goal cell.
        cell: [u32; 2],
        /// The body radius.
        radius: f32,
    },
    /// The goal lies farther, in a straight line, than the step limit can drive.
    #[error(
        "the goal cell ({}, {}) is {distance} cells from the start in a straight line, more than \
         {limit} steps (episode.max_steps) can drive: every episode would time out",
        .cell[0], .cell[1]
    )]
    GoalTooFar {
        /// The goal cell.
        cell: [u32; 2],
        /// The distance the body's centre must cover, in cells.
        distance: f32,
        /// The step limit.
        limit: u32,
    },
    /// The map can hold no episode (no free cell, start outside the grid, ...).
    #[error(transparent)]
    Invalid(#[from] MapError),
}

/// Everything that can go wrong in this crate. Each variant names what is at fault.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// A map file could not be read.
    #[error("cannot read map {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A map file could not be written.
    #[error("cannot write map {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A map file's contents are wrong.
    #[error("{path}{location}: {problem}")]
    MapFile {
        /// The file (or `<text>` for a string).
        path: String,
        /// Where in the file.
        location: Location,
        /// What is wrong.
        problem: MapFileProblem,
    },
    /// A PNG could not be decoded or encoded.
    #[error("PNG map {path}: {source}")]
    Image {
        /// The file.
        path: String,
        /// The decoder's or encoder's message.
        source: image::ImageError,
    },
    /// The map cannot be written in this format.
    #[error("cannot save map {path}: {why}")]
    Unrepresentable {
        /// The file.
        path: String,
        /// Why, and what to do instead.
        why: &'static str,
    },
    /// A map path whose extension names no known format.
    #[error("map {path}: unknown file extension {extension:?} (use .txt or .map for text, .png for PNG)")]
    UnknownExtension {
        /// The file.
        path: String,
        /// The extension found (empty if none).
        extension: String,
    },
    /// A generator name that does not exist.
    #[error("unknown map generator `{name}` (valid: {valid})")]
    UnknownGenerator {
        /// The name given.
        name: String,
        /// The valid names, comma-separated.
        valid: &'static str,
    },
    /// A generator found no usable map within its attempts (the settings make it impossible).
    #[error("the {generator} generator found no usable map for seed {seed} in {attempts} attempts: {why}")]
    GenerationFailed {
        /// Which generator.
        generator: &'static str,
        /// The map seed.
        seed: u64,
        /// Attempts made.
        attempts: u64,
        /// Why the last attempt was rejected.
        why: String,
    },
    /// The agent's body cannot stand at or near the start.
    #[error(
        "a body of radius {radius} cells does not fit at the start ({x}, {y}) or at any cell centre \
         within one cell of it"
    )]
    StartTooTight {
        /// Start x in cells.
        x: f32,
        /// Start y in cells.
        y: f32,
        /// The body radius.
        radius: f32,
    },
    /// A body radius that is not a positive finite number.
    #[error(
        "the body radius {0} is not usable: it must be a positive, finite number of cells (below 8 for check_map)"
    )]
    BadRadius(f32),
    /// No free cell can be touched by the body from the start (other than those it touches
    /// at the start), so no goal can be placed.
    #[error(
        "no free cell is reachable by a body of radius {radius} from the start, beyond the cells it touches there"
    )]
    NoReachableCell {
        /// The body radius.
        radius: f32,
    },
}

impl WorldError {
    /// A [`WorldError::MapFile`] at `location` of `path`.
    pub(crate) fn file(path: &str, location: Location, problem: MapFileProblem) -> Self {
        WorldError::MapFile { path: path.to_owned(), location, problem }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_travel_between_threads_and_into_anyhow() {
        fn is_send_sync<T: Send + Sync + std::error::Error + 'static>() {}
        is_send_sync::<WorldError>();
    }

    #[test]
    fn locations_read_well() {
        let err = WorldError::file("a.txt", Location::Whole, MapFileProblem::NoStart).to_string();
        assert!(err.starts_with("a.txt: no start"), "{err}");
        let first = Location::Pixel { x: 1, y: 2 };
        let err = WorldError::file("b.png", Location::Pixel { x: 3, y: 2 }, MapFileProblem::TwoGoals { first });
        assert_eq!(err.to_string(), "b.png pixel (3, 2): a second goal; the first is at pixel (1, 2)");
    }
}
