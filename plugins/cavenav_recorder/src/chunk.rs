//! One episode as a safetensors file: encoding and checked decoding.
//!
//! Tensors: every observation `[T, shape...]`, `action` (and `expert_action`) `u8 [T]`,
//! `frame_index` and `episode_index` `i64 [T]`. The header's `__metadata__` holds one entry,
//! `episode`: the episode's index line, so a chunk describes itself. (One entry only: the
//! safetensors crate writes metadata from a `HashMap`, whose order is not fixed.)

use std::collections::HashMap;
use std::path::Path;

use cavenav_core::{Action, Dtype, FeatureSpec};
use safetensors::{tensor::TensorView, Dtype as StDtype, SafeTensors};

use crate::frames::FeatureColumn;
use crate::info::{ACTION, EPISODE_INDEX, EXPERT_ACTION, FRAME_INDEX};
use crate::{DatasetError, DatasetInfo, EpisodeFrames, EpisodeRecord};

/// Key of the chunk's one metadata entry.
pub(crate) const METADATA_KEY: &str = "episode";

fn st_dtype(dtype: Dtype) -> StDtype {
    match dtype {
        Dtype::U8 => StDtype::U8,
        Dtype::F32 => StDtype::F32,
    }
}

fn le_bytes<const N: usize, T: Copy>(values: &[T], to_le: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(values.len() * N);
    for &v in values {
        bytes.extend_from_slice(&to_le(v));
    }
    bytes
}

/// The bytes of the chunk holding `frames`, as episode `record` of the dataset: what the
/// writer checksums and writes, in one buffer so that the file is not read back for its sum.
pub(crate) fn encode(frames: &EpisodeFrames, record: &EpisodeRecord) -> Result<Vec<u8>, DatasetError> {
    let t = frames.len();
    let episode = i64::try_from(record.episode_index)
        .map_err(|_| DatasetError::Invalid(format!("episode index {} exceeds i64", record.episode_index)))?;
    // Owned bytes for what is not already bytes; u8 observations are borrowed.
    let mut owned: Vec<(String, StDtype, Vec<usize>, Vec<u8>)> = Vec::new();
    let mut borrowed: Vec<(String, Vec<usize>, &[u8])> = Vec::new();
    for (spec, column) in frames.specs().iter().zip(frames.columns()) {
        let shape: Vec<usize> = std::iter::once(t).chain(spec.shape.iter().copied()).collect();
        match column {
            FeatureColumn::U8(bytes) => borrowed.push((spec.name.clone(), shape, bytes)),
            FeatureColumn::F32(values) => {
                owned.push((spec.name.clone(), StDtype::F32, shape, le_bytes(values, f32::to_le_bytes)));
            }
        }
    }
    let labels = |actions: &[Action]| actions.iter().map(|a| a.label()).collect::<Vec<u8>>();
    owned.push((ACTION.into(), StDtype::U8, vec![t], labels(frames.actions())));
    if let Some(expert) = frames.expert_actions() {
        owned.push((EXPERT_ACTION.into(), StDtype::U8, vec![t], labels(expert)));
    }
    owned.push((FRAME_INDEX.into(), StDtype::I64, vec![t], le_bytes(frames.frame_index(), i64::to_le_bytes)));
    owned.push((EPISODE_INDEX.into(), StDtype::I64, vec![t], le_bytes(&vec![episode; t], i64::to_le_bytes)));

    let view_error = |e: safetensors::SafeTensorError| DatasetError::Invalid(format!("tensor layout: {e}"));
    let mut views = Vec::with_capacity(owned.len() + borrowed.len());
    for (name, dtype, shape, bytes) in &owned {
        views.push((name.clone(), TensorView::new(*dtype, shape.clone(), bytes).map_err(view_error)?));
    }
    for (name, shape, bytes) in borrowed {
        views.push((name, TensorView::new(StDtype::U8, shape, bytes).map_err(view_error)?));
    }
    let line = serde_json::to_string(record).expect("an episode record serialises to JSON");
    let metadata = HashMap::from([(METADATA_KEY.to_string(), line)]);
    safetensors::serialize(views, Some(metadata)).map_err(view_error)
}

/// The largest a chunk of `length` frames can be: its tensors' bytes and a header of at most
/// 1 MiB (the header holds one line of metadata and a few lines per tensor). `None` when that
/// overflows.
pub(crate) fn max_file_len(info: &DatasetInfo, length: u64) -> Option<u64> {
    let labels = info.labels.len() as u64;
    let frame = info.observations.iter().try_fold(labels + 2 * 8, |n, spec| {
        let size = match spec.dtype {
            Dtype::U8 => 1,
            Dtype::F32 => 4,
        };
        (spec.elements() as u64).checked_mul(size).and_then(|b| n.checked_add(b))
    })?;
    frame.checked_mul(length)?.checked_add((1 << 20) + 8)
}

/// Checks the index line `record` against the copy the chunk holds in its metadata (which the
/// chunk's checksum covers, unlike the index line's own fields), ignoring the checksum field
/// (the copy was written before it). A chunk without a copy passes.
fn check_own_record(bytes: &[u8], path: &Path, record: &EpisodeRecord) -> Result<(), DatasetError> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| DatasetError::chunk(path, e.to_string()))?;
    let Some(line) = header.metadata().as_ref().and_then(|m| m.get(METADATA_KEY)) else { return Ok(()) };
    let own: EpisodeRecord = serde_json::from_str(line)
        .map_err(|e| DatasetError::chunk(path, format!("its `{METADATA_KEY}` metadata is not an index line: {e}")))?;
    if own != (EpisodeRecord { checksum: own.checksum.clone(), ..record.clone() }) {
        let index = serde_json::to_string(&EpisodeRecord { checksum: None, ..record.clone() }).unwrap_or_default();
        return Err(DatasetError::chunk(path, format!("the index says {index} but the chunk was written as {line}")));
    }
    Ok(())
}

/// Reads the chunk `bytes` of episode `record` (file `path`), checking every tensor against
/// `info` and the record, and the record against the chunk's own copy of it.
pub(crate) fn decode(
    bytes: &[u8],
    path: &Path,
    info: &DatasetInfo,
    record: &EpisodeRecord,
) -> Result<EpisodeFrames, DatasetError> {
    let chunk = SafeTensors::deserialize(bytes)
        .map_err(|e| DatasetError::chunk(path, format!("truncated or corrupt ({e})")))?;
    check_own_record(bytes, path, record)?;
    let t = usize::try_from(record.length).map_err(|_| DatasetError::chunk(path, "length too large"))?;
    let tensor = |name: &str, dtype: StDtype, frame_shape: &[usize]| -> Result<TensorView<'_>, DatasetError> {
        let view = chunk.tensor(name).map_err(|_| DatasetError::chunk(path, format!("no `{name}` tensor")))?;
        let shape: Vec<usize> = std::iter::once(t).chain(frame_shape.iter().copied()).collect();
        if view.dtype() != dtype || view.shape() != shape.as_slice() {
            return Err(DatasetError::chunk(
                path,
                format!(
                    "`{name}` is {:?} {:?}, the index and info.json say {dtype:?} {shape:?}",
                    view.dtype(),
                    view.shape()
                ),
            ));
        }
        Ok(view)
    };

    let mut columns = Vec::with_capacity(info.observations.len());
    for spec in &info.observations {
        let view = tensor(&spec.name, st_dtype(spec.dtype), &spec.shape)?;
        columns.push(match spec.dtype {
            Dtype::U8 => FeatureColumn::U8(view.data().to_vec()),
            Dtype::F32 => FeatureColumn::F32(
                view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
            ),
        });
    }
    let labels = |name: &str| -> Result<Vec<Action>, DatasetError> {
        let view = tensor(name, StDtype::U8, &[])?;
        view.data()
            .iter()
            .map(|&label| {
                Action::from_label(label)
                    .ok_or_else(|| DatasetError::chunk(path, format!("`{name}` holds label {label}, not 0..=2")))
            })
            .collect()
    };
    let actions = labels(ACTION)?;
    let expert_actions = if info.has_expert_labels() { Some(labels(EXPERT_ACTION)?) } else { None };
    let i64s = |name: &str| -> Result<Vec<i64>, DatasetError> {
        let view = tensor(name, StDtype::I64, &[])?;
        Ok(view
            .data()
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect())
    };
    let frame_index = i64s(FRAME_INDEX)?;
    if frame_index.first().is_some_and(|&f| f < 0) || frame_index.windows(2).any(|w| w[1] <= w[0]) {
        return Err(DatasetError::chunk(path, "`frame_index` is not increasing from 0 or more"));
    }
    let episodes = i64s(EPISODE_INDEX)?;
    if episodes.iter().any(|&e| u64::try_from(e).ok() != Some(record.episode_index)) {
        return Err(DatasetError::chunk(path, format!("`episode_index` is not {} throughout", record.episode_index)));
    }
    let specs: Vec<FeatureSpec> = info.observations.clone();
    EpisodeFrames::from_columns(specs, columns, actions, expert_actions, frame_index)
        .map_err(|e| DatasetError::chunk(path, e.to_string()))
}
