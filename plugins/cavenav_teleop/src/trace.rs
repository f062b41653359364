//! Input traces: the timed events of a session, so that it can be replayed exactly.
//!
//! A trace is JSON lines. The first line is the header: the format name, its version and the
//! session's settings; every other line is one event and the session tick it was applied at:
//!
//! ```text
//! {"format":"cavenav-teleop-trace","version":1,"session":{"preset":"paper","suite":"random","seed":1000,...}}
//! {"tick":0,"event":{"type":"pad_connected","pad":0,"name":"Xbox Controller"}}
//! {"tick":12,"event":{"type":"key","key":"r","pressed":true}}
//! {"tick":40,"event":{"type":"pad_axis","pad":0,"axis":"left_stick_y","value":0.93}}
//! {"tick":913,"event":{"type":"training_done","round":1}}
//! ```
//!
//! Ticks are session ticks: one per simulation period (1 / `episode.tick_hz`), counted whether
//! or not the world stepped, so an idle person's pauses replay as they were. Ticks never
//! decrease. The writer flushes every line, so a session that crashes leaves its trace (which
//! then ends without the session's quit: [`Trace::load`] refuses it as cut short).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::trace_check::{check_session, TraceRules};
use crate::SessionEvent;

/// Largest trace file read, in bytes (a line is a few dozen bytes: millions of events).
pub const MAX_TRACE_BYTES: u64 = 256 << 20;
/// Longest line of a trace, in bytes.
pub const MAX_TRACE_LINE: usize = 64 << 10;

/// The `format` of a trace header.
pub const TRACE_FORMAT: &str = "cavenav-teleop-trace";
/// The version this build writes and reads.
pub const TRACE_VERSION: u32 = 1;

/// The settings a session ran with: what a replay needs to rebuild the same world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceSession {
    /// The preset, by built-in name or path, as given.
    pub preset: String,
    /// The suite name or map path, as given.
    pub suite: String,
    /// Master seed of the episodes.
    pub seed: u64,
    /// Episode limit of the session, if any.
    pub episodes: Option<u64>,
    /// The initial network file, if one was given.
    pub model: Option<String>,
    /// Seed of the initial weights and the training shuffles.
    pub train_seed: u64,
    /// Learning rate of the training presses.
    pub learning_rate: f32,
    /// The map memory was added (`--memory`): recorded, and drawn on the top-down view.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub memory: bool,
}

/// The first line of a trace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceHeader {
    /// Always [`TRACE_FORMAT`].
    pub format: String,
    /// [`TRACE_VERSION`] when written by this build.
    pub version: u32,
    /// The session's settings.
    pub session: TraceSession,
}

/// One event of a trace.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceRecord {
    /// The session tick the event was applied at.
    pub tick: u64,
    /// The event.
    pub event: SessionEvent,
}

/// A trace could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The file could not be opened, read or written.
    #[error("trace {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("trace {}: the file is empty (no header line)", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A line is not what it should be.
    #[error("trace {}, line {line}: {message}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The header names another format or version.
    #[error(
        "trace {}, line 1: {found}; this build reads `{TRACE_FORMAT}` version {TRACE_VERSION}",
        path.display()
    )]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The format and version found.
        found: String,
    },
}

/// A whole trace, read back.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// The header.
    pub header: TraceHeader,
    /// The events, in file order (ticks never decrease).
    pub records: Vec<TraceRecord>,
}

impl Trace {
    /// Reads and checks a trace file: at most [`MAX_TRACE_BYTES`], lines of at most
    /// [`MAX_TRACE_LINE`], a header this build reads whose `episodes` is at most
    /// [`crate::MAX_SESSION_EPISODES`], and events a session could have written: ticks that
    /// never decrease and stay at most [`crate::MAX_TRACE_TICK`], training rounds in order, and
    /// exactly one end, the session quitting, as the last tick (a trace cut short is refused).
    /// Every error names the file and the line.
    pub fn load(path: &Path) -> Result<Self, TraceError> {
        let io = |source| TraceError::Io { path: path.to_path_buf(), source };
        let text = cavenav_core::read_capped_to_string(path, MAX_TRACE_BYTES).map_err(io)?;
        let malformed =
            |line: usize, message: String| TraceError::Malformed { path: path.to_path_buf(), line, message };
        let mut header = None;
        let mut records: Vec<TraceRecord> = Vec::new();
        let mut rules = TraceRules::default();
        let mut last_line = 0;
        for (i, line) in text.lines().enumerate() {
            let n = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            if line.len() > MAX_TRACE_LINE {
                return Err(malformed(n, format!("the line is {} bytes long; at most {MAX_TRACE_LINE}", line.len())));
            }
            last_line = n;
            let Some(header) = &header else {
                let parsed = parse_header(line, path, n)?;
                check_session(&parsed.session).map_err(|m| malformed(n, format!("bad header: {m}")))?;
                header = Some(parsed);
                continue;
            };
            let _: &TraceHeader = header;
            let record: TraceRecord =
                serde_json::from_str(line).map_err(|e| malformed(n, format!("not a trace event: {e}")))?;
            rules.event(&record).map_err(|m| malformed(n, m))?;
            records.push(record);
        }
        let header = header.ok_or_else(|| TraceError::Empty { path: path.to_path_buf() })?;
        rules.finish().map_err(|m| malformed(last_line, m))?;
        Ok(Self { header, records })
    }

    /// The tick of the last event (0 for a trace without events).
    pub fn last_tick(&self) -> u64 {
        self.records.last().map_or(0, |r| r.tick)
    }
}

fn parse_header(line: &str, path: &Path, line_no: usize) -> Result<TraceHeader, TraceError> {
    let value: serde_json::Value = serde_json::from_str(line).map_err(|e| TraceError::Malformed {
        path: path.to_path_buf(),
        line: line_no,
        message: format!("the header is not JSON: {e}"),
    })?;
    let format = value.get("format").and_then(|v| v.as_str()).unwrap_or("");
    let version = value.get("version").and_then(|v| v.as_u64());
    if format != TRACE_FORMAT || version != Some(u64::from(TRACE_VERSION)) {
        let version = version.map_or_else(|| "no version".to_string(), |v| format!("version {v}"));
        let format = if format.is_empty() { "no format name".to_string() } else { format!("format `{format}`") };
        return Err(TraceError::Unsupported { path: path.to_path_buf(), found: format!("{format}, {version}") });
    }
    serde_json::from_value(value).map_err(|e| TraceError::Malformed {
        path: path.to_path_buf(),
        line: line_no,
        message: format!("bad header: {e}"),
    })
}

/// Writes a trace as the session goes, one flushed line per event.
#[derive(Debug)]
pub struct TraceWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl TraceWriter {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path, session: TraceSession) -> Result<Self, TraceError> {
        let io = |source| TraceError::Io { path: path.to_path_buf(), source };
        let mut writer = Self { path: path.to_path_buf(), out: BufWriter::new(File::create(path).map_err(io)?) };
        let header = TraceHeader { format: TRACE_FORMAT.into(), version: TRACE_VERSION, session };
        writer.line(&header)?;
        Ok(writer)
    }

    /// Appends one event.
    pub fn push(&mut self, tick: u64, event: &SessionEvent) -> Result<(), TraceError> {
        self.line(&TraceRecord { tick, event: event.clone() })
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn line(&mut self, value: &impl Serialize) -> Result<(), TraceError> {
        let io = |source| TraceError::Io { path: self.path.clone(), source };
        let mut text = serde_json::to_string(value).map_err(|e| io(std::io::Error::other(e)))?;
        text.push('\n');
        self.out.write_all(text.as_bytes()).map_err(io)?;
        self.out.flush().map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Key, PadAxis};

    fn session() -> TraceSession {
        TraceSession {
            preset: "paper".into(),
            suite: "test1".into(),
            seed: 7,
            episodes: Some(2),
            model: None,
            train_seed: 0,
            learning_rate: 0.01,
            memory: false,
        }
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.jsonl");
        let events = [
            (0, SessionEvent::PadConnected { pad: 1, name: "pad".into() }),
            (2, SessionEvent::Key { key: Key::E, pressed: true }),
            (3, SessionEvent::Key { key: Key::W, pressed: true }),
            (3, SessionEvent::PadAxis { pad: 1, axis: PadAxis::LeftStickX, value: -0.75 }),
            (9, SessionEvent::TrainingDone { round: 1 }),
            (10, SessionEvent::Quit),
        ];
        let mut w = TraceWriter::create(&path, session()).unwrap();
        for (t, e) in &events {
            w.push(*t, e).unwrap();
        }
        drop(w);
        let trace = Trace::load(&path).unwrap();
        assert_eq!(trace.header.session, session());
        let back: Vec<(u64, SessionEvent)> = trace.records.into_iter().map(|r| (r.tick, r.event)).collect();
        assert_eq!(back, events);
    }

    fn load(text: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.jsonl");
        std::fs::write(&path, text).unwrap();
        Trace::load(&path).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_file_and_line() {
        let header = serde_json::to_string(&TraceHeader {
            format: TRACE_FORMAT.into(),
            version: TRACE_VERSION,
            session: session(),
        })
        .unwrap();
        let msg = load(&format!(
            "{header}\n{{\"tick\":1,\"event\":{{\"type\":\"key\",\"key\":\"w\",\"pressed\":true}}}}\nnot json\n"
        ));
        assert!(msg.contains("bad.jsonl, line 3"), "{msg}");
        let msg =
            load(&format!("{header}\n{{\"tick\":1,\"event\":{{\"type\":\"key\",\"key\":\"q\",\"pressed\":true}}}}\n"));
        assert!(msg.contains("line 2") && msg.contains('q'), "{msg}");
        let msg = load(&format!(
            "{header}\n{{\"tick\":5,\"event\":{{\"type\":\"quit\"}}}}\n{{\"tick\":4,\"event\":{{\"type\":\"quit\"}}}}\n"
        ));
        assert!(msg.contains("line 3") && msg.contains("never decrease"), "{msg}");
        let msg = load("");
        assert!(msg.contains("empty"), "{msg}");
    }

    #[test]
    fn a_trace_cut_short_or_running_on_is_refused_at_load() {
        let header = serde_json::to_string(&TraceHeader {
            format: TRACE_FORMAT.into(),
            version: TRACE_VERSION,
            session: session(),
        })
        .unwrap();
        let w =
            |tick: u64| format!("{{\"tick\":{tick},\"event\":{{\"type\":\"key\",\"key\":\"w\",\"pressed\":true}}}}");
        let msg = load(&format!("{header}\n{}\n{}\n", w(1), w(2)));
        assert!(msg.contains("bad.jsonl, line 3") && msg.contains("cut short"), "{msg}");
        let msg = load(&format!("{header}\n{}\n", w(u64::MAX)));
        assert!(msg.contains("bad.jsonl, line 2") && msg.contains("beyond"), "{msg}");
        let msg = load(&format!("{header}\n{{\"tick\":3,\"event\":{{\"type\":\"quit\"}}}}\n{}\n", w(4)));
        assert!(msg.contains("line 3") && msg.contains("after the session quit"), "{msg}");
        let big = header.replace("\"episodes\":2", "\"episodes\":18446744073709551615");
        assert!(load(&format!("{big}\n")).contains("line 1: bad header: `episodes`"));
    }

    #[test]
    fn another_version_or_format_is_refused() {
        let other = serde_json::json!({"format": TRACE_FORMAT, "version": 2, "session": {}}).to_string();
        let msg = load(&other);
        assert!(msg.contains("version 2") && msg.contains("line 1") && msg.contains("version 1"), "{msg}");
        let msg = load("{\"format\":\"something-else\",\"version\":1}");
        assert!(msg.contains("format `something-else`"), "{msg}");
        let msg = load("{\"tick\":0}");
        assert!(msg.contains("no format name"), "{msg}");
    }
}
