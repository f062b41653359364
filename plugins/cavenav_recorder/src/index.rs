//! The episode index, `meta/episodes.jsonl`: its lines checked and put in episode order, and
//! the checksums its lines carry for their chunks.
//!
//! The lines of an index may come in any order and leave gaps in the numbering: a writer
//! appends each episode's line as soon as the episode is on disk, which with several
//! environments is not episode order, and a crash leaves the numbers of the episodes that were
//! running unused. [`Index::entries`] are in episode order whatever the file's order; a writer
//! that finishes rewrites the file in that order.

use std::path::Path;

use crate::info::chunk_name;
use crate::{DatasetError, EpisodeRecord};

/// Largest `meta/episodes.jsonl` read (about two million episodes).
pub(crate) const MAX_INDEX_BYTES: u64 = 512 << 20;
/// Largest `meta/info.json` read.
pub(crate) const MAX_INFO_BYTES: u64 = 16 << 20;
/// Longest episode an index line may give, in frames.
pub(crate) const MAX_EPISODE_FRAMES: u64 = u32::MAX as u64;
/// Prefix of a checksum: a CRC-32 (IEEE, as zlib's `crc32`) in 8 lowercase hex digits follows.
const CHECKSUM_PREFIX: &str = "crc32:";

/// One line of the index: the record and the line's text (without its newline).
#[derive(Debug)]
pub(crate) struct Entry<'a> {
    pub(crate) record: EpisodeRecord,
    pub(crate) line: &'a str,
}

/// The complete lines of an index, checked.
#[derive(Debug)]
pub(crate) struct Index<'a> {
    /// In episode order.
    pub(crate) entries: Vec<Entry<'a>>,
    /// Whether the file lists them in that order already.
    pub(crate) in_order: bool,
}

impl<'a> Index<'a> {
    /// Parses complete index lines (each ends in `\n`; the caller drops a last line cut short):
    /// each must be an [`EpisodeRecord`] naming its own chunk, of 1 to [`MAX_EPISODE_FRAMES`]
    /// frames, with a well-formed checksum if any, and no episode index may appear twice.
    /// Errors name the file and the line.
    pub(crate) fn parse(text: &'a str, path: &Path) -> Result<Self, DatasetError> {
        let mut numbered = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let bad = |message: String| DatasetError::BadIndexLine { path: path.to_path_buf(), line: i + 1, message };
            let record: EpisodeRecord = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
            if record.episode_index >= i64::MAX as u64 {
                return Err(bad(format!("episode_index {} is too large", record.episode_index)));
            }
            if record.chunk != chunk_name(record.episode_index) {
                return Err(bad(format!(
                    "chunk {:?} where {:?} was expected",
                    record.chunk,
                    chunk_name(record.episode_index)
                )));
            }
            if !(1..=MAX_EPISODE_FRAMES).contains(&record.length) {
                return Err(bad(format!("an episode of length {}", record.length)));
            }
            if let Some(sum) = &record.checksum
                && !is_checksum(sum)
            {
                return Err(bad(format!("checksum {sum:?} is not `{CHECKSUM_PREFIX}` and 8 hex digits")));
            }
            numbered.push((i + 1, Entry { record, line }));
        }
        let in_order = numbered.windows(2).all(|w| w[0].1.record.episode_index < w[1].1.record.episode_index);
        numbered.sort_by_key(|(n, e)| (e.record.episode_index, *n));
        if let Some(pair) = numbered.windows(2).find(|w| w[0].1.record.episode_index == w[1].1.record.episode_index) {
            return Err(DatasetError::BadIndexLine {
                path: path.to_path_buf(),
                line: pair[1].0,
                message: format!("episode_index {} is already on line {}", pair[1].1.record.episode_index, pair[0].0),
            });
        }
        Ok(Self { entries: numbered.into_iter().map(|(_, e)| e).collect(), in_order })
    }

    /// The index's text in episode order, each line ending in `\n`.
    pub(crate) fn sorted_text(&self) -> String {
        self.entries.iter().flat_map(|e| [e.line, "\n"]).collect()
    }

    /// The episode index after the highest one listed (0 for an empty index).
    pub(crate) fn next_index(&self) -> u64 {
        self.entries.last().map_or(0, |e| e.record.episode_index + 1)
    }
}

/// The checksum of a chunk's bytes, as an index line holds it.
pub(crate) fn checksum(bytes: &[u8]) -> String {
    format!("{CHECKSUM_PREFIX}{:08x}", crc32fast::hash(bytes))
}

fn is_checksum(text: &str) -> bool {
    text.strip_prefix(CHECKSUM_PREFIX)
        .is_some_and(|hex| hex.len() == 8 && hex.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::Outcome;

    fn line(index: u64) -> String {
        let record = EpisodeRecord {
            episode_index: index,
            plan_index: index,
            seed: 1,
            length: 2,
            outcome: Outcome::Goal,
            driver: "expert".into(),
            suite: None,
            chunk: chunk_name(index),
            checksum: Some(checksum(b"chunk")),
        };
        serde_json::to_string(&record).unwrap() + "\n"
    }

    #[test]
    fn lines_in_any_order_with_gaps_read_in_episode_order() {
        let text = [line(4), line(0), line(2)].concat();
        let index = Index::parse(&text, Path::new("i.jsonl")).unwrap();
        let order: Vec<u64> = index.entries.iter().map(|e| e.record.episode_index).collect();
        assert_eq!((order, index.in_order, index.next_index()), (vec![0, 2, 4], false, 5));
        assert_eq!(index.sorted_text(), [line(0), line(2), line(4)].concat());
        assert!(Index::parse(&[line(0), line(2)].concat(), Path::new("i")).unwrap().in_order);
        assert_eq!(Index::parse("", Path::new("i")).unwrap().next_index(), 0);
    }

    #[test]
    fn duplicates_and_bad_checksums_are_named() {
        let err = Index::parse(&[line(1), line(0), line(1)].concat(), Path::new("i.jsonl")).unwrap_err();
        assert!(matches!(err, DatasetError::BadIndexLine { line: 3, .. }), "{err}");
        assert!(err.to_string().contains("already on line 1"), "{err}");
        let text = line(0).replace("crc32:", "md5:");
        let err = Index::parse(&text, Path::new("i.jsonl")).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("checksum"), "{err}");
        let text = line(0).replace("\"episode_index\":0", &format!("\"episode_index\":{}", u64::MAX));
        assert!(Index::parse(&text, Path::new("i")).unwrap_err().to_string().contains("too large"));
    }
}
