//! `cavenav eval`: Monte-Carlo evaluation.

use anyhow::Result;
use cavenav_runs::{EvalSpec, Shard};
use clap::Args;
use std::path::PathBuf;

use super::flags::{Bars, DriverArg, Envs, EvalEpisodes, ReflexFlags, Setup};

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
    pub reflexes: ReflexFlags,
    #[command(flatten)]
    pub episodes: EvalEpisodes,
    #[command(flatten)]
    pub envs: Envs,
    #[command(flatten)]
    pub setup: Setup,
    /// Also write the report as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Also write a report for people into this folder: report.json, report.md (the paper's
    /// Table 2 with intervals and failures), success.svg and steps.svg.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Run only shard I of N: the episodes whose index % N == I (of every suite), for a job
    /// array; `cavenav report merge` joins the N reports into the whole run's.
    #[arg(long, value_name = "I/N", allow_hyphen_values = true)]
    pub shard: Option<Shard>,
}

impl EvalArgs {
    /// The evaluation these flags describe.
    pub fn spec(&self) -> Result<EvalSpec> {
        Ok(EvalSpec {
            driver: self.driver.into(),
            model: self.model.clone(),
            reflexes: self.reflexes.for_driver(self.driver.into())?,
            suites: self.episodes.suite.clone(),
            episodes: self.episodes.episodes,
            envs: self.envs.envs,
            seed: self.episodes.seed,
            preset: self.setup.preset.clone(),
            sensors: self.setup.sensors,
            shard: self.shard,
        })
    }
}

/// Runs `cavenav eval`: evaluates, prints the table, writes the files asked for.
pub fn run(args: EvalArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let report = cavenav_runs::evaluate(&args.spec()?, &Bars::default())?;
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
