//! The dataset's metadata: `meta/info.json` ([`DatasetInfo`]) and the lines of
//! `meta/episodes.jsonl` ([`EpisodeRecord`]).

use std::collections::BTreeMap;
use std::path::Path;

use cavenav_core::{Action, FeatureSpec, ObservationFeatures, Outcome, Preset};
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::DatasetError;

/// The layout version this code writes and reads.
pub const SCHEMA_VERSION: u32 = 1;

/// Tensor of the applied action labels, `u8 [T]` (0 forward, 1 left, 2 right).
pub const ACTION: &str = "action";
/// Tensor of the expert's labels on DAgger data, `u8 [T]`.
pub const EXPERT_ACTION: &str = "expert_action";
/// Tensor of each frame's tick within its episode, `i64 [T]`.
pub const FRAME_INDEX: &str = "frame_index";
/// Tensor of the frame's episode position in the dataset, `i64 [T]`.
pub const EPISODE_INDEX: &str = "episode_index";
/// Tensor names the dataset itself uses; no observation feature may take one.
pub const RESERVED_NAMES: [&str; 4] = [ACTION, EXPERT_ACTION, FRAME_INDEX, EPISODE_INDEX];

/// Contents of `meta/info.json`: what every chunk of the dataset holds.
///
/// Each chunk holds, for its `T` frames: every observation as `[T, shape...]` in its dtype,
/// every label as `u8 [T]`, `frame_index` and `episode_index` as `i64 [T]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetInfo {
    /// Layout version ([`SCHEMA_VERSION`]).
    pub schema_version: u32,
    /// Name of the preset the data were recorded under.
    pub preset: String,
    /// Ticks per second of the simulation (`episode.tick_hz`).
    pub fps: f32,
    /// Observation features, in the order networks read them.
    pub observations: Vec<FeatureSpec>,
    /// Label tensors: `["action"]`, or `["action", "expert_action"]` on DAgger data.
    pub labels: Vec<String>,
    /// Name of each label value, by value.
    pub action_names: Vec<String>,
    /// Sensor settings the observations were made with (`camera`, `lidar`, ...).
    pub sensors: BTreeMap<String, serde_json::Value>,
}

impl DatasetInfo {
    /// The description of a dataset of `observations` recorded under `preset`, labelled with
    /// the applied action; its sensor settings are the preset's `camera` and `lidar` sections.
    pub fn new<'a>(preset: &Preset, observations: impl IntoIterator<Item = &'a FeatureSpec>) -> Self {
        let mut info = Self {
            schema_version: SCHEMA_VERSION,
            preset: preset.name.clone(),
            fps: preset.episode.tick_hz,
            observations: observations.into_iter().cloned().collect(),
            labels: vec![ACTION.into()],
            action_names: action_names(),
            sensors: BTreeMap::new(),
        };
        info.sensors.insert("camera".into(), canonical_json(&preset.camera));
        info.sensors.insert("lidar".into(), canonical_json(&preset.lidar));
        info
    }

    /// [`DatasetInfo::new`] with the features of an App, in their order.
    pub fn from_features(preset: &Preset, features: &ObservationFeatures) -> Self {
        Self::new(preset, features.specs())
    }

    /// Adds the `expert_action` label (DAgger: agents carry an `ExpertLabel`).
    pub fn with_expert_labels(mut self) -> Self {
        if !self.has_expert_labels() {
            self.labels.push(EXPERT_ACTION.into());
        }
        self
    }

    /// Adds (or replaces) the settings of a sensor, e.g. a third-party sensor's.
    pub fn with_sensor(mut self, name: &str, settings: &impl Serialize) -> Self {
        self.sensors.insert(name.into(), canonical_json(settings));
        self
    }

    /// True when frames carry an `expert_action` label.
    pub fn has_expert_labels(&self) -> bool {
        self.labels.iter().any(|l| l == EXPERT_ACTION)
    }

    /// The settings of sensor `name`, typed: `None` when absent.
    pub fn sensor<T: DeserializeOwned>(&self, name: &str) -> Option<Result<T, DatasetError>> {
        let value = self.sensors.get(name)?;
        Some(
            serde_json::from_value(value.clone())
                .map_err(|e| DatasetError::Invalid(format!("sensor `{name}` settings: {e}"))),
        )
    }

    /// Position of the observation called `name`.
    pub fn observation_index(&self, name: &str) -> Option<usize> {
        self.observations.iter().position(|spec| spec.name == name)
    }

    /// Checks that the description is one this code can write and read.
    pub fn validate(&self) -> Result<(), DatasetError> {
        let bad = |message: String| Err(DatasetError::Invalid(message));
        if self.schema_version != SCHEMA_VERSION {
            return bad(format!("schema version {} (this code writes {SCHEMA_VERSION})", self.schema_version));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return bad(format!("fps {} must be positive", self.fps));
        }
        if self.observations.is_empty() {
            return bad("a dataset needs at least one observation feature".into());
        }
        for (i, spec) in self.observations.iter().enumerate() {
            spec.validate()?;
            if RESERVED_NAMES.contains(&spec.name.as_str()) {
                return bad(format!("observation `{}` takes a name the dataset reserves", spec.name));
            }
            if self.observations[..i].iter().any(|other| other.name == spec.name) {
                return bad(format!("observation `{}` appears twice", spec.name));
            }
        }
        let labels: Vec<&str> = self.labels.iter().map(String::as_str).collect();
        if labels != [ACTION] && labels != [ACTION, EXPERT_ACTION] {
            return bad(format!("labels {labels:?} must be [\"action\"] or [\"action\", \"expert_action\"]"));
        }
        let names = action_names();
        if self.action_names != names {
            return bad(format!("action names {:?} must be {names:?}", self.action_names));
        }
        Ok(())
    }

    /// Parses `meta/info.json` text (`path` names it in errors): the schema version first, so
    /// a newer layout is reported as such rather than as a parse error.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, DatasetError> {
        let bad = |message: String| DatasetError::BadInfo { path: path.to_path_buf(), message };
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let version = value
            .get("schema_version")
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| bad("no `schema_version` number".into()))?;
        if version != u64::from(SCHEMA_VERSION) {
            return Err(DatasetError::SchemaVersion {
                path: path.to_path_buf(),
                found: version,
                supported: SCHEMA_VERSION,
            });
        }
        let info: DatasetInfo = serde_json::from_value(value).map_err(|e| bad(e.to_string()))?;
        info.validate().map_err(|e| bad(e.to_string()))?;
        Ok(info)
    }

    /// The text of `meta/info.json`: pretty JSON with a final newline, no timestamps, keys in
    /// a fixed order, so the same description always gives the same bytes.
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self).expect("DatasetInfo serialises to JSON");
        text.push('\n');
        text
    }

    /// The first difference between `self` (what a writer wants) and `existing` (what the
    /// dataset on disk has), worded for a person; `None` when they agree.
    pub fn mismatch(&self, existing: &DatasetInfo) -> Option<String> {
        let differ =
            |what: &str, here: String, there: String| Some(format!("{what} is {here} here but {there} in the dataset"));
        if self.preset != existing.preset {
            return differ("the preset", format!("{:?}", self.preset), format!("{:?}", existing.preset));
        }
        if self.fps != existing.fps {
            return differ("fps", self.fps.to_string(), existing.fps.to_string());
        }
        let names = |specs: &[FeatureSpec]| specs.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
        if names(&self.observations) != names(&existing.observations) {
            return differ(
                "the observation list",
                format!("{:?}", names(&self.observations)),
                format!("{:?}", names(&existing.observations)),
            );
        }
        for (mine, theirs) in self.observations.iter().zip(&existing.observations) {
            let field = |f: &str| format!("observation `{}`: {f}", mine.name);
            if mine.shape != theirs.shape {
                return differ(&field("shape"), format!("{:?}", mine.shape), format!("{:?}", theirs.shape));
            }
            if mine.dtype != theirs.dtype {
                return differ(&field("dtype"), mine.dtype.name().into(), theirs.dtype.name().into());
            }
            if mine.normaliser != theirs.normaliser {
                return differ(&field("normaliser"), mine.normaliser.to_string(), theirs.normaliser.to_string());
            }
            if mine.kind != theirs.kind {
                return differ(&field("kind"), format!("{:?}", mine.kind), format!("{:?}", theirs.kind));
            }
        }
        if self.labels != existing.labels {
            return differ("the label list", format!("{:?}", self.labels), format!("{:?}", existing.labels));
        }
        if self.action_names != existing.action_names {
            return differ(
                "the action names",
                format!("{:?}", self.action_names),
                format!("{:?}", existing.action_names),
            );
        }
        let keys = |m: &BTreeMap<String, serde_json::Value>| m.keys().cloned().collect::<Vec<_>>();
        if keys(&self.sensors) != keys(&existing.sensors) {
            return differ(
                "the sensor list",
                format!("{:?}", keys(&self.sensors)),
                format!("{:?}", keys(&existing.sensors)),
            );
        }
        for (name, mine) in &self.sensors {
            let theirs = &existing.sensors[name];
            if mine != theirs {
                return differ(&format!("sensor `{name}` settings"), mine.to_string(), theirs.to_string());
            }
        }
        None
    }
}

/// The label names by value: `forward`, `left`, `right`.
fn action_names() -> Vec<String> {
    Action::ALL.iter().map(|a| format!("{a:?}").to_lowercase()).collect()
}

/// `value` as JSON, read back from its text, so `f32` fields compare equal to what a file holds
/// (`13.3`, not `13.300000190734863`).
fn canonical_json(value: &impl Serialize) -> serde_json::Value {
    let text = serde_json::to_string(value).expect("settings serialise to JSON");
    serde_json::from_str(&text).expect("serde_json reads what it wrote")
}

/// One line of `meta/episodes.jsonl`: an episode whose chunk is complete on disk.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeRecord {
    /// Position of the episode in the dataset (0, 1, 2, ... across appends); also its chunk
    /// number. Numbers may be missing: those of episodes a recorder dropped, or that were
    /// running when a recording crashed.
    pub episode_index: u64,
    /// Index of the episode in the plan that ran it (`Episode::index`).
    pub plan_index: u64,
    /// The episode seed: map, goal and every stream of the episode derive from it.
    pub seed: u64,
    /// Frames recorded.
    pub length: u64,
    /// How the episode ended.
    pub outcome: Outcome,
    /// Who drove (at the episode's first recorded frame): the driver's registered name.
    pub driver: String,
    /// The suite of the plan, when the App had an `EpisodePlan`.
    pub suite: Option<String>,
    /// The chunk file, relative to the dataset directory.
    pub chunk: String,
    /// The CRC-32 of the chunk file's bytes, `crc32:` and 8 lowercase hex digits (zlib's
    /// `crc32`), checked when the chunk is read. Absent in datasets written before it existed
    /// (and in the copy of the line a chunk holds in its own metadata, written before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

/// The chunk file name of the episode at `episode_index`, relative to the dataset directory.
pub fn chunk_name(episode_index: u64) -> String {
    format!("data/chunk-{episode_index:06}.safetensors")
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{Dtype, FeatureKind};

    fn paper_info() -> DatasetInfo {
        let preset = Preset::paper();
        DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset))
    }

    #[test]
    fn round_trips_through_json_and_is_valid() {
        let info = paper_info().with_expert_labels();
        info.validate().unwrap();
        let text = info.to_json();
        assert!(text.contains("\"normaliser\": 13.3,"), "f32 written short: {text}");
        assert!(text.contains("\"fov_deg\": 120.0"), "camera settings present: {text}");
        let back = DatasetInfo::from_json(&text, Path::new("info.json")).unwrap();
        assert_eq!(back, info);
        assert_eq!(back.mismatch(&info), None);
        let lidar: cavenav_core::LidarSettings = back.sensor("lidar").unwrap().unwrap();
        assert_eq!(lidar, Preset::paper().lidar);
    }

    #[test]
    fn mismatch_names_the_first_difference() {
        let info = paper_info();
        let mut other = info.clone();
        other.observations[1].shape = vec![24];
        let msg = info.mismatch(&other).unwrap();
        assert!(msg.contains("observation `lidar`: shape is [20] here but [24]"), "{msg}");

        let mut preset = Preset::paper();
        preset.camera.fov_deg = 90.0;
        let msg = DatasetInfo::new(&preset, &info.observations).mismatch(&info).unwrap();
        assert!(msg.contains("sensor `camera` settings"), "{msg}");

        let msg = info.clone().with_expert_labels().mismatch(&info).unwrap();
        assert!(msg.contains("label list"), "{msg}");
    }

    #[test]
    fn newer_schema_and_reserved_names_are_refused() {
        let text = paper_info().to_json().replace("\"schema_version\": 1", "\"schema_version\": 2");
        let err = DatasetInfo::from_json(&text, Path::new("x/meta/info.json")).unwrap_err();
        assert!(matches!(err, DatasetError::SchemaVersion { found: 2, .. }), "{err}");
        assert!(err.to_string().contains("x/meta/info.json"), "{err}");

        let mut info = paper_info();
        info.observations.push(FeatureSpec::new("action", vec![1], Dtype::U8, FeatureKind::Vector, 1.0));
        assert!(info.validate().unwrap_err().to_string().contains("reserves"));
    }
}
