//! `cavenav collect`: demonstrations of a scripted driver, recorded into a dataset.
//!
//! Every agent's (observation, action) pairs are recorded by the recorder plugin while the
//! episodes run; a dataset that exists is continued (refused if it was recorded with another
//! schema, other features or other sensor settings).
//!
//! Seeds: the default master seed is [`DEFAULT_COLLECT_SEED`] (1000), while `cavenav eval`
//! defaults to 0. Episode seeds are hashes of (master seed, suite, episode index), so the two
//! defaults give disjoint episodes and a policy trained on collected data is evaluated on maps
//! and goals it never saw.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Instant;

use cavenav_core::{Driver, EpisodeEnded, ObservationFeatures, Outcome};
use cavenav_drivers::{DemoNoise, DemoNoisePlugin, ExpertLabelsPlugin};
use cavenav_policy::{PolicyDriverPlugin, PolicyModel};
use cavenav_recorder::{DatasetInfo, DatasetWriter, Recorder, RecorderPlugin, RecorderSummary};

use super::progress;
use crate::sim::{EvalRun, RunSpec, suite_preset};
use crate::{assets, suites};

/// The master seed `cavenav collect` uses unless told otherwise; `cavenav eval` uses 0.
pub const DEFAULT_COLLECT_SEED: u64 = 1000;

/// Ticks per window of `--noise`.
const NOISE_WINDOW: u32 = 10;

/// Ticks between two checks of the recorder for a write error.
const ERROR_POLL_TICKS: u64 = 64;

/// Who drives while recording.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoDriver {
    /// The scripted expert (sees only its own sensors): the paper's teacher.
    Expert,
    /// The planner that knows the map and the goal.
    Oracle,
    /// The network of `--model` drives and the expert labels every frame (DAgger data: the
    /// dataset gets an `expert_action` column, which training learns instead of the action).
    Policy,
}

impl From<DemoDriver> for Driver {
    fn from(d: DemoDriver) -> Self {
        match d {
            DemoDriver::Expert => Driver::Expert,
            DemoDriver::Oracle => Driver::Oracle,
            DemoDriver::Policy => Driver::Policy,
        }
    }
}

/// Arguments of `cavenav collect`.
#[derive(Args, Debug)]
pub struct CollectArgs {
    /// Who demonstrates.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DemoDriver,
    /// With `--driver policy`: the checkpoint that drives.
    #[arg(long, value_name = "FILE", required_if_eq("driver", "policy"))]
    pub model: Option<PathBuf>,
    /// The policy driver's rules beyond the network (as `eval`'s); the labels stay the expert's.
    #[command(flatten)]
    pub reflexes: super::eval::Reflexes,
    /// Comma-separated suites: test1, test2, test3, random, caves, approach, or map files.
    #[arg(long, default_value = "random")]
    pub suite: String,
    /// Episodes per suite.
    #[arg(long, default_value_t = 100)]
    pub episodes: u64,
    /// Environments simulated side by side (the dataset does not depend on it).
    #[arg(long, default_value_t = 16)]
    pub envs: u32,
    /// Master seed of the episodes. The default (1000) differs from `eval`'s (0), so that a
    /// policy is evaluated on episodes it was not trained on.
    #[arg(long, default_value_t = DEFAULT_COLLECT_SEED)]
    pub seed: u64,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sensor backend: cpu, gpu (wgpu compute; an error without a GPU) or auto. The data are
    /// the same. Default: the preset's `sensors.backend` (cpu in `paper`).
    #[arg(long, value_name = "BACKEND")]
    pub sensors: Option<cavenav_gpu::SensorChoice>,
    /// Exploration noise: the share of 10-tick windows that start with a burst of random
    /// actions (about half of it is the share of random ticks). With noise, the dataset gets
    /// the expert's label of every frame, which training learns (recovery from the states the
    /// noise leads to). 0: none.
    #[arg(long, default_value_t = 0.0, value_name = "RATE")]
    pub noise: f32,
    /// Dataset directory: created, or continued when it holds a dataset.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Episodes per outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Outcomes {
    goal: u64,
    crash: u64,
    timeout: u64,
}

impl Outcomes {
    fn count(results: &[EpisodeEnded]) -> Self {
        let mut counts = Self::default();
        for r in results {
            match r.outcome {
                Outcome::Goal => counts.goal += 1,
                Outcome::Crash => counts.crash += 1,
                Outcome::Timeout => counts.timeout += 1,
            }
        }
        counts
    }
}

/// What one suite's collection wrote.
struct SuiteCollected {
    name: String,
    summary: RecorderSummary,
    outcomes: Outcomes,
}

/// Runs `cavenav collect`.
pub fn run(args: CollectArgs) -> Result<()> {
    anyhow::ensure!(args.episodes >= 1, "--episodes must be at least 1");
    anyhow::ensure!(args.envs >= 1, "--envs must be at least 1");
    if args.seed == 0 {
        eprintln!(
            "warning: --seed 0 is the seed `cavenav eval` uses by default; a policy trained on these data would be evaluated on its training episodes"
        );
    }
    let preset = assets::load_preset(&args.preset)?;
    super::check_sensors(super::resolve_sensors(args.sensors, &preset))?;
    let suites = suites::resolve_suites(&args.suite, &preset)?;
    check_noise(args.noise)?;
    let policy = match (&args.model, args.driver) {
        (Some(path), DemoDriver::Policy) => Some(super::eval::load_model(path, &preset)?),
        (None, DemoDriver::Policy) => bail!("--driver policy needs --model FILE"),
        (Some(_), _) => bail!("--model is only used with --driver policy"),
        (None, _) => None,
    };
    args.reflexes.check_driver(policy.is_some())?;
    let started = Instant::now();
    let mut collected = Vec::new();
    for suite in suites {
        collected.push(collect_suite(&args, &preset, policy.as_ref(), suite)?);
    }
    let seconds = started.elapsed().as_secs_f64();
    print_summary(&args, &collected, seconds)
}

/// `--noise` is a share of windows.
pub(crate) fn check_noise(rate: f32) -> Result<()> {
    anyhow::ensure!((0.0..=1.0).contains(&rate), "--noise must be in [0, 1] (a share of windows), not {rate}");
    Ok(())
}

/// Runs one suite's episodes with the recorder on, and closes the recorder.
fn collect_suite(
    args: &CollectArgs,
    preset: &cavenav_core::Preset,
    policy: Option<&PolicyModel>,
    suite: cavenav_world::Suite,
) -> Result<SuiteCollected> {
    let run_preset = suite_preset(&suite, preset);
    let mut info = DatasetInfo::from_features(&run_preset, &ObservationFeatures::builtin(&run_preset));
    let noise = (args.noise > 0.0).then_some(DemoNoise { rate: args.noise, window: NOISE_WINDOW });
    let labelled = policy.is_some() || noise.is_some();
    if labelled {
        info = info.with_expert_labels();
    }
    let writer = DatasetWriter::create_or_append(&args.out, &info)
        .with_context(|| format!("opening dataset {}", args.out.display()))?;
    warn_about_repeats(args, &suite);
    let plugin = RecorderPlugin::new(writer)
        .with_context(|| format!("starting the writer of {}", args.out.display()))?
        .recording_all_agents();
    let name = suite.name.clone();
    let spec = RunSpec {
        preset: preset.clone(),
        suite,
        seed: args.seed,
        episodes: (0..args.episodes).collect(),
        envs: args.envs,
        driver: args.driver.into(),
    };
    let sensors = super::resolve_sensors(args.sensors, preset);
    let mut run = EvalRun::with_plugins(spec, |app| {
        super::add_sensors(app, sensors);
        if let Some(model) = policy {
            app.insert_resource(model.clone());
            app.add_plugins(PolicyDriverPlugin { settings: args.reflexes.settings() });
        }
        if let Some(noise) = noise {
            app.add_plugins(DemoNoisePlugin(noise));
        }
        if labelled {
            app.add_plugins(ExpertLabelsPlugin);
        }
        app.add_plugins(plugin);
    });
    if let Some(problem) = recorder(&mut run).error() {
        bail!("cannot record into {}: {problem}", args.out.display());
    }
    let bar = progress(args.episodes, &name);
    let mut ticks = 0u64;
    while !run.is_done() {
        run.tick();
        ticks += 1;
        bar.set_position(run.finished() as u64);
        if ticks.is_multiple_of(ERROR_POLL_TICKS) {
            let recorder = recorder(&mut run);
            if let Some(problem) = recorder.error() {
                bar.abandon();
                bail!("recording into {} stopped: {problem}", args.out.display());
            }
            bar.set_message(format!("{} frames written", recorder.summary().frames_written));
        }
    }
    bar.finish_and_clear();
    let summary = recorder(&mut run)
        .finish()
        .with_context(|| format!("finishing dataset {}", args.out.display()))?;
    let outcomes = Outcomes::count(&run.into_results());
    if summary.episodes_dropped > 0 {
        eprintln!(
            "warning: suite {name}: {} episodes were not recorded (see the log, -v)",
            summary.episodes_dropped
        );
    }
    Ok(SuiteCollected {
        name,
        summary,
        outcomes,
    })
}

/// Warns when the dataset already holds some of these episodes (same suite, seed and
/// driver): appending with the same `--seed` records the same maps and goals again.
fn warn_about_repeats(args: &CollectArgs, suite: &cavenav_world::Suite) {
    let Ok(dataset) = cavenav_recorder::Dataset::open(&args.out) else {
        return;
    };
    let driver: Driver = args.driver.into();
    let recorded: BTreeSet<u64> = dataset
        .episodes()
        .iter()
        .filter(|e| e.driver == driver && e.suite.as_deref() == Some(suite.name.as_str()))
        .map(|e| e.seed)
        .collect();
    if recorded.is_empty() {
        return;
    }
    let repeats = (0..args.episodes)
        .filter(|&i| recorded.contains(&suite.episode_seed(args.seed, i)))
        .count();
    if repeats > 0 {
        eprintln!(
            "warning: {} already holds {repeats} of these {} {} episodes of suite {} (seed {}); give another --seed for new ones",
            args.out.display(),
            args.episodes,
            driver.name(),
            suite.name,
            args.seed
        );
    }
}

fn recorder(run: &mut EvalRun) -> bevy_ecs::prelude::Mut<'_, Recorder> {
    run.app_mut().world_mut().resource_mut::<Recorder>()
}

fn print_summary(args: &CollectArgs, collected: &[SuiteCollected], seconds: f64) -> Result<()> {
    let driver: Driver = args.driver.into();
    println!("| suite | episodes | frames | goal | crash | timeout |");
    println!("|-------|---------:|-------:|-----:|------:|--------:|");
    let mut frames = 0;
    for c in collected {
        let o = c.outcomes;
        println!(
            "| {} | {} | {} | {} | {} | {} |",
            c.name, c.summary.episodes_written, c.summary.frames_written, o.goal, o.crash, o.timeout
        );
        frames += c.summary.frames_written;
    }
    let dataset = cavenav_recorder::Dataset::open(&args.out)
        .with_context(|| format!("reading back dataset {}", args.out.display()))?;
    println!(
        "{} demonstrations (seed {}) -> {}: now {} episodes, {} frames",
        driver.name(),
        args.seed,
        args.out.display(),
        dataset.len(),
        dataset.total_frames()
    );
    eprintln!(
        "took {seconds:.1} s ({:.0} frames/s)",
        frames as f64 / seconds.max(1e-9)
    );
    Ok(())
}
