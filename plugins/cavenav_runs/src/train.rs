//! Behaviour cloning of datasets' (observation, action) pairs into a checkpoint.
//!
//! The model config's `inputs` (the paper's `camera` and `lidar` by default, or any feature a
//! sensor plugin recorded) are matched with the datasets' features (`ModelConfig::resolve`),
//! and each frame becomes the network's input through `cavenav_policy::InputLayout`, the same
//! code the policy driver uses ([`cavenav_train::Frames`]). The frames are split by episode
//! into training and validation sets and fed in seeded shuffled mini-batches to plain SGD.
//! After every epoch the checkpoint, a JSON of the per-epoch metrics and an SVG loss curve are
//! rewritten, so a run that stops (a non-finite loss, Ctrl-C) leaves its last good epoch.
//!
//! Randomness, all from the seed: weight initialisation (`PolicyNet::init`), the validation
//! split (`derive_seed(seed, Training, 0)`) and the order of epoch `e` (`derive_seed(seed,
//! Training, e)`, 1-based). The same datasets, seed and settings give a byte-identical
//! checkpoint.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use cavenav_core::{Action, FeatureSpec, Progress};
use cavenav_policy::{Checkpoint, CheckpointLock, ModelConfig, PolicyNet};
use cavenav_recorder::Dataset;
use cavenav_train::{train_epoch, EpochMetrics, EpochPlan, FrameCache, Frames, LrSchedule, Split, TrainError};

use crate::error::{bail, ensure, io, Error};
use crate::report::write_atomic;
use crate::{Context, Result};

/// A training run: the data, the network, the optimiser, the output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainSpec {
    /// Dataset directories (written by `collect`); their sensors must agree.
    pub data: Vec<PathBuf>,
    /// Network: `paper` (the authors'), `fast` (stride-2 convolutions and the previous action
    /// as an input, 13x fewer FLOPs), or the path of a TOML or JSON `ModelConfig` (missing
    /// fields take the paper's values). `None`: `paper`, or the config of `init`.
    pub model_config: Option<String>,
    /// Start from this checkpoint's weights instead of a fresh initialisation (fine-tuning, as
    /// in DAgger's later rounds).
    pub init: Option<PathBuf>,
    /// Passes over the training set.
    pub epochs: usize,
    /// Frames of each epoch: the first N of that epoch's shuffle of the training set, so that
    /// every epoch draws a fresh sample (`None`: all of them).
    pub epoch_samples: Option<usize>,
    /// Samples per SGD step (the paper: 1).
    pub batch: usize,
    /// SGD learning rate (the paper: 0.01).
    pub lr: f32,
    /// How the learning rate moves over the run's steps (the paper: constant).
    pub lr_schedule: LrSchedule,
    /// Weight of each action class (forward, left, right) in the cross-entropy (empty: all 1).
    pub class_weights: Vec<f32>,
    /// Seed of the initial weights, the validation split and the shuffles.
    pub seed: u64,
    /// Share of the episodes held out for validation, in [0, 1).
    pub val: f64,
    /// Checkpoint to write (safetensors); beside it, `FILE.svg` gets the loss curve and
    /// `FILE.metrics.json` the per-epoch metrics.
    pub out: PathBuf,
}

impl Default for TrainSpec {
    fn default() -> Self {
        Self {
            data: Vec::new(),
            model_config: None,
            init: None,
            epochs: 10,
            epoch_samples: None,
            batch: 1,
            lr: 0.01,
            lr_schedule: LrSchedule::Constant,
            class_weights: Vec::new(),
            seed: 0,
            val: 0.1,
            out: PathBuf::from("model.safetensors"),
        }
    }
}

/// What a training run wrote and measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TrainReport {
    /// The checkpoint (the last epoch's weights).
    pub checkpoint: PathBuf,
    /// The loss curve (SVG; written only with the `plots` feature).
    pub plot: PathBuf,
    /// The per-epoch metrics (JSON).
    pub metrics_file: PathBuf,
    /// The network's config name.
    pub model: String,
    /// Frames loaded, and how they were split.
    pub frames: usize,
    /// Training frames.
    pub train_frames: usize,
    /// Validation frames.
    pub val_frames: usize,
    /// Per epoch, in order.
    pub epochs: Vec<EpochMetrics>,
    /// The provenance saved in the checkpoint's metadata.
    pub provenance: BTreeMap<String, String>,
}

/// Trains as `spec` says and writes the checkpoint, its metrics and its loss curve.
pub fn train(spec: &TrainSpec, progress: &dyn Progress) -> Result<TrainReport> {
    train_cached(spec, &mut FrameCache::default(), progress)
}

/// [`train`], reading the data through `cache`: a run on the data of the previous one, grown
/// by appended episodes, reads only those (the pipeline's DAgger rounds).
pub fn train_cached(spec: &TrainSpec, cache: &mut FrameCache, progress: &dyn Progress) -> Result<TrainReport> {
    ensure!(spec.epochs >= 1, "epochs must be at least 1");
    ensure!(spec.batch >= 1, "batch must be at least 1");
    ensure!(spec.epoch_samples != Some(0), "epoch samples must be at least 1");
    check_lr("lr", spec.lr)?;
    check_class_weights(&spec.class_weights)?;
    ensure!((0.0..1.0).contains(&spec.val), "val must be in [0, 1) (a share of the episodes), not {}", spec.val);
    let outputs = Outputs::new(&spec.out)?;
    // One writer per checkpoint: a second `train` into the same file is refused, not raced.
    let lock = CheckpointLock::acquire(&spec.out)?;
    check_distinct(&spec.data)?;
    let init = spec
        .init
        .as_deref()
        .map(|path| Checkpoint::load(path).with_context(|| format!("init {}", path.display())))
        .transpose()?
        .map(|c| c.net);
    let config = match (&spec.model_config, &init) {
        (Some(arg), _) => load_model_config(arg)?,
        (None, Some(net)) => net.config().clone(),
        (None, None) => ModelConfig::paper(),
    };
    let datasets = spec.data.iter().map(|dir| open_dataset(dir)).collect::<Result<Vec<_>>>()?;
    let mut resolved: Option<(ModelConfig, Vec<FeatureSpec>)> = None;
    for dataset in &datasets {
        ensure!(
            !dataset.is_empty(),
            "dataset {} has no episodes: record some with `cavenav collect`",
            dataset.dir().display()
        );
        let these = check_dataset_fits(dataset, &config, spec.model_config.as_deref())?;
        match &resolved {
            Some(first) if *first != these => bail!(
                "dataset {} declares the inputs {:?}, the first dataset {:?}: they cannot be mixed",
                dataset.dir().display(),
                these.1,
                first.1
            ),
            _ => resolved = Some(these),
        }
    }
    let (config, specs) = resolved.context("no data given: name at least one dataset")?;
    if let (Some(arg), Some(net)) = (&spec.model_config, &init) {
        ensure!(
            &config == net.config(),
            "model config `{arg}` is not the config of the init checkpoint (`{}`); leave the model config out to keep it",
            net.config().name
        );
    }
    let mut net = match init {
        Some(net) => {
            ensure!(
                net.inputs().specs() == specs.as_slice(),
                "the init checkpoint reads its inputs as {:?} but the data declare {specs:?}",
                net.inputs().specs()
            );
            net
        }
        None => {
            let mut net = PolicyNet::init(&config, spec.seed)?;
            net.set_inputs(&specs)?;
            net
        }
    };
    let frames = cache.load(&datasets, net.inputs(), progress)?;
    let split = Split::by_episode(frames, spec.val, spec.seed);
    if spec.val > 0.0 && split.val_episodes == 0 {
        progress.warn("one episode only: no validation set");
    }
    ensure!(!split.train.is_empty(), "no training frames in {}", data_list(&spec.data));
    progress.note(&format!(
        "{}: {} episodes, {} frames ({} training frames, {} validation frames in {} episodes); model `{}`, {} parameters",
        data_list(&spec.data),
        frames.episodes().len(),
        frames.len(),
        split.train.len(),
        split.val.len(),
        split.val_episodes,
        config.name,
        config.num_params()?,
    ));
    let mut trainer =
        Trainer { spec, frames, split: &split, outputs: &outputs, lock: &lock, history: Vec::new(), curve: Vec::new() };
    for epoch in 1..=spec.epochs {
        trainer.epoch(&mut net, epoch, progress)?;
    }
    progress.note(&format!(
        "wrote {}, {} and {}",
        outputs.checkpoint.display(),
        outputs.plot.display(),
        outputs.metrics.display()
    ));
    Ok(TrainReport {
        checkpoint: outputs.checkpoint.clone(),
        plot: outputs.plot.clone(),
        metrics_file: outputs.metrics.clone(),
        model: config.name.clone(),
        frames: frames.len(),
        train_frames: split.train.len(),
        val_frames: split.val.len(),
        provenance: trainer.provenance(),
        epochs: trainer.history,
    })
}

/// A learning rate must be a positive number.
pub(crate) fn check_lr(name: &str, lr: f32) -> Result<()> {
    ensure!(lr.is_finite() && lr > 0.0, "{name} must be a positive number, not {lr}");
    Ok(())
}

/// Class weights: none, or one positive number per action (forward, left, right), as training
/// checks them.
pub(crate) fn check_class_weights(weights: &[f32]) -> Result<()> {
    cavenav_policy::check_class_weights(weights, Action::ALL.len()).map_err(|_| {
        Error::Invalid(format!("class weights must be three positive numbers (forward,left,right), not {weights:?}"))
    })
}

/// The same dataset named twice would train on its own validation episodes (each copy splits
/// on its own): refused, whatever the spelling of the paths.
fn check_distinct(dirs: &[PathBuf]) -> Result<()> {
    let mut seen: Vec<(PathBuf, &PathBuf)> = Vec::new();
    for dir in dirs {
        let real = dir.canonicalize().unwrap_or_else(|_| dir.clone());
        if let Some((_, first)) = seen.iter().find(|(r, _)| *r == real) {
            bail!("dataset {} is named twice (also as {}): give each dataset once", dir.display(), first.display());
        }
        seen.push((real, dir));
    }
    Ok(())
}

/// The dataset directories, comma-separated.
fn data_list(dirs: &[PathBuf]) -> String {
    dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(",")
}

/// Where a run writes: the checkpoint and, beside it, the plot and the metrics.
struct Outputs {
    checkpoint: PathBuf,
    plot: PathBuf,
    metrics: PathBuf,
}

impl Outputs {
    /// The paths for checkpoint `out`, checked writable before any training starts.
    fn new(out: &Path) -> Result<Self> {
        let name = out
            .file_name()
            .with_context(|| format!("output {} names no file", out.display()))?
            .to_string_lossy()
            .into_owned();
        ensure!(!out.is_dir(), "output {} is a directory; give a file name", out.display());
        let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io(format!(
            "output {}: cannot create directory {}",
            out.display(),
            dir.display()
        )))?;
        let probe = dir.join(format!(".{name}.probe-{}", std::process::id()));
        std::fs::write(&probe, b"").map_err(io(format!(
            "output {}: cannot write in {}",
            out.display(),
            dir.display()
        )))?;
        let _ = std::fs::remove_file(&probe);
        Ok(Self {
            checkpoint: out.to_path_buf(),
            plot: out.with_extension("svg"),
            metrics: out.with_extension("metrics.json"),
        })
    }
}

/// A built-in config (`paper`, `fast`), or a ModelConfig read from a TOML or JSON file (by
/// extension; TOML otherwise).
pub fn load_model_config(arg: &str) -> Result<ModelConfig> {
    if let Some(config) = ModelConfig::builtin(arg) {
        return Ok(config);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!("no model config `{arg}`: give `paper`, `fast` or the path of a TOML or JSON file");
    }
    let text = cavenav_core::read_capped_to_string(path, MAX_MODEL_CONFIG_BYTES)
        .with_context(|| format!("cannot read model config {}", path.display()))?;
    let mut config: ModelConfig = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).with_context(|| format!("reading model config {}", path.display()))?
    } else {
        toml::from_str(&text).with_context(|| format!("reading model config {}", path.display()))?
    };
    if config.name == ModelConfig::paper().name && config != ModelConfig::paper() {
        // Unnamed: the paper's default name would mislabel a different network.
        config.name = path.file_stem().map_or_else(|| arg.to_string(), |s| s.to_string_lossy().into_owned());
    }
    config.validate().with_context(|| format!("model config {}", path.display()))?;
    Ok(config)
}

/// Opens the dataset at `dir`, saying plainly when there is none.
fn open_dataset(dir: &Path) -> Result<Dataset> {
    ensure!(dir.is_dir(), "data {}: no such directory", dir.display());
    ensure!(
        dir.join("meta/info.json").is_file(),
        "data {} is not a dataset (no meta/info.json): record one with `cavenav collect`",
        dir.display()
    );
    Dataset::open(dir).with_context(|| format!("opening dataset {}", dir.display()))
}

/// Largest model config file read (a config is a few hundred bytes).
const MAX_MODEL_CONFIG_BYTES: u64 = 1 << 20;

/// How errors name a model config: by the file it came from, if any, else by its name.
fn config_label(config: &ModelConfig, arg: Option<&str>) -> String {
    match arg.filter(|a| ModelConfig::builtin(a).is_none()) {
        Some(file) => format!("model config {file} (`{}`)", config.name),
        None => format!("model config `{}`", config.name),
    }
}

/// Matches the model config's inputs with the dataset's features (see
/// `ModelConfig::resolve`); returns the config with their shapes and the inputs' specs.
fn check_dataset_fits(
    dataset: &Dataset,
    config: &ModelConfig,
    arg: Option<&str>,
) -> Result<(ModelConfig, Vec<FeatureSpec>)> {
    config
        .resolve(&dataset.info().observations)
        .with_context(|| format!("{} cannot read dataset {}", config_label(config, arg), dataset.dir().display()))
}

/// The contents of `FILE.metrics.json`.
#[derive(Serialize)]
struct MetricsFile<'a> {
    checkpoint: String,
    provenance: &'a BTreeMap<String, String>,
    epochs: &'a [EpochMetrics],
}

/// The training loop's state across epochs.
struct Trainer<'a> {
    spec: &'a TrainSpec,
    frames: &'a Frames,
    split: &'a Split,
    outputs: &'a Outputs,
    lock: &'a CheckpointLock,
    history: Vec<EpochMetrics>,
    /// (fractional epoch, mean loss of a window of steps) for the plot.
    curve: Vec<(f64, f64)>,
}

impl Trainer<'_> {
    /// One pass over the shuffled training set (its first `epoch_samples`), then validation,
    /// checkpoint, metrics and plot.
    fn epoch(&mut self, net: &mut PolicyNet, epoch: usize, progress: &dyn Progress) -> Result<()> {
        let spec = self.spec;
        let plan = EpochPlan {
            epoch,
            epochs: spec.epochs,
            batch: spec.batch,
            lr: spec.lr,
            schedule: spec.lr_schedule,
            class_weights: spec.class_weights.clone(),
            samples: spec.epoch_samples,
            seed: spec.seed,
        };
        let started = Instant::now();
        let metrics = train_epoch(net, self.frames, self.split, &plan, &mut self.curve, progress)
            .map_err(|e| self.stopped(epoch, e))?;
        let seconds = started.elapsed().as_secs_f64();
        let samples = spec.epoch_samples.map_or(self.split.train.len(), |n| n.min(self.split.train.len()));
        let val_text = match (metrics.val_loss, metrics.val_accuracy) {
            (Some(l), Some(a)) => format!("val loss {l:.4} acc {:.1}%", 100.0 * a),
            _ => "no validation set".into(),
        };
        progress.note(&format!(
            "epoch {epoch}/{}: train loss {:.4} acc {:.1}%, {val_text} ({:.0} samples/s)",
            spec.epochs,
            metrics.train_loss,
            100.0 * metrics.train_accuracy,
            samples as f64 / seconds.max(1e-9)
        ));
        self.history.push(metrics);
        self.write_outputs(net)
    }

    /// The provenance saved in the checkpoint and the metrics file. No clock, no host: the
    /// same run gives the same bytes.
    fn provenance(&self) -> BTreeMap<String, String> {
        let (spec, frames, split) = (self.spec, self.frames, self.split);
        let last = self.history.last();
        let mut p = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            p.insert(k.to_string(), v);
        };
        put("dataset", data_list(&spec.data));
        if let Some(init) = &spec.init {
            put("init", init.display().to_string());
        }
        put("dataset_episodes", frames.episodes().len().to_string());
        put("dataset_frames", frames.len().to_string());
        put("dataset_episodes_skipped", frames.skipped.to_string());
        put("train_frames", split.train.len().to_string());
        put("val_frames", split.val.len().to_string());
        put("val_episodes", split.val_episodes.to_string());
        put("val_fraction", spec.val.to_string());
        put("epochs", self.history.len().to_string());
        put("epochs_planned", spec.epochs.to_string());
        if let Some(n) = spec.epoch_samples {
            put("epoch_samples", n.to_string());
        }
        put("batch", spec.batch.to_string());
        if spec.lr_schedule != LrSchedule::Constant {
            put("lr_schedule", spec.lr_schedule.name().to_string());
        }
        put("lr", spec.lr.to_string());
        if !spec.class_weights.is_empty() {
            put("class_weights", format!("{:?}", spec.class_weights));
        }
        put("seed", spec.seed.to_string());
        put("trainer", format!("cavenav {}", env!("CARGO_PKG_VERSION")));
        if let Some(m) = last {
            put("train_loss", m.train_loss.to_string());
            if let Some(v) = m.val_loss {
                put("val_loss", v.to_string());
            }
        }
        p
    }

    fn write_outputs(&self, net: &PolicyNet) -> Result<()> {
        let provenance = self.provenance();
        net.save_locked(self.lock, &provenance)?;
        let metrics = MetricsFile {
            checkpoint: self.outputs.checkpoint.display().to_string(),
            provenance: &provenance,
            epochs: &self.history,
        };
        let mut json = serde_json::to_string_pretty(&metrics)?;
        json.push('\n');
        write_atomic(&self.outputs.metrics, json.as_bytes())?;
        #[cfg(feature = "plots")]
        plot_losses(&self.outputs.plot, &self.curve, &self.history)?;
        Ok(())
    }

    /// Why training stopped in `epoch`, and which checkpoint is kept.
    fn stopped(&self, epoch: usize, error: TrainError) -> Error {
        let kept = match self.history.len() {
            0 => "no checkpoint of this run was written".to_string(),
            n => format!("the checkpoint of epoch {n} is kept in {}", self.outputs.checkpoint.display()),
        };
        match error {
            TrainError::NonFiniteLoss { .. } | TrainError::NonFiniteParameter { .. } => Error::Invalid(format!(
                "training stopped in epoch {epoch}: {error}; {kept} (try a smaller learning rate, `lr`)"
            )),
            other => Error::Train(other).within(format!("epoch {epoch}")),
        }
    }
}

#[cfg(feature = "plots")]
/// Draws the loss curves as SVG: training loss per window of steps, and per epoch the training
/// and validation loss.
fn plot_losses(path: &Path, curve: &[(f64, f64)], history: &[EpochMetrics]) -> Result<()> {
    use plotters::prelude::*;
    let fail = |e: &dyn std::fmt::Display| Error::Format(format!("drawing the loss curve {}: {e}", path.display()));
    let train: Vec<(f64, f64)> = history.iter().map(|m| (m.epoch as f64, m.train_loss)).collect();
    let val: Vec<(f64, f64)> = history.iter().filter_map(|m| Some((m.epoch as f64, m.val_loss?))).collect();
    let top = curve.iter().chain(&train).chain(&val).map(|p| p.1).fold(0.0f64, f64::max);
    let top = if top.is_finite() && top > 0.0 { top * 1.05 } else { 1.0 };
    let epochs = history.len().max(1) as f64;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("training loss", ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(0.0..epochs, 0.0..top)
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("epoch")
            .y_desc("cross-entropy")
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .draw()
            .map_err(|e| fail(&e))?;
        let steps_colour = BLUE.mix(0.35);
        chart
            .draw_series(LineSeries::new(curve.iter().copied(), steps_colour))
            .map_err(|e| fail(&e))?
            .label("train (steps)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], steps_colour));
        for (points, colour, name) in [(&train, BLUE, "train (epoch)"), (&val, RED, "validation")] {
            chart
                .draw_series(LineSeries::new(points.iter().copied(), colour.stroke_width(2)))
                .map_err(|e| fail(&e))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled()))).map_err(|e| fail(&e))?;
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_atomic(path, svg.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_config_files_are_read_and_named() {
        let dir = tempfile::tempdir().unwrap();
        let toml_path = dir.path().join("tiny.toml");
        std::fs::write(&toml_path, "conv_filters = [2]\nconv_stride = 4\nhead_widths = [4]\n").unwrap();
        let c = load_model_config(toml_path.to_str().unwrap()).unwrap();
        assert_eq!((c.name.as_str(), c.conv_filters.as_slice(), c.image_height), ("tiny", &[2][..], 64));
        let json_path = dir.path().join("net.json");
        std::fs::write(&json_path, r#"{"name": "n", "lidar_widths": [3]}"#).unwrap();
        assert_eq!(load_model_config(json_path.to_str().unwrap()).unwrap().lidar_widths, [3]);
        std::fs::write(&json_path, r#"{"wheels": 4}"#).unwrap();
        let err = format!("{:#}", load_model_config(json_path.to_str().unwrap()).unwrap_err());
        assert!(err.contains("wheels") && err.contains("net.json"), "{err}");
        let err = format!("{:#}", load_model_config("nope.toml").unwrap_err());
        assert!(err.contains("nope.toml") && err.contains("paper"), "{err}");
    }

    #[cfg(feature = "plots")]
    #[test]
    fn plot_is_an_svg_with_every_series() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.svg");
        let m = |epoch, train_loss, val_loss| EpochMetrics {
            epoch,
            steps: 2,
            train_loss,
            train_accuracy: 0.5,
            val_loss,
            val_accuracy: val_loss.map(|_| 0.5),
        };
        plot_losses(
            &path,
            &[(0.5, 1.2), (1.0, 1.0), (1.5, 0.8), (2.0, 0.7)],
            &[m(1, 1.1, Some(1.0)), m(2, 0.75, Some(0.9))],
        )
        .unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("validation") && svg.contains("epoch"), "{svg}");
    }
}
