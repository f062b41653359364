//! `cavenav train`: behaviour cloning of a dataset's (observation, action) pairs.
//!
//! The model config's `inputs` (the paper's `camera` and `lidar` by default, or any feature a
//! sensor plugin recorded) are matched with the dataset's features (`ModelConfig::resolve`),
//! and each frame becomes the network's input through `cavenav_policy::InputLayout`, the same
//! code the policy driver uses. The frames are held in memory that way (u8 images as recorded,
//! vector features scaled once), split by episode into training and validation sets, and fed in seeded shuffled mini-batches to plain
//! SGD. After every epoch the checkpoint, a JSON of the per-epoch metrics and an SVG loss curve
//! are rewritten, so a run that stops (a non-finite loss, Ctrl-C) leaves its last good epoch.
//!
//! Randomness, all from `--seed`: weight initialisation (`PolicyNet::init`), the validation
//! split (`derive_seed(seed, Training, 0)`) and the order of epoch `e` (`derive_seed(seed,
//! Training, e)`, 1-based). The same dataset, seed and flags give a byte-identical checkpoint.

use anyhow::{Context, Result, anyhow, bail, ensure};
use clap::{Args, ValueEnum};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use cavenav_core::{Action, FeatureSpec, SeedStream, derive_seed};
use cavenav_policy::{InputBatch, InputRows, ModelConfig, PolicyError, PolicyNet, TrainConfig};
use cavenav_recorder::Dataset;

use super::frames::{FrameCache, Frames};
use super::progress;
use crate::report::write_atomic;

/// Samples per forward pass when measuring the validation set.
const EVAL_BATCH: usize = 64;
/// Points per epoch of the per-step curve in the plot (steps are averaged in windows).
const CURVE_POINTS_PER_EPOCH: usize = 200;

/// Arguments of `cavenav train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset directory (written by `cavenav collect`). Repeat it to train on several at once
    /// (e.g. the expert's demonstrations and DAgger data); their sensors must agree.
    #[arg(long, value_name = "DIR", required = true)]
    pub data: Vec<PathBuf>,
    /// Network: `paper` (the authors'), `fast` (stride-2 convolutions and the previous action as
    /// an input, 13x fewer FLOPs), or the path of a TOML or JSON ModelConfig (missing fields take
    /// the paper's values). Default: `paper`, or the config of `--init`.
    #[arg(long, value_name = "NAME|FILE")]
    pub model_config: Option<String>,
    /// Start from this checkpoint's weights instead of a fresh initialisation (fine-tuning, as
    /// in DAgger's later rounds).
    #[arg(long, value_name = "FILE")]
    pub init: Option<PathBuf>,
    /// Passes over the training set.
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// Frames of each epoch: the first N of that epoch's shuffle of the training set, so
    /// that every epoch draws a fresh sample (default: all of them).
    #[arg(long, value_name = "N")]
    pub epoch_samples: Option<usize>,
    /// Samples per SGD step (the paper: 1).
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// SGD learning rate (the paper: 0.01).
    #[arg(long, default_value_t = 0.01)]
    pub lr: f32,
    /// How the learning rate moves over the run's steps (the paper: constant).
    #[arg(long, value_enum, default_value_t = LrSchedule::Constant)]
    pub lr_schedule: LrSchedule,
    /// Weight of each action class (forward,left,right) in the cross-entropy, e.g. `1,2,2` to
    /// count a missed turn twice (default: all 1, as the paper).
    #[arg(long, value_name = "F,L,R", value_delimiter = ',')]
    pub class_weights: Vec<f32>,
    /// Seed of the initial weights, the validation split and the shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Share of the EPISODES held out for validation, in [0, 1).
    #[arg(long, default_value_t = 0.1)]
    pub val: f64,
    /// Checkpoint to write (safetensors); `FILE` with extension `.svg` gets the loss curve and
    /// `.metrics.json` the per-epoch metrics.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// How the learning rate moves over a run of `cavenav train`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// `--lr` at every step.
    Constant,
    /// From `--lr` down to 0 along half a cosine, over all the run's steps.
    Cosine,
}

impl LrSchedule {
    /// The learning rate of step `step` (0-based) of `total`, from base rate `lr`.
    pub fn at(self, lr: f32, step: usize, total: usize) -> f32 {
        match self {
            Self::Constant => lr,
            Self::Cosine => {
                let t = step as f64 / total.max(1) as f64;
                (f64::from(lr) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())) as f32
            }
        }
    }

    /// Its name, as the flag spells it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Cosine => "cosine",
        }
    }
}

/// Runs `cavenav train`.
pub fn run(args: TrainArgs) -> Result<()> {
    run_cached(args, &mut FrameCache::default())
}

/// [`run`], reading the data through `cache`: a run on the data of the previous one, grown by
/// appended episodes, reads only those (the pipeline's DAgger rounds).
pub fn run_cached(args: TrainArgs, cache: &mut FrameCache) -> Result<()> {
    ensure!(args.epochs >= 1, "--epochs must be at least 1");
    ensure!(args.batch >= 1, "--batch must be at least 1");
    ensure!(args.epoch_samples != Some(0), "--epoch-samples must be at least 1");
    check_lr("--lr", args.lr)?;
    check_class_weights(&args.class_weights)?;
    ensure!(
        (0.0..1.0).contains(&args.val),
        "--val must be in [0, 1) (a share of the episodes), not {}",
        args.val
    );
    let outputs = Outputs::new(&args.out)?;
    let init = args
        .init
        .as_deref()
        .map(|path| cavenav_policy::Checkpoint::load(path).with_context(|| format!("--init {}", path.display())))
        .transpose()?
        .map(|c| c.net);
    let config = match (&args.model_config, &init) {
        (Some(arg), _) => load_model_config(arg)?,
        (None, Some(net)) => net.config().clone(),
        (None, None) => ModelConfig::paper(),
    };
    let datasets = args.data.iter().map(|dir| open_dataset(dir)).collect::<Result<Vec<_>>>()?;
    let mut resolved: Option<(ModelConfig, Vec<FeatureSpec>)> = None;
    for dataset in &datasets {
        ensure!(
            !dataset.is_empty(),
            "dataset {} has no episodes: record some with `cavenav collect`",
            dataset.dir().display()
        );
        let these = check_dataset_fits(dataset, &config)?;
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
    let (config, specs) = resolved.context("no --data given")?;
    if let (Some(arg), Some(net)) = (&args.model_config, &init) {
        ensure!(
            &config == net.config(),
            "--model-config `{arg}` is not the config of --init (`{}`); leave --model-config out to keep it",
            net.config().name
        );
    }
    let mut net = match init {
        Some(net) => {
            ensure!(
                net.inputs().specs() == specs.as_slice(),
                "--init reads its inputs as {:?} but the data declare {specs:?}",
                net.inputs().specs()
            );
            net
        }
        None => {
            let mut net = PolicyNet::init(&config, args.seed)?;
            net.set_inputs(&specs)?;
            net
        }
    };
    let frames = cache.load(&datasets, net.inputs())?;
    let split = Split::by_episode(frames, args.val, args.seed);
    ensure!(!split.train.is_empty(), "no training frames in {}", data_list(&args.data));
    eprintln!(
        "{}: {} episodes, {} frames ({} training frames, {} validation frames in {} episodes); model `{}`, {} parameters",
        data_list(&args.data),
        frames.episodes().len(),
        frames.len(),
        split.train.len(),
        split.val.len(),
        split.val_episodes,
        config.name,
        config.num_params()?,
    );

    let mut trainer = Trainer {
        args: &args,
        frames,
        split: &split,
        outputs: &outputs,
        history: Vec::new(),
        curve: Vec::new(),
    };
    for epoch in 1..=args.epochs {
        trainer.epoch(&mut net, epoch)?;
    }
    eprintln!(
        "wrote {}, {} and {}",
        outputs.checkpoint.display(),
        outputs.plot.display(),
        outputs.metrics.display()
    );
    Ok(())
}

/// A learning rate flag must be a positive number.
pub(crate) fn check_lr(flag: &str, lr: f32) -> Result<()> {
    ensure!(lr.is_finite() && lr > 0.0, "{flag} must be a positive number, not {lr}");
    Ok(())
}

/// `--class-weights`: none, or one positive number per action (forward, left, right), as
/// training checks them.
pub(crate) fn check_class_weights(weights: &[f32]) -> Result<()> {
    cavenav_policy::check_class_weights(weights, Action::ALL.len())
        .map_err(|_| anyhow!("--class-weights must be three positive numbers (forward,left,right), not {weights:?}"))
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
            .with_context(|| format!("--out {} names no file", out.display()))?
            .to_string_lossy()
            .into_owned();
        ensure!(
            !out.is_dir(),
            "--out {} is a directory; give a file name",
            out.display()
        );
        let dir = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--out {}: cannot create directory {}", out.display(), dir.display()))?;
        let probe = dir.join(format!(".{name}.probe-{}", std::process::id()));
        std::fs::write(&probe, b"")
            .with_context(|| format!("--out {}: cannot write in {}", out.display(), dir.display()))?;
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
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("no model config `{arg}`: give `paper`, `fast` or the path of a TOML or JSON file"))?;
    let mut config: ModelConfig = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).with_context(|| format!("reading model config {}", path.display()))?
    } else {
        toml::from_str(&text).with_context(|| format!("reading model config {}", path.display()))?
    };
    if config.name == ModelConfig::paper().name && config != ModelConfig::paper() {
        // Unnamed: the paper's default name would mislabel a different network.
        config.name = path
            .file_stem()
            .map_or_else(|| arg.to_string(), |s| s.to_string_lossy().into_owned());
    }
    config
        .validate()
        .with_context(|| format!("model config {}", path.display()))?;
    Ok(config)
}

/// Opens the dataset at `dir`, saying plainly when there is none.
fn open_dataset(dir: &Path) -> Result<Dataset> {
    ensure!(dir.is_dir(), "--data {}: no such directory", dir.display());
    ensure!(
        dir.join("meta/info.json").is_file(),
        "--data {} is not a dataset (no meta/info.json): record one with `cavenav collect`",
        dir.display()
    );
    Dataset::open(dir).with_context(|| format!("opening dataset {}", dir.display()))
}

/// Matches the model config's inputs with the dataset's features (see
/// `ModelConfig::resolve`); returns the config with their shapes and the inputs' specs.
fn check_dataset_fits(dataset: &Dataset, config: &ModelConfig) -> Result<(ModelConfig, Vec<FeatureSpec>)> {
    config
        .resolve(&dataset.info().observations)
        .with_context(|| format!("model config `{}` cannot read dataset {}", config.name, dataset.dir().display()))
}

/// Frame indices of the training and validation sets.
struct Split {
    train: Vec<usize>,
    val: Vec<usize>,
    val_episodes: usize,
}

impl Split {
    /// Holds out `round(fraction * episodes)` whole episodes (at least one when `fraction > 0`,
    /// never all of them), chosen by a ChaCha shuffle seeded from `seed`.
    fn by_episode(frames: &Frames, fraction: f64, seed: u64) -> Self {
        let mut episodes = frames.episodes();
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedStream::Training, 0));
        episodes.shuffle(&mut rng);
        let mut held = (episodes.len() as f64 * fraction).round() as usize;
        if fraction > 0.0 {
            held = held.max(1);
        }
        held = held.min(episodes.len().saturating_sub(1));
        if fraction > 0.0 && held == 0 {
            eprintln!("warning: one episode only: no validation set");
        }
        let val_set: BTreeSet<u64> = episodes[..held].iter().copied().collect();
        let (val, train) = (0..frames.len()).partition(|&i| val_set.contains(&frames.episode_of[i]));
        Self {
            train,
            val,
            val_episodes: held,
        }
    }
}

/// Reusable buffers of one mini-batch.
struct Batch {
    rows: InputRows,
    labels: Vec<usize>,
}

impl Batch {
    /// Empty buffers for the frames' layout.
    fn for_frames(frames: &Frames) -> Self {
        Self { rows: frames.rows.empty_like(), labels: Vec::new() }
    }

    fn fill(&mut self, frames: &Frames, indices: &[usize]) {
        self.rows.clear();
        self.labels.clear();
        for &i in indices {
            // Indices come from the split of these frames, so every one exists.
            self.rows.push_sample_of(&frames.rows, i);
            self.labels.push(usize::from(frames.labels[i]));
        }
    }

    fn input(&self) -> InputBatch<'_> {
        self.rows.batch()
    }
}

/// What one epoch measured.
#[derive(Clone, Debug, Serialize)]
struct EpochMetrics {
    epoch: usize,
    steps: usize,
    /// Mean cross-entropy of the training batches, each before its update.
    train_loss: f64,
    /// Share of training samples predicted right, each before its batch's update.
    train_accuracy: f64,
    /// Mean cross-entropy on the validation set after the epoch (none without one).
    val_loss: Option<f64>,
    /// Share of validation samples predicted right after the epoch.
    val_accuracy: Option<f64>,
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
    args: &'a TrainArgs,
    frames: &'a Frames,
    split: &'a Split,
    outputs: &'a Outputs,
    history: Vec<EpochMetrics>,
    /// (fractional epoch, mean loss of a window of steps) for the plot.
    curve: Vec<(f64, f64)>,
}

impl Trainer<'_> {
    /// One pass over the shuffled training set (its first `--epoch-samples`), then validation,
    /// checkpoint, metrics and plot.
    fn epoch(&mut self, net: &mut PolicyNet, epoch: usize) -> Result<()> {
        let args = self.args;
        let mut order = self.split.train.clone();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(
            args.seed,
            SeedStream::Training,
            epoch as u64,
        )));
        order.truncate(args.epoch_samples.unwrap_or(usize::MAX));
        let steps = order.len().div_ceil(args.batch);
        let window = steps.div_ceil(CURVE_POINTS_PER_EPOCH);
        let bar = progress(steps as u64, &format!("epoch {epoch}"));
        let started = Instant::now();
        let mut optimiser = TrainConfig { learning_rate: args.lr, class_weights: args.class_weights.clone() };
        let total_steps = steps * args.epochs;
        let (mut batch, mut loss_sum, mut correct, mut seen) = (Batch::for_frames(self.frames), 0.0f64, 0usize, 0usize);
        let mut window_sum = (0.0f64, 0usize);
        for (step, indices) in order.chunks(args.batch).enumerate() {
            batch.fill(self.frames, indices);
            optimiser.learning_rate = args.lr_schedule.at(args.lr, (epoch - 1) * steps + step, total_steps);
            let stats = net.train_step(&batch.input(), &batch.labels, &optimiser).map_err(|e| {
                bar.abandon();
                self.stopped(epoch, step + 1, e)
            })?;
            loss_sum += f64::from(stats.loss) * stats.samples as f64;
            correct += stats.correct;
            seen += stats.samples;
            window_sum = (window_sum.0 + f64::from(stats.loss), window_sum.1 + 1);
            if window_sum.1 == window || step + 1 == steps {
                let x = (epoch - 1) as f64 + (step + 1) as f64 / steps as f64;
                self.curve.push((x, window_sum.0 / window_sum.1 as f64));
                window_sum = (0.0, 0);
            }
            bar.inc(1);
            if step % 16 == 0 {
                bar.set_message(format!("loss {:.4}", loss_sum / seen as f64));
            }
        }
        bar.finish_and_clear();
        let seconds = started.elapsed().as_secs_f64();
        if let Some(p) = net.params().find(|p| p.values().iter().any(|v| !v.is_finite())) {
            bail!(self.stopped_message(epoch, &format!("parameter `{}` became non-finite", p.name())));
        }
        let (val_loss, val_accuracy) = match validate(net, self.frames, &self.split.val)? {
            Some((loss, accuracy)) => (Some(loss), Some(accuracy)),
            None => (None, None),
        };
        let metrics = EpochMetrics {
            epoch,
            steps,
            train_loss: loss_sum / order.len() as f64,
            train_accuracy: correct as f64 / order.len() as f64,
            val_loss,
            val_accuracy,
        };
        let val_text = match (val_loss, val_accuracy) {
            (Some(l), Some(a)) => format!("val loss {l:.4} acc {:.1}%", 100.0 * a),
            _ => "no validation set".into(),
        };
        eprintln!(
            "epoch {epoch}/{}: train loss {:.4} acc {:.1}%, {val_text} ({:.0} samples/s)",
            args.epochs,
            metrics.train_loss,
            100.0 * metrics.train_accuracy,
            order.len() as f64 / seconds.max(1e-9)
        );
        self.history.push(metrics);
        self.write_outputs(net)
    }

    /// The provenance saved in the checkpoint and the metrics file. No clock, no host: the
    /// same run gives the same bytes.
    fn provenance(&self) -> BTreeMap<String, String> {
        let (args, frames, split) = (self.args, self.frames, self.split);
        let last = self.history.last();
        let mut p = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            p.insert(k.to_string(), v);
        };
        put("dataset", data_list(&args.data));
        if let Some(init) = &args.init {
            put("init", init.display().to_string());
        }
        put("dataset_episodes", frames.episodes().len().to_string());
        put("dataset_frames", frames.len().to_string());
        put("dataset_episodes_skipped", frames.skipped.to_string());
        put("train_frames", split.train.len().to_string());
        put("val_frames", split.val.len().to_string());
        put("val_episodes", split.val_episodes.to_string());
        put("val_fraction", args.val.to_string());
        put("epochs", self.history.len().to_string());
        put("epochs_planned", args.epochs.to_string());
        if let Some(n) = args.epoch_samples {
            put("epoch_samples", n.to_string());
        }
        put("batch", args.batch.to_string());
        if args.lr_schedule != LrSchedule::Constant {
            put("lr_schedule", args.lr_schedule.name().to_string());
        }
        put("lr", args.lr.to_string());
        if !args.class_weights.is_empty() {
            put("class_weights", format!("{:?}", args.class_weights));
        }
        put("seed", args.seed.to_string());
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
        net.save(&self.outputs.checkpoint, &provenance)?;
        let metrics = MetricsFile {
            checkpoint: self.outputs.checkpoint.display().to_string(),
            provenance: &provenance,
            epochs: &self.history,
        };
        let mut json = serde_json::to_string_pretty(&metrics)?;
        json.push('\n');
        write_atomic(&self.outputs.metrics, json.as_bytes())?;
        plot_losses(&self.outputs.plot, &self.curve, &self.history)
    }

    fn stopped_message(&self, epoch: usize, what: &str) -> String {
        let kept = match self.history.len() {
            0 => "no checkpoint of this run was written".to_string(),
            n => format!(
                "the checkpoint of epoch {n} is kept in {}",
                self.outputs.checkpoint.display()
            ),
        };
        format!("training stopped in epoch {epoch}: {what}; {kept} (try a smaller --lr)")
    }

    fn stopped(&self, epoch: usize, step: usize, error: PolicyError) -> anyhow::Error {
        match error {
            PolicyError::NonFiniteLoss { loss } => {
                anyhow!(self.stopped_message(epoch, &format!("step {step} gave the non-finite loss {loss}")))
            }
            other => anyhow!(other).context(format!("epoch {epoch}, step {step}")),
        }
    }
}

/// Mean cross-entropy and accuracy of `net` on the frames `indices`; `None` when empty.
fn validate(net: &PolicyNet, frames: &Frames, indices: &[usize]) -> Result<Option<(f64, f64)>> {
    if indices.is_empty() {
        return Ok(None);
    }
    let (mut batch, mut loss, mut correct) = (Batch::for_frames(frames), 0.0f64, 0usize);
    for chunk in indices.chunks(EVAL_BATCH) {
        batch.fill(frames, chunk);
        let probs = net.predict(&batch.input()).context("validation")?;
        for (i, &label) in batch.labels.iter().enumerate() {
            loss -= f64::from(probs.row(i)[label].max(f32::MIN_POSITIVE)).ln();
            correct += usize::from(probs.argmax(i) == label);
        }
    }
    let n = indices.len() as f64;
    Ok(Some((loss / n, correct as f64 / n)))
}

/// Draws the loss curves as SVG: training loss per window of steps, and per epoch the training
/// and validation loss.
fn plot_losses(path: &Path, curve: &[(f64, f64)], history: &[EpochMetrics]) -> Result<()> {
    use plotters::prelude::*;
    let fail = |e: &dyn std::fmt::Display| anyhow!("drawing the loss curve {}: {e}", path.display());
    let train: Vec<(f64, f64)> = history.iter().map(|m| (m.epoch as f64, m.train_loss)).collect();
    let val: Vec<(f64, f64)> = history
        .iter()
        .filter_map(|m| Some((m.epoch as f64, m.val_loss?)))
        .collect();
    let top = curve
        .iter()
        .chain(&train)
        .chain(&val)
        .map(|p| p.1)
        .fold(0.0f64, f64::max);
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
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
                .map_err(|e| fail(&e))?;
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

    use cavenav_core::{Dtype, FeatureKind, FeatureValue};
    use cavenav_policy::InputLayout;
    use cavenav_policy::ImageData;

    /// A 1 x 1 x 2 image and a 1-value vector per frame: image `[t, episode]`, vector `t`.
    fn layout() -> InputLayout {
        let config = ModelConfig {
            image_height: 1,
            image_width: 1,
            image_channels: 2,
            lidar_rays: 1,
            conv_filters: vec![],
            ..ModelConfig::paper()
        };
        let specs = [
            FeatureSpec::new("camera", vec![1, 1, 2], Dtype::U8, FeatureKind::Image, 255.0),
            FeatureSpec::new("lidar", vec![1], Dtype::F32, FeatureKind::Vector, 1.0),
        ];
        InputLayout::new(&config, &specs).unwrap()
    }

    fn frames(episodes: &[(u64, usize)]) -> Frames {
        let layout = layout();
        let mut f = Frames { rows: InputRows::new(&layout), labels: vec![], episode_of: vec![], skipped: 0 };
        for &(episode, len) in episodes {
            for t in 0..len {
                let (image, lidar) = ([t as u8, episode as u8], [t as f32]);
                layout
                    .push(&mut f.rows, &[FeatureValue::U8(&image), FeatureValue::F32(&lidar)], Action::Forward)
                    .unwrap();
                f.labels.push((t % 3) as u8);
                f.episode_of.push(episode);
            }
        }
        f
    }

    #[test]
    fn the_cosine_schedule_falls_from_the_rate_to_zero() {
        let lr = |step| LrSchedule::Cosine.at(0.02, step, 100);
        assert_eq!(lr(0), 0.02);
        assert!((lr(50) - 0.01).abs() < 1e-7, "{}", lr(50));
        assert!(lr(99) > 0.0 && lr(99) < 1e-4, "{}", lr(99));
        assert!((1..100).all(|s| lr(s) < lr(s - 1)), "falls at every step");
        assert!((0..100).all(|s| LrSchedule::Constant.at(0.02, s, 100) == 0.02));
    }

    #[test]
    fn split_holds_out_whole_episodes_deterministically() {
        let f = frames(&[
            (0, 5),
            (1, 3),
            (2, 4),
            (3, 6),
            (4, 2),
            (5, 1),
            (6, 7),
            (7, 2),
            (8, 3),
            (9, 4),
        ]);
        let a = Split::by_episode(&f, 0.2, 7);
        assert_eq!(a.val_episodes, 2);
        assert_eq!(a.train.len() + a.val.len(), f.len());
        let held: BTreeSet<u64> = a.val.iter().map(|&i| f.episode_of[i]).collect();
        assert_eq!(held.len(), 2);
        assert!(
            a.train.iter().all(|&i| !held.contains(&f.episode_of[i])),
            "no episode on both sides"
        );
        let b = Split::by_episode(&f, 0.2, 7);
        assert_eq!(
            (a.train.clone(), a.val.clone()),
            (b.train, b.val),
            "same seed, same split"
        );
        let others: Vec<BTreeSet<u64>> = (0..8)
            .map(|s| {
                Split::by_episode(&f, 0.2, s)
                    .val
                    .iter()
                    .map(|&i| f.episode_of[i])
                    .collect()
            })
            .collect();
        assert!(
            others.iter().any(|o| *o != held),
            "the seed chooses the held-out episodes"
        );
    }

    #[test]
    fn split_keeps_a_training_episode_and_honours_zero() {
        let f = frames(&[(0, 3), (1, 3)]);
        let s = Split::by_episode(&f, 0.9, 1);
        assert_eq!((s.val_episodes, s.train.len(), s.val.len()), (1, 3, 3));
        let s = Split::by_episode(&frames(&[(4, 3)]), 0.5, 1);
        assert_eq!((s.val_episodes, s.train.len()), (0, 3), "one episode: all of it trains");
        let s = Split::by_episode(&f, 0.0, 1);
        assert!(s.val.is_empty() && s.train.len() == 6);
    }

    #[test]
    fn batches_gather_the_frames_asked_for() {
        let f = frames(&[(3, 2), (5, 2)]);
        let mut b = Batch::for_frames(&f);
        b.fill(&f, &[3, 0]);
        let input = b.input();
        assert!(matches!(input.images, ImageData::U8(px) if px == [1, 5, 0, 3]), "{input:?}");
        assert_eq!(input.lidar, [1.0, 0.0]);
        assert_eq!(b.labels, [1, 0]);
        b.fill(&f, &[1]);
        assert_eq!((b.input().images.len(), b.labels.len()), (2, 1), "buffers are reset");
    }

    #[test]
    fn model_config_files_are_read_and_named() {
        let dir = tempfile::tempdir().unwrap();
        let toml_path = dir.path().join("tiny.toml");
        std::fs::write(&toml_path, "conv_filters = [2]\nconv_stride = 4\nhead_widths = [4]\n").unwrap();
        let c = load_model_config(toml_path.to_str().unwrap()).unwrap();
        assert_eq!(
            (c.name.as_str(), c.conv_filters.as_slice(), c.image_height),
            ("tiny", &[2][..], 64)
        );
        let json_path = dir.path().join("net.json");
        std::fs::write(&json_path, r#"{"name": "n", "lidar_widths": [3]}"#).unwrap();
        assert_eq!(
            load_model_config(json_path.to_str().unwrap()).unwrap().lidar_widths,
            [3]
        );
        std::fs::write(&json_path, r#"{"wheels": 4}"#).unwrap();
        let err = format!("{:#}", load_model_config(json_path.to_str().unwrap()).unwrap_err());
        assert!(err.contains("wheels") && err.contains("net.json"), "{err}");
        let err = format!("{:#}", load_model_config("nope.toml").unwrap_err());
        assert!(err.contains("nope.toml") && err.contains("paper"), "{err}");
    }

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
        assert!(
            svg.starts_with("<svg") && svg.contains("validation") && svg.contains("epoch"),
            "{svg}"
        );
    }
}
