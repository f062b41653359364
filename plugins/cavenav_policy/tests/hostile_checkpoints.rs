//! Hostile model configs and checkpoints: arbitrary or mutated ones never panic; a damaged
//! checkpoint (any flipped bit) is refused, naming the file; non-finite weights are refused,
//! naming the tensor; a checkpoint another run holds is refused.

use std::collections::BTreeMap;
use std::path::Path;

use cavenav_policy::{Checkpoint, CheckpointError, CheckpointLock, ModelConfig, PolicyNet, MAX_PARAMS};
use proptest::prelude::*;

fn tiny() -> ModelConfig {
    ModelConfig {
        name: "tiny".into(),
        image_height: 6,
        image_width: 6,
        lidar_rays: 3,
        conv_filters: vec![2],
        conv_kernel: 3,
        lidar_widths: vec![4],
        head_widths: vec![5],
        ..ModelConfig::paper()
    }
}

fn saved(dir: &Path) -> (std::path::PathBuf, Vec<u8>) {
    let path = dir.join("tiny.safetensors");
    let provenance = BTreeMap::from([("dataset".to_string(), "demo".to_string())]);
    PolicyNet::init(&tiny(), 3).unwrap().save(&path, &provenance).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

/// Offset of the data section (after the 8-byte length and the header).
fn data_start(bytes: &[u8]) -> usize {
    8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize
}

/// A safetensors file of `tiny()`'s tensors with `value` at `index` of tensor `name`, and no
/// checksum (as older versions wrote).
fn with_value(name: &str, index: usize, value: f32) -> Vec<u8> {
    let net = PolicyNet::init(&tiny(), 3).unwrap();
    let tensors: Vec<(String, Vec<usize>, Vec<u8>)> = net
        .params()
        .map(|p| {
            let mut values = p.values().to_vec();
            if p.name() == name {
                values[index] = value;
            }
            (p.name().to_string(), p.shape().to_vec(), values.iter().flat_map(|v| v.to_le_bytes()).collect())
        })
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .map(|(n, s, b)| {
            (n.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b).unwrap())
        })
        .collect();
    let meta = std::collections::HashMap::from([
        ("format".to_string(), cavenav_policy::CHECKPOINT_FORMAT.to_string()),
        ("config".to_string(), serde_json::to_string(&tiny()).unwrap()),
        ("normalization".to_string(), serde_json::to_string(net.normalization()).unwrap()),
    ]);
    safetensors::serialize(views, Some(meta)).unwrap()
}

#[test]
fn a_flipped_weight_bit_is_refused_by_the_checksum() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = saved(dir.path());
    let at = data_start(&bytes) + 17;
    bytes[at] ^= 0x04;
    std::fs::write(&path, &bytes).unwrap();
    let err = Checkpoint::load(&path).unwrap_err();
    assert!(matches!(err, CheckpointError::Checksum { .. }), "{err}");
    assert!(err.to_string().contains("tiny.safetensors") && err.to_string().contains("damaged"), "{err}");
    // The provenance is covered too.
    let (path, mut bytes) = saved(dir.path());
    let at = bytes.windows(6).position(|w| w == b"\"demo\"").unwrap();
    bytes[at + 2] = b'E';
    std::fs::write(&path, &bytes).unwrap();
    assert!(matches!(Checkpoint::load(&path), Err(CheckpointError::Checksum { .. })));
}

#[test]
fn non_finite_weights_are_refused_naming_the_tensor() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nan.safetensors");
    for value in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        std::fs::write(&path, with_value("head.0.weight", 7, value)).unwrap();
        let err = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(&err, CheckpointError::NonFinite { name, index: 7, .. } if name == "head.0.weight"), "{err}");
        assert!(err.to_string().contains("nan.safetensors"), "{err}");
    }
    std::fs::write(&path, with_value("head.0.weight", 7, 0.5)).unwrap();
    Checkpoint::load(&path).expect("a file without a checksum and finite weights loads");
}

#[test]
fn a_checkpoint_being_written_by_another_run_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.safetensors");
    let lock = CheckpointLock::acquire(&path).unwrap();
    let net = PolicyNet::init(&tiny(), 1).unwrap();
    let err = net.save(&path, &BTreeMap::new()).unwrap_err();
    assert!(matches!(err, CheckpointError::Locked { .. }), "{err}");
    assert!(!path.exists());
    net.save_locked(&lock, &BTreeMap::new()).unwrap();
    assert!(Checkpoint::load(&path).is_ok());
    // A temporary file a killed save left is removed by the next save.
    let stale = dir.path().join(".p.safetensors.tmp-123456");
    std::fs::write(&stale, vec![0u8; 4096]).unwrap();
    drop(lock);
    net.save(&path, &BTreeMap::new()).unwrap();
    assert!(!stale.exists());
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["p.safetensors"]);
}

#[test]
fn a_file_larger_than_any_checkpoint_is_refused_unread() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.safetensors");
    std::fs::File::create(&path).unwrap().set_len(cavenav_policy::MAX_CHECKPOINT_BYTES + 1).unwrap();
    let err = Checkpoint::load(&path).unwrap_err().to_string();
    assert!(err.contains("huge.safetensors") && err.contains("at most"), "{err}");
    assert!(cavenav_policy::MAX_CHECKPOINT_BYTES > 4 * MAX_PARAMS as u64);
}

/// The config fields as JSON values, arbitrary.
fn any_field() -> impl Strategy<Value = (String, serde_json::Value)> {
    let names = prop::sample::select(vec![
        "image_height",
        "image_width",
        "image_channels",
        "lidar_rays",
        "conv_filters",
        "conv_kernel",
        "conv_stride",
        "lidar_widths",
        "head_widths",
        "actions",
        "inputs",
        "input_shapes",
        "previous_action",
        "conv_padding",
    ]);
    let number =
        prop_oneof![any::<u64>().prop_map(serde_json::Value::from), (0u64..100).prop_map(serde_json::Value::from)];
    let list = prop::collection::vec(prop_oneof![any::<u64>(), 0u64..2000], 0..20).prop_map(|v| serde_json::json!(v));
    let value = prop_oneof![
        number,
        list,
        Just(serde_json::json!(["camera", "lidar", "beacon"])),
        Just(serde_json::json!({"beacon": {"kind": "vector", "shape": [4294967296u64, 4294967296u64]}})),
        Just(serde_json::json!("valid")),
        Just(serde_json::json!(true)),
    ];
    (names.prop_map(String::from), value)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_configs_never_panic(fields in prop::collection::vec(any_field(), 0..6)) {
        let object: serde_json::Map<String, serde_json::Value> = fields.into_iter().collect();
        if let Ok(config) = serde_json::from_value::<ModelConfig>(serde_json::Value::Object(object)) {
            if config.param_specs().is_ok() {
                prop_assert!(config.num_params().unwrap() <= MAX_PARAMS);
                prop_assert_eq!(config.actions, 3);
            }
            let _ = config.validate();
            let _ = config.flops_per_sample();
        }
    }

    #[test]
    fn every_flipped_bit_is_refused(bit in any::<usize>()) {
        let dir = tempfile::tempdir().unwrap();
        let (path, mut bytes) = saved(dir.path());
        let bit = bit % (bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        std::fs::write(&path, &bytes).unwrap();
        let err = Checkpoint::load(&path).unwrap_err();
        prop_assert!(err.to_string().contains("tiny.safetensors"), "{}", err);
    }

    #[test]
    fn truncated_extended_and_noisy_files_never_panic(
        cut in any::<usize>(), noise in prop::collection::vec(any::<u8>(), 0..64), at in any::<usize>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let (path, bytes) = saved(dir.path());
        let mut damaged = bytes[..cut % (bytes.len() + 1)].to_vec();
        let at = at % (damaged.len() + 1);
        damaged.splice(at..at, noise.iter().copied());
        std::fs::write(&path, &damaged).unwrap();
        match Checkpoint::load(&path) {
            Ok(_) => prop_assert_eq!(&damaged, &bytes, "only the intact file loads"),
            Err(e) => prop_assert!(e.to_string().contains("tiny.safetensors"), "{}", e),
        }
        std::fs::write(&path, &noise).unwrap();
        prop_assert!(Checkpoint::load(&path).is_err());
    }
}
