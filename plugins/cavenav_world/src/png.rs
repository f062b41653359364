//! PNG maps: one pixel per cell, in a fixed palette.
//!
//! | cell  | exported colour        | accepted on import (nearest colour, within 100 RGB units) |
//! |-------|------------------------|-----------------------------------------------------------|
//! | wall  | dark grey (64, 64, 64) | dark grey or black (0, 0, 0)                              |
//! | free  | white (255, 255, 255)  | white                                                     |
//! | goal  | red (255, 0, 0)        | red                                                       |
//! | start | green (0, 200, 0)      | green: a free cell, the start at its centre               |
//!
//! A pixel farther than 100 (Euclidean distance in RGB) from every accepted colour is an error
//! that names the pixel. Alpha is ignored. A PNG keeps the grid, the goal and the start cell
//! only: on import the start is the centre of the green cell and the heading is -90 degrees. Use
//! the text format for an exact start or another heading.

use std::io::Cursor;
use std::path::Path;

use cavenav_core::{CaveMap, Cell};
use glam::{UVec2, Vec2};
use image::{ImageFormat, ImageReader, Limits, Rgb, RgbImage};

use crate::text::{check_savable, MAX_MAP_FILE_BYTES, MAX_MAP_SIDE};
use crate::{Location, MapFileProblem, WorldError};

/// Colour of wall cells.
pub const WALL_RGB: [u8; 3] = [64, 64, 64];
/// Colour of free cells.
pub const FREE_RGB: [u8; 3] = [255, 255, 255];
/// Colour of the goal cell.
pub const GOAL_RGB: [u8; 3] = [255, 0, 0];
/// Colour of the start cell.
pub const START_RGB: [u8; 3] = [0, 200, 0];

/// Largest RGB distance from a palette colour that import still accepts.
const MAX_COLOUR_DISTANCE: u32 = 100;

/// What a pixel stands for.
#[derive(Clone, Copy, PartialEq)]
enum Ink {
    Wall,
    Free,
    Goal,
    Start,
}

const PALETTE: [([u8; 3], Ink); 5] = [
    (WALL_RGB, Ink::Wall),
    ([0, 0, 0], Ink::Wall),
    (FREE_RGB, Ink::Free),
    (GOAL_RGB, Ink::Goal),
    (START_RGB, Ink::Start),
];

fn classify(rgb: [u8; 3]) -> Option<Ink> {
    let distance2 = |c: [u8; 3]| -> u32 { (0..3).map(|i| (i32::from(rgb[i]) - i32::from(c[i])).pow(2) as u32).sum() };
    let (colour, ink) = PALETTE.iter().min_by_key(|(c, _)| distance2(*c))?;
    (distance2(*colour) <= MAX_COLOUR_DISTANCE.pow(2)).then_some(*ink)
}

/// The map as an image, one pixel per cell. The start cell is painted green unless it is the
/// goal cell (then it stays red).
pub fn to_image(map: &CaveMap) -> RgbImage {
    let start = map.start.floor();
    RgbImage::from_fn(map.width(), map.height(), |x, y| {
        let rgb = match map.get(x as i32, y as i32) {
            Cell::Wall => WALL_RGB,
            Cell::Goal => GOAL_RGB,
            Cell::Free if Vec2::new(x as f32, y as f32) == start => START_RGB,
            Cell::Free => FREE_RGB,
        };
        Rgb(rgb)
    })
}

/// Reads a map from an image in the palette; `path` names the source in errors.
pub fn from_image(image: &RgbImage, path: &str) -> Result<CaveMap, WorldError> {
    let err = |location, problem| WorldError::file(path, location, problem);
    let (w, h) = image.dimensions();
    if w == 0 || h == 0 {
        return Err(err(Location::Whole, MapFileProblem::Empty));
    }
    if w as usize > MAX_MAP_SIDE || h as usize > MAX_MAP_SIDE {
        let problem = MapFileProblem::TooLarge { width: w as usize, height: h as usize, max: MAX_MAP_SIDE };
        return Err(err(Location::Whole, problem));
    }
    let mut map = CaveMap::filled(w, h, Cell::Wall);
    let mut start: Option<UVec2> = None;
    let mut goal: Option<UVec2> = None;
    for (x, y, pixel) in image.enumerate_pixels() {
        let here = Location::Pixel { x, y };
        let first = |c: UVec2| Location::Pixel { x: c.x, y: c.y };
        let cell = match classify(pixel.0).ok_or_else(|| err(here, MapFileProblem::UnknownColour(pixel.0)))? {
            Ink::Wall => Cell::Wall,
            Ink::Free => Cell::Free,
            Ink::Goal => {
                if let Some(g) = goal {
                    return Err(err(here, MapFileProblem::TwoGoals { first: first(g) }));
                }
                goal = Some(UVec2::new(x, y));
                Cell::Goal
            }
            Ink::Start => {
                if let Some(s) = start {
                    return Err(err(here, MapFileProblem::TwoStarts { first: first(s) }));
                }
                start = Some(UVec2::new(x, y));
                Cell::Free
            }
        };
        map.set(x, y, cell);
    }
    let start = start.ok_or_else(|| err(Location::Whole, MapFileProblem::NoStart))?;
    map.start = start.as_vec2() + Vec2::splat(0.5);
    map.start_heading_deg = -90.0;
    map.validate().map_err(|e| err(Location::Whole, e.into()))?;
    Ok(map)
}

/// Reads a PNG map file. The image's size is read from its header and checked against
/// [`MAX_MAP_SIDE`] before any pixel is decoded.
pub fn load_png(path: &Path) -> Result<CaveMap, WorldError> {
    let shown = path.display().to_string();
    let bytes = cavenav_core::read_capped(path, MAX_MAP_FILE_BYTES)
        .map_err(|source| WorldError::Read { path: shown.clone(), source })?;
    let image_error = |source| WorldError::Image { path: shown.clone(), source };
    let reader = || ImageReader::with_format(Cursor::new(&bytes), ImageFormat::Png);
    let (w, h) = reader().into_dimensions().map_err(image_error)?;
    if w as usize > MAX_MAP_SIDE || h as usize > MAX_MAP_SIDE {
        let problem = MapFileProblem::TooLarge { width: w as usize, height: h as usize, max: MAX_MAP_SIDE };
        return Err(WorldError::file(&shown, Location::Whole, problem));
    }
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_MAP_SIDE as u32);
    limits.max_image_height = Some(MAX_MAP_SIDE as u32);
    let mut reader = reader();
    reader.limits(limits);
    let image = reader.decode().map_err(image_error)?;
    from_image(&image.to_rgb8(), &shown)
}

/// Writes `map` as a PNG map file. Errors if the map is invalid, or if its start lies in the
/// goal cell (one colour per cell cannot say both: save as text instead).
pub fn save_png(map: &CaveMap, path: &Path) -> Result<(), WorldError> {
    let shown = path.display().to_string();
    check_savable(map, &shown)?;
    if map.at_point(map.start) == Cell::Goal {
        return Err(WorldError::Unrepresentable {
            path: shown,
            why: "the start lies in the goal cell, which a PNG cannot show; save as .txt",
        });
    }
    let mut bytes = Cursor::new(Vec::new());
    to_image(map)
        .write_to(&mut bytes, ImageFormat::Png)
        .map_err(|source| WorldError::Image { path: shown.clone(), source })?;
    std::fs::write(path, bytes.into_inner()).map_err(|source| WorldError::Write { path: shown, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_winding, place_goal};
    use cavenav_core::Preset;

    fn problem(image: &RgbImage) -> (Location, MapFileProblem) {
        match from_image(image, "m.png") {
            Err(WorldError::MapFile { location, problem, .. }) => (location, problem),
            other => panic!("expected a map file error, got {other:?}"),
        }
    }

    #[test]
    fn image_round_trip_keeps_cells_goal_and_start() {
        let mut map = generate_winding(&Preset::paper(), 2).unwrap().map;
        place_goal(&mut map, 5, 1.0).unwrap();
        if map.at_point(map.start) == Cell::Goal {
            place_goal(&mut map, 6, 1.0).unwrap();
        }
        let image = to_image(&map);
        assert_eq!(image.get_pixel(0, 0).0, WALL_RGB);
        let back = from_image(&image, "m").unwrap();
        assert_eq!(back, map);
    }

    #[test]
    fn nearby_colours_are_accepted_and_others_named() {
        let mut image = RgbImage::from_pixel(3, 1, Rgb([0, 0, 0]));
        image.put_pixel(1, 0, Rgb([0, 255, 30])); // a brighter green: still the start
        image.put_pixel(2, 0, Rgb([240, 240, 230])); // off-white: free
        let map = from_image(&image, "m").unwrap();
        assert_eq!((map.get(0, 0), map.get(2, 0)), (Cell::Wall, Cell::Free));
        assert_eq!(map.start, Vec2::new(1.5, 0.5));
        image.put_pixel(2, 0, Rgb([0, 0, 255]));
        assert_eq!(problem(&image), (Location::Pixel { x: 2, y: 0 }, MapFileProblem::UnknownColour([0, 0, 255])));
        let msg = from_image(&image, "a.png").unwrap_err().to_string();
        assert!(msg.starts_with("a.png pixel (2, 0): colour (0, 0, 255) is not in the palette"), "{msg}");
    }

    #[test]
    fn structural_errors() {
        let mut image = RgbImage::from_pixel(4, 1, Rgb(FREE_RGB));
        assert_eq!(problem(&image), (Location::Whole, MapFileProblem::NoStart));
        image.put_pixel(0, 0, Rgb(START_RGB));
        image.put_pixel(3, 0, Rgb(START_RGB));
        assert_eq!(
            problem(&image),
            (Location::Pixel { x: 3, y: 0 }, MapFileProblem::TwoStarts { first: Location::Pixel { x: 0, y: 0 } })
        );
        image.put_pixel(3, 0, Rgb(GOAL_RGB));
        image.put_pixel(2, 0, Rgb(GOAL_RGB));
        assert!(matches!(problem(&image).1, MapFileProblem::TwoGoals { .. }));
    }

    #[test]
    fn files_load_and_save() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.png");
        let mut map = generate_winding(&Preset::paper(), 9).unwrap().map;
        save_png(&map, &path).unwrap();
        assert_eq!(load_png(&path).unwrap(), map);
        std::fs::write(&path, b"not a png").unwrap();
        assert!(matches!(load_png(&path), Err(WorldError::Image { .. })));
        let start = map.start.floor().as_uvec2();
        map.set_goal(start);
        assert!(matches!(save_png(&map, &path), Err(WorldError::Unrepresentable { .. })));
    }
}
