//! Weights on disk: a safetensors file (f32 little-endian tensors named like `conv.0.weight`)
//! whose metadata carries the architecture, the input normalisation and free-form provenance.
//!
//! Metadata keys: `format` (`cavenav-policy/1`), `config` (the [`ModelConfig`] as JSON),
//! `inputs` (the specs of the observation features it reads, `cavenav_core::FeatureSpec`s as a
//! JSON list, in the config's `inputs` order), `normalization` (the [`InputNormalization`] as
//! JSON, what `inputs` implies for the image and `lidar`) and `provenance.<key>` for each
//! provenance entry. Python reads it with `safetensors.safe_open(path, "np")`. Files written
//! before `inputs` existed read the paper's camera and LiDAR with their `normalization`.
//!
//! The header is written here with sorted keys (the `safetensors` crate serialises metadata
//! from a `HashMap`, whose order changes from run to run), so the same network always gives
//! the same bytes; reading and validation use the `safetensors` crate. Files are written to a
//! temporary name in the same directory, synced, then renamed: a crash leaves either the old
//! file or the new one, never a torn one. A writer holds the checkpoint's [`CheckpointLock`],
//! which also removes the temporary files a killed writer left.
//!
//! **Integrity.** The metadata key `checksum` is `crc32:` and 8 lowercase hex digits: the
//! CRC-32 (IEEE, as zlib's `crc32`) of the data section (every byte after the header), then of
//! every other metadata entry in key order, each as its key, a 0 byte, its value and a 0 byte.
//! Loading recomputes it and refuses a file where it differs ([`CheckpointError::Checksum`])
//! or that holds a metadata key other than `format`, `config`, `inputs`, `normalization`,
//! `checksum` and `provenance.*` (so a damaged key name cannot pass for an older file),
//! and refuses a tensor holding NaN or an infinity ([`CheckpointError::NonFinite`]); saving
//! refuses non-finite weights too. Files written before the checksum existed have no
//! `checksum` key: they load as before, with the non-finite check but without the checksum one.
//! In Python: `zlib.crc32(b"".join(k.encode() + b"\0" + v.encode() + b"\0" for k, v in
//! sorted(meta.items()) if k != "checksum"), zlib.crc32(data))`.
//!
//! **Bounds.** A file larger than [`MAX_CHECKPOINT_BYTES`] is refused before it is read, and
//! the config in its metadata is bounded by [`ModelConfig::validate`] before any tensor is
//! looked at.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};
use serde_json::{json, Value};

use crate::config::{InputNormalization, ModelConfig};
use crate::lock::CheckpointLock;
use crate::model::PolicyNet;
use crate::param::Param;

/// Value of the `format` metadata key.
pub const CHECKPOINT_FORMAT: &str = "cavenav-policy/1";
/// Metadata key of the input features' specs.
const INPUTS_KEY: &str = "inputs";
/// Metadata key of the checksum (see the module docs).
const CHECKSUM_KEY: &str = "checksum";
/// Largest checkpoint file read: [`crate::MAX_PARAMS`] `f32` weights and safetensors' largest
/// header (100 MB).
pub const MAX_CHECKPOINT_BYTES: u64 = 4 * crate::MAX_PARAMS as u64 + 100_000_000;

/// Why a checkpoint could not be written or read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading, writing, syncing or renaming failed.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, so not also a `source` that would repeat it).
        error: std::io::Error,
    },
    /// Not a readable safetensors file (truncated, bad header, offsets out of range...).
    #[error("{path}: not a valid safetensors file: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the parser reported.
        reason: String,
    },
    /// A safetensors file, but not a cavenav policy (missing or bad metadata).
    #[error("{path}: not a cavenav policy checkpoint: {reason}")]
    NotAPolicy {
        /// The file.
        path: PathBuf,
        /// Which metadata is missing or malformed.
        reason: String,
    },
    /// The file's architecture is not the one asked for.
    #[error("{path}: the checkpoint's model config differs from the expected one: {differences}")]
    ConfigMismatch {
        /// The file.
        path: PathBuf,
        /// `field: file value vs expected value`, for each differing field.
        differences: String,
    },
    /// A tensor the architecture needs is absent.
    #[error("{path}: missing tensor `{name}`")]
    MissingTensor {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
    },
    /// A tensor is in the file that the architecture does not have.
    #[error("{path}: unexpected tensor `{name}` (not part of the model config)")]
    UnexpectedTensor {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
    },
    /// A tensor has the wrong shape or dtype.
    #[error("{path}: tensor `{name}` is {found}, expected F32 {expected:?}")]
    WrongTensor {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// The expected shape.
        expected: Vec<usize>,
        /// What the file holds (dtype and shape).
        found: String,
    },
    /// The stored checksum is not that of the file's contents: the file was damaged.
    #[error("{path}: the checksum does not match (stored {stored}, computed {computed}): the file is damaged")]
    Checksum {
        /// The file.
        path: PathBuf,
        /// The `checksum` metadata.
        stored: String,
        /// The checksum of the contents.
        computed: String,
    },
    /// A tensor holds NaN or an infinity (at load: in the file; at save: in the network).
    #[error("{path}: tensor `{name}` holds the non-finite value {value} at index {index}")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The tensor.
        name: String,
        /// Position of the first non-finite value.
        index: usize,
        /// That value.
        value: f32,
    },
    /// Another process (or another lock in this one) holds the checkpoint's lock.
    #[error(
        "{path} is being written by another run{} (its lock file: {lock})",
        .holder.map(|p| format!(" (process {p})")).unwrap_or_default()
    )]
    Locked {
        /// The checkpoint.
        path: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The holder's process id, as its lock file says.
        holder: Option<u32>,
    },
    /// The metadata parsed but describes no valid network.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: crate::PolicyError,
    },
}

/// A network read back from disk, with the provenance it was saved with.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The network (its config and normalisation come from the file).
    pub net: PolicyNet,
    /// The caller's provenance entries, as saved.
    pub provenance: BTreeMap<String, String>,
}

impl PolicyNet {
    /// Writes the weights, config, normalisation and `provenance` to `path` (crash-safe),
    /// holding the checkpoint's [`CheckpointLock`] meanwhile.
    ///
    /// Errors: [`CheckpointError::Locked`] while another run holds the lock;
    /// [`CheckpointError::NonFinite`] when a weight is NaN or infinite (nothing is written);
    /// [`CheckpointError::Io`].
    pub fn save(&self, path: impl AsRef<Path>, provenance: &BTreeMap<String, String>) -> Result<(), CheckpointError> {
        let lock = CheckpointLock::acquire(path)?;
        self.save_locked(&lock, provenance)
    }

    /// [`PolicyNet::save`] to the checkpoint whose lock the caller holds (taken when a run
    /// starts, so that a second run on the same output is refused before it works).
    pub fn save_locked(
        &self,
        lock: &CheckpointLock,
        provenance: &BTreeMap<String, String>,
    ) -> Result<(), CheckpointError> {
        let path = lock.path();
        let io = |error| CheckpointError::Io { path: path.to_path_buf(), error };
        for p in self.params() {
            if let Some(index) = p.values().iter().position(|v| !v.is_finite()) {
                return Err(CheckpointError::NonFinite {
                    path: path.to_path_buf(),
                    name: p.name().to_string(),
                    index,
                    value: p.values()[index],
                });
            }
        }
        let header = header_bytes(self, provenance);
        let tmp = path.with_file_name(format!("{}{}", lock.temporary_prefix(), std::process::id()));
        let write = || -> std::io::Result<()> {
            let mut out = BufWriter::with_capacity(1 << 20, File::create(&tmp)?);
            out.write_all(&(header.len() as u64).to_le_bytes())?;
            out.write_all(&header)?;
            for_each_data_block(self, |block| out.write_all(block))?;
            out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            fs::rename(&tmp, path)?;
            // Persist the rename itself (best effort: not every platform syncs directories).
            if let Some(Ok(d)) = path.parent().filter(|d| !d.as_os_str().is_empty()).map(File::open) {
                let _ = d.sync_all();
            }
            Ok(())
        };
        write().map_err(|e| {
            let _ = fs::remove_file(&tmp);
            io(e)
        })
    }
}

/// The `checksum` metadata of a file whose data section went into `data` and whose metadata is
/// `metadata` (any `checksum` entry in it is skipped): see the module docs.
fn checksum(mut data: crc32fast::Hasher, metadata: &BTreeMap<String, String>) -> String {
    for (key, value) in metadata.iter().filter(|(k, _)| *k != CHECKSUM_KEY) {
        for bytes in [key.as_bytes(), b"\0", value.as_bytes(), b"\0"] {
            data.update(bytes);
        }
    }
    format!("crc32:{:08x}", data.finalize())
}

/// Calls `write` with the data section of `net` as it is written (each parameter's values,
/// little-endian), a block at a time.
fn for_each_data_block(net: &PolicyNet, mut write: impl FnMut(&[u8]) -> std::io::Result<()>) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(1 << 16);
    for p in net.params() {
        for block in p.values().chunks(1 << 14) {
            bytes.clear();
            bytes.extend(block.iter().flat_map(|v| v.to_le_bytes()));
            write(&bytes)?;
        }
    }
    Ok(())
}

/// The JSON header, keys sorted, padded with spaces to a multiple of 8 bytes, with the
/// checksum of the data and the other metadata.
fn header_bytes(net: &PolicyNet, provenance: &BTreeMap<String, String>) -> Vec<u8> {
    let mut metadata = BTreeMap::new();
    metadata.insert("format".to_string(), CHECKPOINT_FORMAT.to_string());
    metadata.insert("config".to_string(), serde_json::to_string(net.config()).expect("config serialises"));
    metadata.insert(
        "normalization".to_string(),
        serde_json::to_string(net.normalization()).expect("normalisation serialises"),
    );
    metadata
        .insert(INPUTS_KEY.to_string(), serde_json::to_string(net.inputs().specs()).expect("feature specs serialise"));
    for (k, v) in provenance {
        metadata.insert(format!("provenance.{k}"), v.clone());
    }
    let mut data = crc32fast::Hasher::new();
    for_each_data_block(net, |block| {
        data.update(block);
        Ok(())
    })
    .expect("hashing does not fail");
    metadata.insert(CHECKSUM_KEY.to_string(), checksum(data, &metadata));
    let mut header: BTreeMap<String, Value> = BTreeMap::new();
    header.insert("__metadata__".to_string(), json!(metadata));
    let mut offset = 0usize;
    for p in net.params() {
        let end = offset + 4 * p.len();
        header
            .insert(p.name().to_string(), json!({ "dtype": "F32", "shape": p.shape(), "data_offsets": [offset, end] }));
        offset = end;
    }
    let mut bytes = serde_json::to_vec(&header).expect("header serialises");
    bytes.resize(bytes.len().next_multiple_of(8), b' ');
    bytes
}

impl Checkpoint {
    /// Reads a checkpoint, taking the architecture from the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, CheckpointError> {
        Self::read(path.as_ref(), None)
    }

    /// Reads a checkpoint and checks that it holds the architecture `expected` (the `name`
    /// label may differ; every architectural field must match).
    pub fn load_matching(path: impl AsRef<Path>, expected: &ModelConfig) -> Result<Self, CheckpointError> {
        Self::read(path.as_ref(), Some(expected))
    }

    fn read(path: &Path, expected: Option<&ModelConfig>) -> Result<Self, CheckpointError> {
        let owned = || path.to_path_buf();
        let bytes = cavenav_core::read_capped(path, MAX_CHECKPOINT_BYTES)
            .map_err(|error| CheckpointError::Io { path: owned(), error })?;
        let corrupt =
            |e: safetensors::SafeTensorError| CheckpointError::Corrupt { path: owned(), reason: e.to_string() };
        let tensors = SafeTensors::deserialize(&bytes).map_err(corrupt)?;
        let (header_len, header) = SafeTensors::read_metadata(&bytes).map_err(corrupt)?;
        let meta = header.metadata().clone().unwrap_or_default();
        let not_policy = |reason: String| CheckpointError::NotAPolicy { path: owned(), reason };
        // Only known keys: a damaged key name (say `checksum` with a flipped bit) must not pass
        // for a file written before that key existed.
        let known = ["format", "config", "normalization", INPUTS_KEY, CHECKSUM_KEY];
        if let Some(key) = meta.keys().filter(|k| !known.contains(&k.as_str()) && !k.starts_with("provenance.")).min() {
            return Err(not_policy(format!("unknown metadata key `{key}`")));
        }
        if let Some(stored) = meta.get(CHECKSUM_KEY) {
            if !stored.starts_with("crc32:") {
                return Err(not_policy(format!("`{CHECKSUM_KEY}` is `{stored}`, not `crc32:<8 hex digits>`")));
            }
            let mut data = crc32fast::Hasher::new();
            data.update(bytes.get(8 + header_len..).unwrap_or_default());
            let computed = checksum(data, &meta.iter().map(|(k, v)| (k.clone(), v.clone())).collect());
            if *stored != computed {
                return Err(CheckpointError::Checksum { path: owned(), stored: stored.clone(), computed });
            }
        }
        match meta.get("format") {
            Some(f) if f == CHECKPOINT_FORMAT => {}
            Some(f) => {
                return Err(not_policy(format!("format `{f}`, expected `{CHECKPOINT_FORMAT}`")));
            }
            None => return Err(not_policy("no `format` metadata".into())),
        }
        let config_json = meta.get("config").ok_or_else(|| not_policy("no `config` metadata".into()))?;
        let config: ModelConfig =
            serde_json::from_str(config_json).map_err(|e| not_policy(format!("`config`: {e}")))?;
        let normalization: InputNormalization = match meta.get("normalization") {
            Some(n) => serde_json::from_str(n).map_err(|e| not_policy(format!("`normalization`: {e}")))?,
            None => return Err(not_policy("no `normalization` metadata".into())),
        };
        let inputs: Option<Vec<cavenav_core::FeatureSpec>> = meta
            .get(INPUTS_KEY)
            .map(|text| serde_json::from_str(text).map_err(|e| not_policy(format!("`{INPUTS_KEY}`: {e}"))))
            .transpose()?;
        if let Some(expected) = expected {
            let differences = config_differences(&config, expected);
            if !differences.is_empty() {
                return Err(CheckpointError::ConfigMismatch { path: owned(), differences });
            }
        }
        let invalid = |source| CheckpointError::Invalid { path: owned(), source };
        let specs = config.param_specs().map_err(invalid)?;
        if let Some(extra) = tensors.names().into_iter().filter(|n| !specs.iter().any(|s| s.name == **n)).min() {
            return Err(CheckpointError::UnexpectedTensor { path: owned(), name: extra.to_string() });
        }
        let mut params = Vec::with_capacity(specs.len());
        for spec in specs {
            let view = tensors
                .tensor(&spec.name)
                .map_err(|_| CheckpointError::MissingTensor { path: owned(), name: spec.name.clone() })?;
            if view.dtype() != Dtype::F32 || view.shape() != spec.shape.as_slice() {
                return Err(CheckpointError::WrongTensor {
                    path: owned(),
                    name: spec.name,
                    expected: spec.shape,
                    found: format!("{:?} {:?}", view.dtype(), view.shape()),
                });
            }
            let values: Vec<f32> =
                view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(CheckpointError::NonFinite { path: owned(), name: spec.name, index, value: values[index] });
            }
            params.push(Param::new(spec.name, spec.shape, values).map_err(invalid)?);
        }
        let net = PolicyNet::from_params(&config, normalization, inputs.as_deref(), params).map_err(invalid)?;
        let provenance = meta
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("provenance.").map(|k| (k.to_string(), v.clone())))
            .collect();
        Ok(Self { net, provenance })
    }
}

/// `field: file value vs expected value` for each architectural field that differs.
fn config_differences(file: &ModelConfig, expected: &ModelConfig) -> String {
    let as_map = |c: &ModelConfig| match serde_json::to_value(c) {
        Ok(Value::Object(m)) => m,
        _ => serde_json::Map::new(),
    };
    let (a, b) = (as_map(file), as_map(expected));
    let mut out = Vec::new();
    for (key, va) in &a {
        if key == "name" {
            continue;
        }
        if b.get(key) != Some(va) {
            out.push(format!("{key}: {va} in the file vs {} expected", b.get(key).unwrap_or(&Value::Null)));
        }
    }
    out.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> ModelConfig {
        ModelConfig {
            name: "tiny".into(),
            image_height: 8,
            image_width: 8,
            image_channels: 3,
            lidar_rays: 4,
            conv_filters: vec![2],
            conv_kernel: 3,
            lidar_widths: vec![4],
            head_widths: vec![5],
            ..ModelConfig::paper()
        }
    }

    fn provenance() -> BTreeMap<String, String> {
        BTreeMap::from([("dataset".into(), "runs/demo".into()), ("epochs".into(), "3".into())])
    }

    #[test]
    fn round_trip_keeps_everything_and_bytes_are_reproducible() {
        let dir = tempfile::tempdir().unwrap();
        let mut net = PolicyNet::init(&tiny(), 4).unwrap();
        net.set_normalization(InputNormalization { image_divisor: 255.0, lidar_divisor: 12.4 }).unwrap();
        let path = dir.path().join("policy.safetensors");
        net.save(&path, &provenance()).unwrap();
        let back = Checkpoint::load_matching(&path, &ModelConfig { name: "other label".into(), ..tiny() }).unwrap();
        assert_eq!(back.provenance, provenance());
        assert_eq!(back.net.config(), net.config());
        assert_eq!(back.net.normalization(), net.normalization());
        for (a, b) in net.params().zip(back.net.params()) {
            assert_eq!((a.name(), a.shape(), a.values()), (b.name(), b.shape(), b.values()));
        }
        // Same network, same bytes; no temporary file left behind.
        let again = dir.path().join("again.safetensors");
        back.net.save(&again, &provenance()).unwrap();
        assert_eq!(fs::read(&path).unwrap(), fs::read(&again).unwrap());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 2);
        // The file is plain safetensors: the crate reads names, shapes and metadata.
        let bytes = fs::read(&path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        assert_eq!(st.tensor("conv.0.weight").unwrap().shape(), &[3, 3, 3, 2]);
        let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
        assert_eq!(meta.metadata().as_ref().unwrap()["provenance.epochs"], "3");
    }

    #[test]
    fn input_specs_round_trip_and_files_without_them_read_as_the_papers_sensors() {
        use cavenav_core::{Dtype, FeatureKind, FeatureSpec};
        let dir = tempfile::tempdir().unwrap();
        let beacon = FeatureSpec::new("beacon", vec![4], Dtype::F32, FeatureKind::Vector, 1.0);
        let mut specs: Vec<FeatureSpec> = PolicyNet::init(&tiny(), 1).unwrap().inputs().specs().to_vec();
        specs.push(beacon);
        let (config, specs) = tiny().with_inputs(&["camera", "lidar", "beacon"]).resolve(&specs).unwrap();
        let mut net = PolicyNet::init(&config, 4).unwrap();
        net.set_inputs(&specs).unwrap();
        let path = dir.path().join("beacon.safetensors");
        net.save(&path, &provenance()).unwrap();
        let back = Checkpoint::load(&path).unwrap().net;
        assert_eq!(back.inputs().specs(), specs.as_slice());
        assert_eq!(back.config(), &config);
        // A file written before `inputs` existed: the paper's camera and LiDAR, with the
        // file's normalisation.
        let old = PolicyNet::init(&tiny(), 4).unwrap();
        let bytes = without_metadata(&old, &[INPUTS_KEY, CHECKSUM_KEY]);
        let legacy = dir.path().join("legacy.safetensors");
        fs::write(&legacy, bytes).unwrap();
        let back = Checkpoint::load(&legacy).unwrap().net;
        assert_eq!(back.inputs(), old.inputs());
        assert_eq!(back.inputs().spec("lidar").unwrap().normaliser, 13.3);
    }

    /// The file `net.save` writes, with the metadata `keys` removed: what older versions wrote.
    pub(crate) fn without_metadata(net: &PolicyNet, keys: &[&str]) -> Vec<u8> {
        let mut header: Value = serde_json::from_slice(&header_bytes(net, &provenance())).unwrap();
        let meta = header["__metadata__"].as_object_mut().unwrap();
        for key in keys {
            assert!(meta.remove(*key).is_some(), "{key}");
        }
        let mut header = serde_json::to_vec(&header).unwrap();
        header.resize(header.len().next_multiple_of(8), b' ');
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend(&header);
        for_each_data_block(net, |block| {
            bytes.extend(block);
            Ok(())
        })
        .unwrap();
        bytes
    }

    #[test]
    fn files_without_a_checksum_load_the_same_weights() {
        let dir = tempfile::tempdir().unwrap();
        let net = PolicyNet::init(&tiny(), 5).unwrap();
        let legacy = dir.path().join("legacy.safetensors");
        fs::write(&legacy, without_metadata(&net, &[CHECKSUM_KEY])).unwrap();
        let back = Checkpoint::load(&legacy).unwrap();
        assert_eq!(back.provenance, provenance());
        for (a, b) in net.params().zip(back.net.params()) {
            assert_eq!((a.name(), a.values()), (b.name(), b.values()));
        }
        // Saved again, it gains a checksum and nothing else changes but the header.
        let again = dir.path().join("again.safetensors");
        back.net.save(&again, &provenance()).unwrap();
        let (old, new) = (fs::read(&legacy).unwrap(), fs::read(&again).unwrap());
        let data = |b: &[u8]| b[8 + u64::from_le_bytes(b[..8].try_into().unwrap()) as usize..].to_vec();
        assert_eq!(data(&old), data(&new), "the weights' bytes are the same");
        let (_, meta) = SafeTensors::read_metadata(&new).unwrap();
        assert!(meta.metadata().as_ref().unwrap()[CHECKSUM_KEY].starts_with("crc32:"));
    }

    #[test]
    fn non_finite_weights_are_not_saved() {
        let dir = tempfile::tempdir().unwrap();
        let net = PolicyNet::init(&tiny(), 5).unwrap();
        let params: Vec<Param> = net
            .params()
            .map(|p| {
                let mut values = p.values().to_vec();
                if p.name() == "lidar.0.bias" {
                    values[2] = f32::NAN;
                }
                Param::new(p.name(), p.shape().to_vec(), values).unwrap()
            })
            .collect();
        let bad = PolicyNet::from_params(net.config(), *net.normalization(), None, params).unwrap();
        let path = dir.path().join("nan.safetensors");
        let err = bad.save(&path, &provenance()).unwrap_err();
        assert!(matches!(&err, CheckpointError::NonFinite { name, index: 2, .. } if name == "lidar.0.bias"), "{err}");
        assert!(!path.exists() && fs::read_dir(dir.path()).unwrap().count() == 0, "nothing is written");
    }

    #[test]
    fn another_architecture_is_refused_with_the_differences() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        PolicyNet::init(&tiny(), 0).unwrap().save(&path, &BTreeMap::new()).unwrap();
        let err = Checkpoint::load_matching(&path, &ModelConfig { head_widths: vec![6], ..tiny() }).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, CheckpointError::ConfigMismatch { .. }), "{msg}");
        assert!(msg.contains("p.safetensors") && msg.contains("head_widths: [5] in the file vs [6] expected"), "{msg}");
    }

    /// Writes a safetensors file with the given tensors and metadata through the crate itself.
    fn write_raw(path: &Path, tensors: Vec<(String, Vec<usize>, Vec<f32>)>, meta: BTreeMap<String, String>) {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> =
            tensors.into_iter().map(|(n, s, v)| (n, s, v.iter().flat_map(|x| x.to_le_bytes()).collect())).collect();
        let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
            .iter()
            .map(|(n, s, b)| (n.clone(), safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), b).unwrap()))
            .collect();
        let data = safetensors::serialize(views, Some(meta.into_iter().collect())).unwrap();
        fs::write(path, data).unwrap();
    }

    fn good_metadata() -> BTreeMap<String, String> {
        BTreeMap::from([
            ("format".into(), CHECKPOINT_FORMAT.into()),
            ("config".into(), serde_json::to_string(&tiny()).unwrap()),
            ("normalization".into(), serde_json::to_string(&InputNormalization::default()).unwrap()),
        ])
    }

    fn good_tensors() -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let net = PolicyNet::init(&tiny(), 0).unwrap();
        net.params().map(|p| (p.name().to_string(), p.shape().to_vec(), p.values().to_vec())).collect()
    }

    #[test]
    fn missing_wrong_and_extra_tensors_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        write_raw(&path, good_tensors(), good_metadata());
        Checkpoint::load(&path).expect("the reference file loads");

        let mut t = good_tensors();
        t.retain(|(n, _, _)| *n != "head.1.bias");
        write_raw(&path, t, good_metadata());
        let e = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(&e, CheckpointError::MissingTensor { name, .. } if name == "head.1.bias"), "{e}");

        let mut t = good_tensors();
        assert_eq!(t[4].0, "head.0.weight");
        t[4] = ("head.0.weight".into(), vec![4, 5], vec![0.0; 20]);
        write_raw(&path, t, good_metadata());
        let e = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(&e, CheckpointError::WrongTensor { name, .. } if name == "head.0.weight"), "{e}");
        assert!(e.to_string().contains("[4, 5]"), "{e}");

        let mut t = good_tensors();
        t.push(("head.9.weight".into(), vec![1], vec![0.0]));
        write_raw(&path, t, good_metadata());
        let e = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(&e, CheckpointError::UnexpectedTensor { name, .. } if name == "head.9.weight"), "{e}");
    }

    #[test]
    fn bad_metadata_is_not_a_policy() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        for (key, value) in [
            ("format", Some("something-else")),
            ("config", None),
            ("config", Some("{\"conv_kernal\": 3}")),
            ("normalization", None),
        ] {
            let mut meta = good_metadata();
            match value {
                Some(v) => meta.insert(key.into(), v.into()),
                None => meta.remove(key),
            };
            write_raw(&path, good_tensors(), meta);
            let e = Checkpoint::load(&path).unwrap_err();
            assert!(matches!(e, CheckpointError::NotAPolicy { .. }), "{key}: {e}");
            assert!(e.to_string().contains(key), "{e}");
        }
    }

    #[test]
    fn truncated_corrupt_and_absent_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.safetensors");
        PolicyNet::init(&tiny(), 0).unwrap().save(&path, &BTreeMap::new()).unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
        assert!(matches!(Checkpoint::load(&path), Err(CheckpointError::Corrupt { .. })));
        fs::write(&path, &bytes[..5]).unwrap();
        assert!(matches!(Checkpoint::load(&path), Err(CheckpointError::Corrupt { .. })));
        let mut garbled = bytes.clone();
        garbled[8] = b'x';
        fs::write(&path, &garbled).unwrap();
        let e = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(e, CheckpointError::Corrupt { .. }) && e.to_string().contains("c.safetensors"), "{e}");
        let absent = dir.path().join("nope.safetensors");
        assert!(matches!(Checkpoint::load(&absent), Err(CheckpointError::Io { .. })));
        // Saving into a directory that does not exist fails cleanly too.
        let net = PolicyNet::init(&tiny(), 0).unwrap();
        assert!(matches!(
            net.save(dir.path().join("no/such/dir/p.safetensors"), &BTreeMap::new()),
            Err(CheckpointError::Io { .. })
        ));
    }
}
