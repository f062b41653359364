//! The paper's whole method, headless, then DAgger, then the comparison.
//!
//! 1. The scripted expert demonstrates ([`crate::collect`] with noise) on the demonstration
//!    suites: now and then a burst of random actions pushes the agent off course, and the
//!    expert's labels show the way back.
//! 2. Behaviour cloning ([`crate::train`]) on those demonstrations: `bc.safetensors`.
//! 3. DAgger rounds: the current policy drives, the expert labels every state it visits, the
//!    labelled states join the data, and the policy is fine-tuned on everything so far:
//!    `dagger.safetensors`.
//! 4. The expert, the oracle, the BC policy and the DAgger policy are evaluated on the same
//!    episodes ([`crate::evaluate`]), which no training stage ever saw: training episodes come
//!    from master seeds `1000 + round`, evaluation from `seed` (0). The expert and the oracle
//!    are evaluated on a thread of their own from the start, and BC while DAgger trains, on
//!    the cores the other stages leave idle; the reports are the same as one stage after
//!    another.
//!
//! The policies drive with the contact guard unless the reflexes turn it off: in DAgger's
//! rollouts and in the evaluation, and every report says so.
//!
//! Everything lands in `out`: the datasets, the checkpoints with their loss curves, one
//! evaluation folder per driver, and `report.json` / `report.md` with all four side by side.
//! The same spec gives the same bytes.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Instant;

use cavenav_core::{EpisodeEnded, Outcome, Progress};
use cavenav_train::{FrameCache, LrSchedule};

use crate::background::Background;
use crate::collect::{check_noise, CollectSpec, Teacher, DEFAULT_COLLECT_SEED};
use crate::error::{ensure, io, Error};
use crate::eval::{evaluate, DriverChoice, EvalSpec, Reflexes};
use crate::report::{comparison_markdown, write_atomic, EvalReport, SuiteReport};
use crate::train::{check_lr, train_cached, TrainSpec};
use crate::{Context, Result};

/// Master seed of the validation episodes that pick the DAgger round (neither training nor
/// evaluation uses it).
pub const VALIDATION_SEED: u64 = 2000;

/// The drivers of the report, in table order.
const DRIVERS: [&str; 5] = ["expert", "oracle", "explorer", "bc", "dagger"];

/// Version of `report.json`'s layout.
///
/// 3: `settings` is the [`PipelineSpec`] (suites as a list, the policy driver's rules as
/// `reflexes`).
pub const PIPELINE_SCHEMA: u32 = 3;

/// Episodes per suite, in order: `random=200,caves=50`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Counts(pub Vec<(String, u64)>);

impl FromStr for Counts {
    type Err = Error;

    /// Parses `suite=episodes,...`; every count at least 1, no suite twice.
    fn from_str(list: &str) -> Result<Self> {
        let mut out: Vec<(String, u64)> = Vec::new();
        for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (suite, count) =
                item.split_once('=').with_context(|| format!("`{item}` is not SUITE=EPISODES (e.g. random=100)"))?;
            let count: u64 = count
                .trim()
                .parse()
                .ok()
                .filter(|&n| n >= 1)
                .with_context(|| format!("`{item}`: the episode count must be a whole number >= 1"))?;
            let suite = suite.trim().to_string();
            ensure!(!out.iter().any(|(s, _)| *s == suite), "suite `{suite}` is listed twice");
            out.push((suite, count));
        }
        ensure!(!out.is_empty(), "no suite named (e.g. random=100)");
        Ok(Self(out))
    }
}

impl fmt::Display for Counts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (suite, n)) in self.0.iter().enumerate() {
            write!(f, "{}{suite}={n}", if i > 0 { "," } else { "" })?;
        }
        Ok(())
    }
}

impl Serialize for Counts {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Counts {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

fn counts(list: &str) -> Counts {
    list.parse().expect("a valid built-in list")
}

/// The whole method as one run. The defaults took 14.7 minutes on 2 EPYC cores of a shared
/// host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PipelineSpec {
    /// Folder for everything the pipeline writes (created; an earlier run there is replaced).
    pub out: PathBuf,
    /// Expert demonstrations per suite (never the evaluation's test maps). `approach`
    /// episodes start a short drive from the goal, so that goals in corners and against walls,
    /// rare at the end of a long drive, are demonstrated often: with `random=200,caves=50`
    /// alone, BC reached 99, 83.5 and 75% on test1-3, with `approach=300` added 97, 94.5 and
    /// 88.5%. Caves teach the wall follower that the expert uses there.
    pub demos: Counts,
    /// Exploration noise of the expert's demonstrations ([`CollectSpec::noise`]).
    pub noise: f32,
    /// Who demonstrates and labels DAgger's rollouts: the paper's expert, or the exploring
    /// expert on the map memory (then evaluated beside the others; give it a network that reads
    /// the memory, `--model-config memory`).
    #[serde(skip_serializing_if = "Teacher::is_expert")]
    pub teacher: Teacher,
    /// Network: `fast` (stride-2 convolutions, previous action as input), `paper` (the
    /// authors' network: about 13x slower), or a ModelConfig file.
    pub model_config: String,
    /// Behaviour-cloning epochs.
    pub epochs: usize,
    /// Samples per SGD step.
    pub batch: usize,
    /// SGD learning rate.
    pub lr: f32,
    /// How the learning rate moves over each training run: BC's, and each DAgger round's.
    pub lr_schedule: LrSchedule,
    /// DAgger rounds after behaviour cloning (0: none; `dagger.safetensors` is then the BC net).
    pub dagger_rounds: u32,
    /// Policy rollouts of each DAgger round, per suite (with `caves=30` instead of 20, DAgger
    /// reached 95% in caves but 93.5% on test3, not 85.5 and 95.5%).
    pub rollouts: Counts,
    /// Fine-tuning epochs after each DAgger round.
    pub dagger_epochs: usize,
    /// Frames of each fine-tuning epoch, drawn afresh from all data (0: all of them).
    pub dagger_samples: usize,
    /// SGD learning rate of DAgger's fine-tuning (each round starts from the last network).
    pub dagger_lr: f32,
    /// Validation episodes per rollout suite on which every DAgger round's network is scored;
    /// the best one becomes `dagger.safetensors` (0: keep the last round).
    pub select_episodes: u64,
    /// Evaluation suites.
    pub suites: Vec<String>,
    /// Evaluation episodes per suite.
    pub episodes: u64,
    /// Environments simulated side by side (results do not depend on it).
    pub envs: u32,
    /// Master seed of the evaluation episodes, and of the weights and shuffles.
    pub seed: u64,
    /// Preset: a built-in name (`paper`) or a TOML file.
    pub preset: String,
    /// Sensor backend (`None`: the preset's). The results are the same.
    pub sensors: Option<crate::SensorChoice>,
    /// The policy driver's rules, in DAgger's rollouts, its round selection and the
    /// evaluation of BC and DAgger (by default the contact guard, no nudge).
    pub reflexes: Reflexes,
}

impl Default for PipelineSpec {
    fn default() -> Self {
        Self {
            out: PathBuf::from("runs/pipeline"),
            demos: counts("random=200,caves=50,approach=300"),
            noise: 0.2,
            teacher: Teacher::Expert,
            model_config: "fast".into(),
            epochs: 5,
            batch: 32,
            lr: 0.02,
            lr_schedule: LrSchedule::Constant,
            dagger_rounds: 3,
            rollouts: counts("random=90,caves=20,approach=60"),
            dagger_epochs: 1,
            dagger_samples: 0,
            dagger_lr: 0.02,
            select_episodes: 0,
            suites: crate::eval::DEFAULT_SUITES.iter().map(|s| s.to_string()).collect(),
            episodes: 200,
            envs: 64,
            seed: 0,
            preset: "paper".into(),
            sensors: None,
            reflexes: Reflexes::default(),
        }
    }
}

/// Where each artefact of a run lives under `out`.
struct Layout {
    demos: PathBuf,
    dagger_data: PathBuf,
    bc: PathBuf,
    dagger: PathBuf,
    eval: PathBuf,
}

impl Layout {
    fn new(out: &Path) -> Self {
        Self {
            demos: out.join("data/demos"),
            dagger_data: out.join("data/dagger"),
            bc: out.join("bc.safetensors"),
            dagger: out.join("dagger.safetensors"),
            eval: out.join("eval"),
        }
    }

    fn round(&self, round: u32) -> PathBuf {
        self.dagger.with_file_name(format!("dagger-round{round}.safetensors"))
    }
}

/// What a pipeline wrote: every driver's evaluation, how the DAgger round was chosen, and
/// where the reports are.
#[derive(Clone, Debug, Serialize)]
pub struct PipelineReport {
    /// [`PIPELINE_SCHEMA`].
    pub schema: u32,
    /// The run's settings.
    pub settings: PipelineSpec,
    /// How `dagger.safetensors` was chosen among the rounds.
    pub selection: Selection,
    /// In table order: expert, oracle, bc, dagger.
    pub drivers: Vec<NamedReport>,
}

/// One driver's evaluation in a [`PipelineReport`].
#[derive(Clone, Debug, Serialize)]
pub struct NamedReport {
    /// `expert`, `oracle`, `bc` or `dagger`.
    pub name: String,
    /// Its evaluation.
    pub report: EvalReport,
}

impl PipelineReport {
    /// The evaluation of driver `name`.
    pub fn driver(&self, name: &str) -> Option<&EvalReport> {
        self.drivers.iter().find(|d| d.name == name).map(|d| &d.report)
    }

    /// The drivers' success side by side (the table the pipeline prints at the end).
    pub fn comparison(&self) -> String {
        let only: Vec<EvalReport> = self.drivers.iter().map(|d| d.report.clone()).collect();
        comparison_markdown(&only)
    }
}

/// Runs the whole method as `spec` says; `progress` hears a note at every stage, then the
/// tasks of each stage.
pub fn pipeline(spec: &PipelineSpec, progress: &dyn Progress) -> Result<PipelineReport> {
    spec.check()?;
    let started = Instant::now();
    prepare_out(&spec.out)?;
    let layout = Layout::new(&spec.out);
    let selecting = spec.dagger_rounds > 0 && spec.select_episodes > 0;
    let stages = 3 + spec.dagger_rounds + u32::from(selecting);
    // The teachers need nothing that training makes: they are evaluated on the cores that the
    // stages before the evaluation leave idle, and so is BC while DAgger trains.
    let mut background = Background::default();
    let mut teachers = vec![
        ("expert", eval_spec(spec, DriverChoice::Expert, None)),
        ("oracle", eval_spec(spec, DriverChoice::Oracle, None)),
    ];
    if spec.teacher == Teacher::Explorer {
        teachers.push(("explorer", eval_spec(spec, DriverChoice::Explorer, None)));
    }
    background.start(teachers)?;
    progress.note(if spec.teacher == Teacher::Explorer {
        "evaluating the expert, the oracle and the exploring expert in the background"
    } else {
        "evaluating the expert and the oracle in the background"
    });
    let mut stage = 0;
    // Each stage starts by collecting the background evaluations that have ended (an error
    // in one stops the run there).
    let mut header = |what: String, background: &mut Background| -> Result<()> {
        background.poll()?;
        stage += 1;
        progress.note(&format!("\n[{stage}/{stages}] {what} ({:.0} s so far)", started.elapsed().as_secs_f64()));
        Ok(())
    };

    header(format!("{} demonstrations ({}), noise {}", spec.teacher.name(), spec.demos, spec.noise), &mut background)?;
    let teacher = spec.teacher.driver();
    for (suite, episodes) in &spec.demos.0 {
        let collect = collect_spec(spec, suite, *episodes, teacher, None, DEFAULT_COLLECT_SEED, &layout.demos);
        crate::collect(&collect, progress)?;
    }

    header(format!("behaviour cloning: `{}`, {} epochs", spec.model_config, spec.epochs), &mut background)?;
    // The frames stay in memory from one training to the next: each round reads only the
    // episodes its rollouts appended.
    let mut frames = FrameCache::default();
    let bc = TrainSpec {
        data: vec![layout.demos.clone()],
        model_config: Some(spec.model_config.clone()),
        init: None,
        epochs: spec.epochs,
        epoch_samples: None,
        batch: spec.batch,
        lr: spec.lr,
        lr_schedule: spec.lr_schedule,
        class_weights: Vec::new(),
        seed: spec.seed,
        val: 0.05,
        out: layout.bc.clone(),
    };
    train_cached(&bc, &mut frames, progress)?;
    background.start(vec![("bc", eval_spec(spec, DriverChoice::Policy, Some(&layout.bc)))])?;
    progress.note("evaluating BC in the background");

    let mut current = layout.bc.clone();
    for round in 1..=spec.dagger_rounds {
        header(
            format!(
                "DAgger round {round}/{}: policy rollouts ({}) labelled by the {}, {} epoch(s) of {} (demonstrations and rollouts)",
                spec.dagger_rounds,
                spec.rollouts,
                spec.teacher.name(),
                spec.dagger_epochs,
                samples_text(spec.dagger_samples)
            ),
            &mut background,
        )?;
        let seed = DEFAULT_COLLECT_SEED + u64::from(round);
        for (suite, episodes) in &spec.rollouts.0 {
            let collect =
                collect_spec(spec, suite, *episodes, DriverChoice::Policy, Some(&current), seed, &layout.dagger_data);
            crate::collect(&collect, progress)?;
        }
        let next = layout.round(round);
        let fine_tune = TrainSpec {
            data: vec![layout.demos.clone(), layout.dagger_data.clone()],
            model_config: None,
            init: Some(current.clone()),
            epochs: spec.dagger_epochs,
            epoch_samples: (spec.dagger_samples > 0).then_some(spec.dagger_samples),
            batch: spec.batch,
            lr: spec.dagger_lr,
            lr_schedule: spec.lr_schedule,
            class_weights: Vec::new(),
            seed: spec.seed + u64::from(round),
            val: 0.05,
            out: next.clone(),
        };
        train_cached(&fine_tune, &mut frames, progress)?;
        current = next;
    }
    drop(frames);
    if selecting {
        header(
            format!(
                "DAgger: every round's network on {} validation episodes per rollout suite (seed {VALIDATION_SEED})",
                spec.select_episodes
            ),
            &mut background,
        )?;
    }
    let selection = select_round(spec, &layout, progress)?;
    let chosen = match selection.chosen() {
        None | Some(0) => layout.bc.clone(),
        Some(round) => layout.round(round),
    };
    std::fs::copy(&chosen, &layout.dagger).map_err(io(format!(
        "cannot copy {} to {}",
        chosen.display(),
        layout.dagger.display()
    )))?;

    header(
        format!(
            "evaluation: expert, oracle, {}BC, DAgger on {}, {} episodes each (seed {})",
            if spec.teacher == Teacher::Explorer { "exploring expert, " } else { "" },
            spec.suites.join(","),
            spec.episodes,
            spec.seed
        ),
        &mut background,
    )?;
    let pending = background.pending();
    if !pending.is_empty() {
        progress.note(&format!("still in the background: {}", pending.join(", ")));
    }
    let dagger = evaluate(&eval_spec(spec, DriverChoice::Policy, Some(&layout.dagger)), progress)?;
    let mut reports = background.finish()?;
    reports.push(("dagger", dagger));
    // Table order, whichever ended first.
    reports.sort_by_key(|(name, _)| DRIVERS.iter().position(|d| d == name));
    for (name, report) in &reports {
        report.write_dir(&layout.eval.join(name))?;
    }
    let report = PipelineReport {
        schema: PIPELINE_SCHEMA,
        settings: spec.clone(),
        selection,
        drivers: reports.into_iter().map(|(name, report)| NamedReport { name: name.to_string(), report }).collect(),
    };
    write_reports(&report)?;
    progress.note(&format!(
        "pipeline done in {:.0} s: report in {}",
        started.elapsed().as_secs_f64(),
        spec.out.join("report.md").display()
    ));
    Ok(report)
}

impl PipelineSpec {
    /// Checks every setting before anything is written: the counts, the rates, the preset, every
    /// suite (evaluation, demonstrations, rollouts) and the model config.
    pub fn check(&self) -> Result<()> {
        ensure!(self.episodes >= 1, "episodes must be at least 1");
        ensure!(self.envs >= 1, "envs must be at least 1");
        ensure!(self.epochs >= 1, "epochs must be at least 1");
        ensure!(self.dagger_epochs >= 1, "dagger epochs must be at least 1");
        ensure!(self.batch >= 1, "batch must be at least 1");
        check_lr("lr", self.lr)?;
        check_lr("dagger lr", self.dagger_lr)?;
        check_noise(self.noise)?;
        let preset = crate::assets::load_preset(&self.preset)?;
        crate::suites::resolve_suites(&self.suites, &preset)?;
        for (what, counts) in [("demonstrations (`demos`)", &self.demos), ("rollouts (`rollouts`)", &self.rollouts)] {
            for (suite, _) in &counts.0 {
                crate::suites::resolve_suite(suite, &preset).with_context(|| format!("the {what}"))?;
            }
        }
        crate::train::load_model_config(&self.model_config)?;
        Ok(())
    }
}

/// The file the pipeline leaves in its output folder: the datasets under `data/` are a
/// pipeline's, and a later run there may replace them.
const MARKER: &str = ".cavenav-pipeline";

/// Creates `out`, replacing the datasets of an earlier pipeline run there (datasets are
/// appended to, so stale ones would mix into this run). Only what a pipeline wrote goes: the
/// files of its two datasets, in a folder it marked; anything else in the way stops the run.
fn prepare_out(out: &Path) -> Result<()> {
    ensure!(!out.is_file(), "output {} is a file; give a folder", out.display());
    let layout = Layout::new(out);
    let marked = out.join(MARKER).is_file();
    for dir in [&layout.demos, &layout.dagger_data] {
        if !dir.exists() {
            continue;
        }
        ensure!(
            marked && dir.join("meta/info.json").is_file(),
            "{} exists but no pipeline run made it: remove it, or give another output folder",
            dir.display()
        );
        remove_dataset(dir)?;
    }
    std::fs::create_dir_all(out).map_err(io(format!("cannot create the output folder {}", out.display())))?;
    std::fs::write(out.join(MARKER), b"cavenav pipeline output: data/demos and data/dagger are its datasets\n")
        .map_err(io(format!("cannot write in the output folder {}", out.display())))?;
    Ok(())
}

/// Removes a dataset's own files (its metadata and chunks) and then its folders, when empty.
fn remove_dataset(dir: &Path) -> Result<()> {
    for sub in ["meta", "data"] {
        let Ok(entries) = std::fs::read_dir(dir.join(sub)) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let ours = matches!(name.as_str(), "info.json" | "episodes.jsonl")
                || (name.starts_with("chunk-") && name.ends_with(".safetensors"))
                || name.starts_with(".tmp-")
                || name.contains(".tmp-");
            if ours {
                std::fs::remove_file(entry.path()).map_err(io(format!("cannot clear {}", entry.path().display())))?;
            }
        }
        let _ = std::fs::remove_dir(dir.join(sub));
    }
    let _ = std::fs::remove_dir(dir);
    Ok(())
}

/// The success rate of every network of the DAgger sequence on validation episodes, and the
/// one kept as `dagger.safetensors`: the best (the later on ties), as Ross et al. (2011) return
/// the best policy of the sequence. Round 0 is the BC network, the sequence's first policy
/// (DAgger's first iteration trains on the expert's data alone). A network's closed-loop
/// success moves a lot from one fine-tuning to the next, more than its validation loss shows.
#[derive(Clone, Debug, Serialize)]
pub struct Selection {
    /// Validation episodes per rollout suite, and their master seed.
    episodes: u64,
    seed: u64,
    /// `(round, success rate over the rollout suites' validation episodes)`.
    rounds: Vec<(u32, f64)>,
}

impl Selection {
    /// The round kept; 0 (or none scored) is the BC network.
    fn chosen(&self) -> Option<u32> {
        self.rounds
            .iter()
            .fold(None::<(u32, f64)>, |best, &(round, rate)| match best {
                Some((_, b)) if b > rate => best,
                _ => Some((round, rate)),
            })
            .map(|(round, _)| round)
    }

    fn markdown(&self) -> String {
        if self.episodes == 0 {
            return self.rounds.last().map_or_else(String::new, |(round, _)| {
                format!(
                    "\n## DAgger: which round\n\nNo validation episodes (`--select-episodes 0`): \
                     `dagger.safetensors` is the last round's network, round {round}.\n"
                )
            });
        }
        if self.rounds.is_empty() {
            return String::new();
        }
        let mut md = format!(
            "\n## DAgger: which round\n\nSuccess on {} validation episodes per rollout suite (seed {}); \
             `dagger.safetensors` is the best round.\n\n| round | validation success |\n|---:|---:|\n",
            self.episodes, self.seed
        );
        for (round, rate) in &self.rounds {
            let bc = if *round == 0 { " (BC)" } else { "" };
            let mark = if Some(*round) == self.chosen() { " (kept)" } else { "" };
            md.push_str(&format!("| {round}{bc}{mark} | {:.1}% |\n", 100.0 * rate));
        }
        md
    }
}

/// Scores every DAgger round's network on validation episodes of the rollout suites.
fn select_round(spec: &PipelineSpec, layout: &Layout, progress: &dyn Progress) -> Result<Selection> {
    let mut selection = Selection { episodes: spec.select_episodes, seed: VALIDATION_SEED, rounds: Vec::new() };
    if spec.dagger_rounds == 0 || spec.select_episodes == 0 {
        if spec.dagger_rounds > 0 {
            selection.rounds.push((spec.dagger_rounds, f64::NAN));
        }
        return Ok(selection);
    }
    for round in 0..=spec.dagger_rounds {
        let model = if round == 0 { layout.bc.clone() } else { layout.round(round) };
        let mut eval = eval_spec(spec, DriverChoice::Policy, Some(&model));
        eval.suites = spec.rollouts.0.iter().map(|(s, _)| s.clone()).collect();
        eval.episodes = spec.select_episodes;
        eval.seed = VALIDATION_SEED;
        let report = evaluate(&eval, progress)?;
        let goals: u64 = report.suites.iter().map(|s| s.summary.outcomes.goal).sum();
        let total: u64 = report.suites.iter().map(|s| s.summary.episodes).sum();
        let rate = goals as f64 / total.max(1) as f64;
        progress.note(&format!(
            "round {round}{}: {:.1}% on validation episodes",
            if round == 0 { " (BC)" } else { "" },
            100.0 * rate
        ));
        selection.rounds.push((round, rate));
    }
    Ok(selection)
}

fn collect_spec(
    spec: &PipelineSpec,
    suite: &str,
    episodes: u64,
    driver: DriverChoice,
    model: Option<&Path>,
    seed: u64,
    out: &Path,
) -> CollectSpec {
    CollectSpec {
        driver,
        model: model.map(Path::to_path_buf),
        reflexes: spec.reflexes,
        suites: vec![suite.to_string()],
        episodes,
        envs: spec.envs,
        seed,
        preset: spec.preset.clone(),
        sensors: spec.sensors,
        noise: if driver == DriverChoice::Policy { 0.0 } else { spec.noise },
        out: out.to_path_buf(),
        teacher: spec.teacher,
    }
}

fn eval_spec(spec: &PipelineSpec, driver: DriverChoice, model: Option<&Path>) -> EvalSpec {
    EvalSpec {
        driver,
        model: model.map(Path::to_path_buf),
        reflexes: spec.reflexes,
        suites: spec.suites.clone(),
        episodes: spec.episodes,
        envs: spec.envs,
        seed: spec.seed,
        preset: spec.preset.clone(),
        sensors: spec.sensors,
        shard: None,
    }
}

/// Writes `report.json` (every driver's report) and `report.md` (Table 2 side by side, then
/// links to each driver's own report and the training curves).
fn write_reports(report: &PipelineReport) -> Result<()> {
    let (args, reports, selection) = (&report.settings, &report.drivers, &report.selection);
    let mut text = serde_json::to_string_pretty(report)?;
    text.push('\n');
    write_atomic(&args.out.join("report.json"), text.as_bytes())?;

    let mut md =
        String::from("# cavenav pipeline: the paper's Table 2, with the expert, the oracle, BC and DAgger\n\n");
    let schedule = match args.lr_schedule {
        LrSchedule::Constant => String::new(),
        other => format!(", {} schedule", other.name()),
    };
    let rules = args.reflexes;
    let reflexes = match (rules.nudge_oscillation, rules.contact_guard) {
        (false, false) => "",
        (true, false) => " The policies drive with the oscillation nudge, in DAgger's rollouts too.",
        (false, true) => " The policies drive with the contact guard, in DAgger's rollouts too.",
        (true, true) => {
            " The policies drive with the oscillation nudge and the contact guard, in DAgger's rollouts too."
        }
    };
    md.push_str(&format!(
        "Training: {} demonstrations `{}` (episodes per suite, seed {}, noise {}), model `{}`, \
         {} BC epochs (batch {}, lr {}{schedule}), {} DAgger rounds of policy rollouts `{}` ({} epoch(s) of {} at lr {} each). \
         Evaluation: {} episodes per suite, seed {} (episodes no training stage saw).{reflexes}\n\n",
        args.teacher.name(),
        args.demos,
        DEFAULT_COLLECT_SEED,
        args.noise,
        args.model_config,
        args.epochs,
        args.batch,
        args.lr,
        args.dagger_rounds,
        args.rollouts,
        args.dagger_epochs,
        samples_text(args.dagger_samples),
        args.dagger_lr,
        args.episodes,
        args.seed,
    ));
    if args.teacher == Teacher::Explorer {
        md.push_str(
            "Teacher: the exploring expert (driver `explorer`, frontier exploration on the map memory), \
             in the demonstrations and as DAgger's labeller.\n\n",
        );
    }
    md.push_str(&report.comparison());
    md.push_str(&comparison_with_teachers(reports));
    md.push_str(&selection.markdown());
    md.push_str("\n## Details\n\n");
    for NamedReport { name, .. } in reports {
        md.push_str(&format!("- {name}: [report](eval/{name}/report.md), ![success](eval/{name}/success.svg)\n"));
    }
    md.push_str("\nTraining curves: [BC](bc.svg)");
    if args.dagger_rounds > 0 {
        md.push_str(&format!(", [DAgger, last round](dagger-round{}.svg)", args.dagger_rounds));
    }
    md.push('\n');
    write_atomic(&args.out.join("report.md"), md.as_bytes())
}

/// The paper's Table 2 accuracy per test map (its policy, on its own three maps).
const PAPER_ACCURACY: [(&str, f64); 3] = [("test1", 0.85), ("test2", 0.85), ("test3", 0.80)];

/// Mean steps of `a` and of `b` over the episodes both ended at the goal (same episode index),
/// and how many there were.
fn paired_steps(a: &SuiteReport, b: &SuiteReport) -> Option<(f64, f64, usize)> {
    let goal = |r: &EpisodeEnded| r.outcome == Outcome::Goal;
    let pairs: Vec<(u32, u32)> = a
        .results
        .iter()
        .filter(|r| goal(r))
        .filter_map(|ra| {
            b.results.iter().find(|rb| rb.episode == ra.episode && goal(rb)).map(|rb| (ra.steps, rb.steps))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let mean = |f: fn(&(u32, u32)) -> u32| pairs.iter().map(|p| f64::from(f(p))).sum::<f64>() / n;
    Some((mean(|p| p.0), mean(|p| p.1), pairs.len()))
}

/// Per suite: the policies' success next to the paper's and the teachers', and their steps
/// against the expert's on the episodes both solved.
fn comparison_with_teachers<'a>(reports: &'a [NamedReport]) -> String {
    let find = |name: &str| reports.iter().find(|r| r.name == name).map(|r| &r.report);
    let (Some(expert), Some(oracle)) = (find("expert"), find("oracle")) else {
        return String::new();
    };
    let mut out = String::from(
        "\n## Against the paper and the teachers\n\n\
         Success rates; `x oracle` / `x expert` divide by the oracle's / expert's success rate on the same \
         episodes; `steps x expert` is the mean steps of the episodes both the policy and the expert \
         solved, divided by the expert's mean on those episodes.\n\n\
         | Map | paper | expert | oracle | BC | BC steps x expert | DAgger | DAgger x oracle | DAgger x expert | DAgger steps x expert |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let pct = |v: f64| format!("{:.1}%", 100.0 * v);
    for e in &expert.suites {
        let name = e.summary.name.as_str();
        let suite = |r: Option<&'a EvalReport>| r.and_then(|r| r.suites.iter().find(|s| s.summary.name == name));
        let o = suite(Some(oracle));
        let paper = PAPER_ACCURACY.iter().find(|(n, _)| *n == name).map_or("-".into(), |(_, a)| pct(*a));
        let policy = |label: &str| -> (String, String) {
            match suite(find(label)) {
                Some(p) => (
                    pct(p.summary.success_rate),
                    paired_steps(p, e).map_or("-".into(), |(a, b, n)| format!("{:.2} ({n} eps)", a / b)),
                ),
                None => ("-".into(), "-".into()),
            }
        };
        let ratio = |num: Option<&SuiteReport>, den: Option<&SuiteReport>| match (num, den) {
            (Some(n), Some(d)) if d.summary.success_rate > 0.0 => {
                format!("{:.3}", n.summary.success_rate / d.summary.success_rate)
            }
            _ => "-".into(),
        };
        let dagger = suite(find("dagger"));
        let (bc_rate, bc_steps) = policy("bc");
        let (dagger_rate, dagger_steps) = policy("dagger");
        out.push_str(&format!(
            "| {name} | {paper} | {} | {} | {bc_rate} | {bc_steps} | {dagger_rate} | {} | {} | {dagger_steps} |\n",
            pct(e.summary.success_rate),
            o.map_or("-".into(), |o| pct(o.summary.success_rate)),
            ratio(dagger, o),
            ratio(dagger, Some(e)),
        ));
    }
    out
}

/// How many frames each DAgger fine-tuning epoch draws, in words.
fn samples_text(samples: usize) -> String {
    match samples {
        0 => "all frames".to_string(),
        n => format!("{n} frames"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ended(episode: u64, outcome: Outcome, steps: u32) -> EpisodeEnded {
        EpisodeEnded { env: None, episode, seed: episode, outcome, steps, distance: 0.0, oscillating: false }
    }

    #[test]
    fn counts_parse_and_refuse_bad_lists() {
        let parsed: Counts = "random=150, caves=40".parse().unwrap();
        assert_eq!(parsed.0, vec![("random".to_string(), 150), ("caves".to_string(), 40)]);
        assert_eq!(parsed.to_string(), "random=150,caves=40");
        for (bad, says) in [
            ("random", "SUITE=EPISODES"),
            ("random=0", ">= 1"),
            ("random=x", ">= 1"),
            ("random=1,random=2", "twice"),
            ("", "no suite"),
        ] {
            let err = bad.parse::<Counts>().unwrap_err().to_string();
            assert!(err.contains(says), "{bad}: {err}");
        }
        let json = serde_json::to_string(&PipelineSpec::default().demos).unwrap();
        assert_eq!(json, "\"random=200,caves=50,approach=300\"");
    }

    #[test]
    fn steps_are_compared_on_episodes_both_solved() {
        let policy = SuiteReport::new(
            "test1",
            100,
            vec![ended(0, Outcome::Goal, 30), ended(1, Outcome::Goal, 50), ended(2, Outcome::Crash, 5)],
        );
        let expert = SuiteReport::new(
            "test1",
            100,
            vec![ended(0, Outcome::Goal, 20), ended(1, Outcome::Timeout, 100), ended(2, Outcome::Goal, 10)],
        );
        // Only episode 0 was solved by both.
        assert_eq!(paired_steps(&policy, &expert), Some((30.0, 20.0, 1)));
        let none = SuiteReport::new("test1", 100, vec![ended(0, Outcome::Crash, 3)]);
        assert_eq!(paired_steps(&none, &expert), None);
    }

    #[test]
    fn the_round_table_names_the_kept_round_and_never_prints_nan() {
        let scored =
            Selection { episodes: 100, seed: VALIDATION_SEED, rounds: vec![(0, 0.9), (1, 0.95), (2, 0.95), (3, 0.9)] };
        assert_eq!(scored.chosen(), Some(2), "the later of two equal rounds");
        assert!(scored.markdown().contains("| 2 (kept) | 95.0% |"), "{}", scored.markdown());
        let unscored = Selection { episodes: 0, seed: VALIDATION_SEED, rounds: vec![(3, f64::NAN)] };
        assert_eq!(unscored.chosen(), Some(3));
        let md = unscored.markdown();
        assert!(md.contains("round 3") && !md.contains("NaN"), "{md}");
    }
}
