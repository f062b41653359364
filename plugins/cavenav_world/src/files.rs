//! Map files of either format, chosen by extension.

use std::path::Path;

use cavenav_core::CaveMap;

use crate::{load_png, load_text, save_png, save_text, WorldError};

/// The on-disk formats of a map.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapFormat {
    /// The plain-text grid (`.txt`, `.map`): see [`crate::parse_text`].
    Text,
    /// One pixel per cell (`.png`): see [`crate::from_image`].
    Png,
}

impl MapFormat {
    /// The format a path's extension names (case-insensitive).
    ///
    /// Errors: [`WorldError::UnknownExtension`] for any other extension, or none.
    pub fn from_path(path: &Path) -> Result<Self, WorldError> {
        let extension = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        match extension.as_str() {
            "txt" | "map" => Ok(MapFormat::Text),
            "png" => Ok(MapFormat::Png),
            _ => Err(WorldError::UnknownExtension { path: path.display().to_string(), extension }),
        }
    }
}

/// Reads a map file, text or PNG by its extension.
pub fn load_map(path: &Path) -> Result<CaveMap, WorldError> {
    match MapFormat::from_path(path)? {
        MapFormat::Text => load_text(path),
        MapFormat::Png => load_png(path),
    }
}

/// Writes a map file, text or PNG by its extension.
pub fn save_map(map: &CaveMap, path: &Path) -> Result<(), WorldError> {
    match MapFormat::from_path(path)? {
        MapFormat::Text => save_text(map, path),
        MapFormat::Png => save_png(map, path),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate_winding;
    use cavenav_core::Preset;

    #[test]
    fn extension_picks_the_format() {
        let dir = tempfile::tempdir().unwrap();
        let map = generate_winding(&Preset::paper(), 0).unwrap().map;
        for name in ["a.txt", "b.MAP", "c.png"] {
            let path = dir.path().join(name);
            save_map(&map, &path).unwrap();
            assert_eq!(load_map(&path).unwrap(), map, "{name}");
        }
        let text = std::fs::read_to_string(dir.path().join("b.MAP")).unwrap();
        assert!(text.starts_with("; cavenav map v1"));
        let png = std::fs::read(dir.path().join("c.png")).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let err = save_map(&map, &dir.path().join("d.bmp")).unwrap_err();
        assert!(matches!(&err, WorldError::UnknownExtension { extension, .. } if extension == "bmp"), "{err}");
        assert!(err.to_string().contains(".png"), "the message says what works: {err}");
        assert!(matches!(load_map(Path::new("noext")), Err(WorldError::UnknownExtension { .. })));
    }
}
