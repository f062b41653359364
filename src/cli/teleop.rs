//! `cavenav teleop`: teach by driving, in a live window (keyboard, gamepad) with the paper's
//! five controls, or headless: driven by the scripted expert or by a saved input trace.
//!
//! The window and the headless runs drive the same [`TeleopSession`]; a window session saved
//! with `--save-trace` and replayed with `--headless --trace FILE` records a byte-identical
//! dataset. Without a display the command runs headless (it then needs `--driver` or `--trace`).

use anyhow::{bail, ensure, Context, Result};
use bevy_app::App;
use cavenav_core::Preset;
use cavenav_policy::{InputNormalization, ModelConfig, PolicyNet};
use cavenav_teleop::{
    legend, load_fitting, Gamepads, SessionConfig, SessionDriver, SessionEvent, SessionSummary, Takeover,
    TeleopSession, Trace, TraceSession, TraceWriter, TrainSettings, MAX_SESSION_EPISODES,
};
use cavenav_world::Suite;
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

use crate::window::{display_available, run_window, WindowError, WindowOptions};
use cavenav_runs::sim::suite_preset;
use cavenav_runs::{assets, suites, HeadlessPlugins, DEFAULT_COLLECT_SEED};

/// Who drives a headless session without a trace.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeadlessDriver {
    /// The scripted expert (sees only its own sensors), recording every tick.
    Expert,
}

/// Arguments of `cavenav teleop`.
#[derive(Args, Debug)]
pub struct TeleopArgs {
    /// Suite of the episodes (test1, test2, test3, random, caves, approach, a mine family such
    /// as pinches, handdrawn): the next episode's map and goal come from the next seed.
    #[arg(long, conflicts_with = "map")]
    pub suite: Option<String>,
    /// A map file (.txt or .png) to drive on instead of a suite: every episode on it (its goal,
    /// or one drawn from each episode's seed).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Dataset directory the demonstrations are recorded into (created, or continued).
    #[arg(long, value_name = "DIR")]
    pub data: PathBuf,
    /// The network autonomous mode starts with (a `cavenav train` checkpoint); default: fresh
    /// weights (the paper's architecture, seeded by --train-seed).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Where L (save) writes the network and K (load) reads it.
    #[arg(long, value_name = "FILE", default_value = "teleop-model.safetensors")]
    pub model_out: PathBuf,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Master seed of the episodes (as in `cavenav collect`).
    #[arg(long, default_value_t = DEFAULT_COLLECT_SEED, allow_negative_numbers = true)]
    pub seed: u64,
    /// Stop after this many episodes (default: when you quit; required with --driver).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=MAX_SESSION_EPISODES), allow_negative_numbers = true)]
    pub episodes: Option<u64>,
    /// Seed of the fresh weights and of the training shuffles.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub train_seed: u64,
    /// Learning rate of the training control (the paper: 0.01, SGD, batch 1).
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub lr: f32,
    /// Add the map memory: its egocentric crop is recorded with every frame (feature `memory`)
    /// and its known walls are drawn on the top-down view.
    #[arg(long, conflicts_with = "trace")]
    pub memory: bool,
    /// Run without a window (also the case when there is no display).
    #[arg(long)]
    pub headless: bool,
    /// Headless: who drives (instead of a person).
    #[arg(long, value_enum, conflicts_with = "trace")]
    pub driver: Option<HeadlessDriver>,
    /// Headless: replay this input trace (saved with --save-trace). The session's settings
    /// (preset, suite or map, seed, episodes, model, training) come from the trace.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["suite", "map", "model", "episodes"])]
    pub trace: Option<PathBuf>,
    /// Save the session's input events, timed by session tick, to this file (JSON lines).
    #[arg(long, value_name = "FILE")]
    pub save_trace: Option<PathBuf>,
    /// Window: quit by itself after this many session ticks (for scripted checks).
    #[arg(long, value_name = "TICKS", hide = true)]
    pub quit_after_ticks: Option<u64>,
}

/// Runs `cavenav teleop`.
pub fn run(args: TeleopArgs) -> Result<()> {
    ensure!(args.lr.is_finite() && args.lr > 0.0, "--lr must be a positive number, not {}", args.lr);
    let trace = args.trace.as_deref().map(Trace::load).transpose()?;
    let settings = match &trace {
        Some(t) => t.header.session.clone(),
        None => TraceSession {
            preset: args.preset.clone(),
            suite: suite_arg(&args)?,
            seed: args.seed,
            episodes: args.episodes,
            model: args.model.as_ref().map(|p| p.display().to_string()),
            train_seed: args.train_seed,
            learning_rate: args.lr,
            memory: args.memory,
        },
    };
    let person = args.driver.is_none();
    let headless = args.headless || trace.is_some() || !person || !display_available();
    if headless && person && trace.is_none() {
        let why = if args.headless { "--headless" } else { "no display (DISPLAY and WAYLAND_DISPLAY are unset)" };
        bail!("{why}: a session without a window is driven by --driver expert or by --trace FILE");
    }
    ensure!(person || args.episodes.is_some(), "--driver expert needs --episodes N (it never quits by itself)");
    let driver = if person { SessionDriver::Person } else { SessionDriver::Expert };
    let takeover = if trace.is_some() { Takeover::AsTraced } else { Takeover::WhenReady };
    let trace_writer = match &args.save_trace {
        Some(path) => Some(TraceWriter::create(path, settings.clone())?),
        None => None,
    };
    let session =
        build_session(&settings, driver, &args, takeover, trace_writer).with_context(|| match &args.trace {
            Some(path) => format!("the session of trace {}", path.display()),
            None => "cannot start the session".into(),
        })?;
    let summary = match (trace, headless) {
        (Some(trace), _) => replay(session, &trace, args.trace.as_deref().unwrap_or(Path::new("")))?,
        (None, true) => run_headless(session)?,
        (None, false) => run_windowed(session, &args)?,
    };
    report(&summary, &args.data);
    if let Some(path) = &args.save_trace {
        eprintln!("trace saved to {} (replay: cavenav teleop --trace {} --data DIR)", path.display(), path.display());
    }
    Ok(())
}

/// The suite argument as a trace stores it: a suite name, or the map path.
fn suite_arg(args: &TeleopArgs) -> Result<String> {
    match &args.map {
        Some(path) => {
            ensure!(path.is_file(), "--map {}: no such file", path.display());
            Ok(path.display().to_string())
        }
        None => Ok(args.suite.clone().unwrap_or_else(|| "random".into())),
    }
}

/// The suite of a session: a suite name, or a map file (loaded and checked).
fn resolve(settings: &TraceSession, preset: &Preset) -> Result<Suite> {
    let path = Path::new(&settings.suite);
    ensure!(path.extension().is_none() || path.is_file(), "map {}: no such file", path.display());
    Ok(suites::resolve_suite(&settings.suite, preset)?)
}

fn build_session(
    settings: &TraceSession,
    driver: SessionDriver,
    args: &TeleopArgs,
    takeover: Takeover,
    trace: Option<TraceWriter>,
) -> Result<TeleopSession> {
    let preset = assets::load_preset(&settings.preset)?;
    let suite = resolve(settings, &preset)?;
    let preset = suite_preset(&suite, &preset);
    let net = match &settings.model {
        Some(path) => load_fitting(Path::new(path), &preset)
            .map_err(anyhow::Error::msg)
            .context("cannot use the --model checkpoint")?
            .net()
            .clone(),
        None => fresh_net(&preset, settings.train_seed)?,
    };
    let mut app = App::new();
    app.insert_resource(preset.clone());
    app.add_plugins(HeadlessPlugins);
    if settings.memory {
        app.add_plugins(cavenav_memory::MemoryPlugin);
    }
    let config = SessionConfig {
        preset,
        suite,
        seed: settings.seed,
        episodes: settings.episodes,
        driver,
        data: args.data.clone(),
        net,
        model_file: args.model_out.clone(),
        train: TrainSettings { learning_rate: settings.learning_rate, seed: settings.train_seed },
        takeover,
        trace,
    };
    Ok(TeleopSession::start(app, config)?)
}

/// The paper's network for the preset's sensors, with fresh Glorot weights.
fn fresh_net(preset: &Preset, seed: u64) -> Result<PolicyNet> {
    let config = ModelConfig {
        image_height: preset.camera.height as usize,
        image_width: preset.camera.width as usize,
        lidar_rays: preset.lidar.rays as usize,
        ..ModelConfig::paper()
    };
    let mut net = PolicyNet::init(&config, seed)?;
    net.set_normalization(InputNormalization { image_divisor: 255.0, lidar_divisor: preset.lidar.normaliser })?;
    Ok(net)
}

fn print_notices(session: &mut TeleopSession) {
    for notice in session.take_new_notices() {
        eprintln!("{notice}");
    }
}

/// The expert drives until the episode limit.
fn run_headless(mut session: TeleopSession) -> Result<SessionSummary> {
    while !session.is_over() {
        session.slot(&[])?;
        print_notices(&mut session);
    }
    Ok(session.finish()?)
}

/// Applies each tick's events of `trace` at that tick, until the trace or the session ends.
fn replay(mut session: TeleopSession, trace: &Trace, path: &Path) -> Result<SessionSummary> {
    let records = &trace.records;
    let mut next = 0;
    let mut events: Vec<SessionEvent> = Vec::new();
    while !session.is_over() && next < records.len() {
        events.clear();
        while next < records.len() && records[next].tick == session.tick() {
            events.push(records[next].event.clone());
            next += 1;
        }
        session.slot(&events).with_context(|| format!("trace {}", path.display()))?;
        print_notices(&mut session);
    }
    eprintln!("replayed {} events of {} over {} ticks", next, path.display(), session.tick());
    Ok(session.finish()?)
}

fn run_windowed(session: TeleopSession, args: &TeleopArgs) -> Result<SessionSummary> {
    eprintln!("controls:");
    for line in legend() {
        eprintln!("  {line}");
    }
    let gamepads = Gamepads::start();
    eprintln!("{}", gamepads.notice());
    let options = WindowOptions { quit_after_ticks: args.quit_after_ticks };
    match run_window(session, gamepads, options) {
        (session, Ok(())) => Ok(session.finish()?),
        (session, Err(WindowError::NoDisplay(why))) => {
            let _ = session.finish();
            bail!("{why}: run with --headless and --driver expert or --trace FILE")
        }
        (session, Err(e)) => {
            // Keep what was recorded before reporting the failure.
            let kept = session.finish();
            Err(anyhow::Error::new(e).context(match kept {
                Ok(s) => format!("{} episodes were written before it", s.episodes_written),
                Err(k) => format!("and closing the dataset failed too: {k}"),
            }))
        }
    }
}

fn report(summary: &SessionSummary, data: &Path) {
    println!(
        "recorded {} episodes ({} frames) into {}: it now holds {} episodes, {} frames ({} ticks, {} episodes ended)",
        summary.episodes_written,
        summary.frames_written,
        data.display(),
        summary.dataset_episodes,
        summary.dataset_frames,
        summary.ticks,
        summary.episodes_ended
    );
    if summary.frames_dropped > 0 {
        eprintln!(
            "note: the {} frames of the unfinished last episode were not written (a dataset holds whole episodes)",
            summary.frames_dropped
        );
    }
}
