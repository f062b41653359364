//! `cavenav eval`: Monte-Carlo evaluation.

use anyhow::{bail, ensure, Context, Result};
use cavenav_core::Preset;
use cavenav_policy::{Checkpoint, PolicyDriverPlugin, PolicyDriverSettings, PolicyModel};
use clap::Args;
use std::path::{Path, PathBuf};

use super::{progress, DriverArg};
use crate::report::{EvalReport, PolicyInfo, Shard, SuiteReport, REPORT_SCHEMA};
use crate::sim::{EvalRun, RunSpec};
use crate::{assets, suites};

/// Arguments of `cavenav eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Who drives.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// The network that drives with `--driver policy`: a checkpoint written by cavenav
    /// (safetensors). Its camera and LiDAR shapes must be the preset's.
    #[arg(long, value_name = "FILE", required_if_eq("driver", "policy"))]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub reflexes: Reflexes,
    /// Comma-separated suites: test1, test2, test3, random, caves, approach, or map files.
    #[arg(long, default_value = "test1,test2,test3,random,caves")]
    pub suite: String,
    /// Episodes per suite.
    #[arg(long, default_value_t = 200)]
    pub episodes: u64,
    /// Environments simulated side by side (results do not depend on it).
    #[arg(long, default_value_t = 64)]
    pub envs: u32,
    /// Master seed of the episodes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sensor backend: cpu, gpu (wgpu compute; an error without a GPU) or auto (a hardware GPU
    /// when there is one, else the CPU). The results are the same. Default: the preset's
    /// `sensors.backend` (cpu in `paper`).
    #[arg(long, value_name = "BACKEND")]
    pub sensors: Option<cavenav_gpu::SensorChoice>,
    /// Also write the report as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Also write a report for people into this folder: report.json, report.md (the paper's
    /// Table 2 with intervals and failures), success.svg and steps.svg.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Run only shard I of N: the episodes whose index % N == I (of every suite), for a job
    /// array; `cavenav report merge` joins the N reports into the whole run's.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
}

/// Runs `cavenav eval`: evaluates, prints the table, writes the files asked for.
pub fn run(args: EvalArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let report = evaluate(&args)?;
    print!("{}", report.table());
    eprintln!("took {:.1} s", started.elapsed().as_secs_f64());
    if let Some(path) = &args.json {
        report.write_json(path)?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(dir) = &args.report {
        report.write_dir(dir)?;
        eprintln!("wrote {}/report.md, report.json, success.svg, steps.svg", dir.display());
    }
    Ok(())
}

/// Runs the evaluation `args` describe (with a progress bar per suite) and returns its report;
/// `--json` and `--report` are left to the caller.
pub fn evaluate(args: &EvalArgs) -> Result<EvalReport> {
    evaluate_with(args, true)
}

/// [`evaluate`], with or without the progress bars (an evaluation in the background has none).
pub(crate) fn evaluate_with(args: &EvalArgs, show_progress: bool) -> Result<EvalReport> {
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    ensure!(args.envs >= 1, "--envs must be at least 1");
    let preset = assets::load_preset(&args.preset)?;
    let sensors = super::resolve_sensors(args.sensors, &preset);
    super::check_sensors(sensors)?;
    let suites = suites::resolve_suites(&args.suite, &preset)?;
    let driver: cavenav_core::Driver = args.driver.into();
    let settings = args.reflexes.settings();
    let policy = policy_plugin(args.driver, args.model.as_deref(), args.reflexes, &preset)?;
    let policy_info = args.model.as_deref().map(|path| policy_info(path, &settings)).transpose()?;
    let episodes = args.shard.unwrap_or(Shard::WHOLE).episodes(args.episodes);
    if let Some(shard) = args.shard {
        eprintln!("shard {shard}: {} of {} episodes per suite", episodes.len(), args.episodes);
    }
    let mut reports = Vec::new();
    for suite in suites {
        let (name, max_steps) = (suite.name.clone(), suite.max_steps);
        if episodes.is_empty() {
            reports.push(SuiteReport::new(&name, max_steps, Vec::new()));
            continue;
        }
        let bar = if show_progress {
            progress(episodes.len() as u64, &format!("{} {}", driver.name(), suite.name))
        } else {
            indicatif::ProgressBar::hidden()
        };
        let spec = RunSpec {
            preset: preset.clone(),
            suite,
            seed: args.seed,
            episodes: episodes.clone(),
            envs: args.envs,
            driver,
        };
        let run = EvalRun::with_plugins(spec, |app| {
            super::add_sensors(app, sensors);
            if let Some((model, plugin)) = &policy {
                app.insert_resource(model.clone());
                app.add_plugins(plugin.clone());
            }
        });
        let results = run.run(|done| bar.set_position(done as u64));
        bar.finish_and_clear();
        reports.push(SuiteReport::new(&name, max_steps, results));
    }
    Ok(EvalReport {
        schema: REPORT_SCHEMA,
        driver: driver.name().into(),
        policy: policy_info,
        preset: preset.name.clone(),
        seed: args.seed,
        episodes: args.episodes,
        shard: args.shard,
        suites: reports,
    })
}

/// The policy driver's rules beyond the network (flags of `eval` and `render`); off, the
/// network alone decides.
#[derive(Args, Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Reflexes {
    /// When a policy drives: move forward whenever the last four actions alternate left and
    /// right, as the authors' evaluator does.
    #[arg(long)]
    pub nudge_oscillation: bool,
    /// When a policy drives: the scripted expert's contact guard as a reflex under the network:
    /// a forward step that would bring the body (0.1 cells wider) onto a wall, as the sensors
    /// show it, becomes a turn away from it.
    #[arg(long)]
    pub contact_guard: bool,
}

impl Reflexes {
    /// Refuses these rules when no policy drives: they steer the network's actions.
    pub fn check_driver(self, policy: bool) -> Result<()> {
        ensure!(policy || !self.nudge_oscillation, "--nudge-oscillation is only used with --driver policy");
        ensure!(policy || !self.contact_guard, "--contact-guard is only used with --driver policy");
        Ok(())
    }

    /// The policy driver's settings with these rules.
    pub fn settings(self) -> PolicyDriverSettings {
        PolicyDriverSettings {
            nudge_oscillation: self.nudge_oscillation,
            contact_guard: self.contact_guard,
            ..Default::default()
        }
    }
}

/// What the report records of the network: file name, content hash, nudge and guard.
fn policy_info(path: &Path, settings: &PolicyDriverSettings) -> Result<PolicyInfo> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read --model {}", path.display()))?;
    let hash = bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    Ok(PolicyInfo {
        checkpoint: path
            .file_name()
            .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned()),
        checkpoint_fnv1a64: format!("{hash:016x}"),
        nudge_oscillation: settings.nudge_oscillation,
        contact_guard: settings.contact_guard,
    })
}

/// The model and driver plugin of `--driver policy` (`None` for other drivers, which must not
/// be given `--model`, `--nudge-oscillation` or `--contact-guard`).
pub(crate) fn policy_plugin(
    driver: DriverArg,
    model: Option<&Path>,
    reflexes: Reflexes,
    preset: &Preset,
) -> Result<Option<(PolicyModel, PolicyDriverPlugin)>> {
    let Some(path) = model else {
        ensure!(driver != DriverArg::Policy, "--driver policy needs --model FILE");
        reflexes.check_driver(false)?;
        return Ok(None);
    };
    if driver != DriverArg::Policy {
        bail!(
            "--model is only used with --driver policy (the driver is {})",
            cavenav_core::Driver::from(driver).name()
        );
    }
    let model = load_model(path, preset)?;
    Ok(Some((model, PolicyDriverPlugin { settings: reflexes.settings() })))
}

/// Loads a checkpoint once (the Apps of all suites share it) and checks it against the preset.
pub(crate) fn load_model(path: &Path, preset: &Preset) -> Result<PolicyModel> {
    let checkpoint = Checkpoint::load(path).context("cannot load the --model checkpoint")?;
    let net = checkpoint.net;
    let summary = format!("`{}`, {} parameters", net.config().name, net.num_params());
    let model = PolicyModel::new(net, preset).with_context(|| format!("--model {}", path.display()))?;
    eprintln!("policy: {} ({summary})", path.display());
    Ok(model)
}
