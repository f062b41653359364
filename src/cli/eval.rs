//! `cavenav eval`: Monte-Carlo evaluation.

use anyhow::{ensure, Result};
use clap::Args;
use std::path::PathBuf;

use super::{progress, DriverArg};
use crate::report::{EvalReport, SuiteReport, REPORT_SCHEMA};
use crate::sim::{EvalRun, RunSpec};
use crate::{assets, suites};

/// Arguments of `cavenav eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Who drives.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// Comma-separated suites: test1, test2, test3, random, caves, or map files.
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
    /// when there is one, else the CPU). The results are the same.
    #[arg(long, default_value = "cpu", value_name = "BACKEND")]
    pub sensors: cavenav_gpu::SensorChoice,
    /// Also write the report as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// Runs `cavenav eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    ensure!(args.envs >= 1, "--envs must be at least 1");
    let preset = assets::load_preset(&args.preset)?;
    super::check_sensors(args.sensors)?;
    let suites = suites::resolve_suites(&args.suite, &preset)?;
    let driver: cavenav_core::Driver = args.driver.into();
    let started = std::time::Instant::now();
    let mut reports = Vec::new();
    for suite in suites {
        let bar = progress(args.episodes, &suite.name);
        let (name, max_steps) = (suite.name.clone(), suite.max_steps);
        let spec = RunSpec {
            preset: preset.clone(),
            suite,
            seed: args.seed,
            episodes: (0..args.episodes).collect(),
            envs: args.envs,
            driver,
        };
        let run = EvalRun::with_plugins(spec, |app| super::add_sensors(app, args.sensors));
        let results = run.run(|done| bar.set_position(done as u64));
        bar.finish_and_clear();
        reports.push(SuiteReport::new(&name, max_steps, results));
    }
    let report = EvalReport {
        schema: REPORT_SCHEMA,
        driver: driver.name().into(),
        preset: preset.name.clone(),
        seed: args.seed,
        suites: reports,
    };
    print!("{}", report.table());
    eprintln!("took {:.1} s", started.elapsed().as_secs_f64());
    if let Some(path) = &args.json {
        report.write_json(path)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
