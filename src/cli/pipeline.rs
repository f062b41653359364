//! `cavenav pipeline`: the paper's whole method, headless, then DAgger, then the comparison.
//!
//! 1. The scripted expert demonstrates (`cavenav collect`) on the demonstration suites.
//! 2. Behaviour cloning (`cavenav train`) on those demonstrations: `bc.safetensors`.
//! 3. DAgger rounds: the current policy drives, the expert labels every state it visits
//!    (`cavenav collect --driver policy`), the labelled states join the data, and the policy is
//!    fine-tuned on everything so far: `dagger.safetensors`.
//! 4. The expert, the oracle, the BC policy and the DAgger policy are evaluated on the same
//!    episodes (`cavenav eval`), which no training stage ever saw: training episodes come from
//!    master seeds `1000 + round`, evaluation from `--seed` (0).
//!
//! Everything lands in `--out`: the datasets, the checkpoints with their loss curves, one
//! evaluation folder per driver, and `report.json` / `report.md` with all four side by side.
//! The same flags give the same bytes.

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::collect::{CollectArgs, DEFAULT_COLLECT_SEED, DemoDriver};
use super::eval::{EvalArgs, evaluate};
use super::train::TrainArgs;
use super::DriverArg;
use crate::report::{EvalReport, comparison_markdown, write_atomic};

/// Version of `report.json`'s layout.
pub const PIPELINE_SCHEMA: u32 = 1;

/// Arguments of `cavenav pipeline`. The defaults finish in about 15 minutes on 2 CPU cores.
#[derive(Args, Debug, Clone, Serialize)]
pub struct PipelineArgs {
    /// Folder for everything the pipeline writes (created; an existing run there is replaced).
    #[arg(long, default_value = "runs/pipeline", value_name = "DIR")]
    pub out: PathBuf,
    /// Suites the expert demonstrates on and DAgger rolls out on (never the test maps).
    #[arg(long, default_value = "random,caves")]
    pub train_suites: String,
    /// Expert demonstration episodes per training suite.
    #[arg(long, default_value_t = 100)]
    pub demo_episodes: u64,
    /// Exploration noise of the expert's demonstrations (`cavenav collect --noise`).
    #[arg(long, default_value_t = 0.2, value_name = "RATE")]
    pub noise: f32,
    /// Network: `fast` (stride-2 convolutions, previous action as input), `paper` (the
    /// authors' network: about 13x slower), or a ModelConfig file.
    #[arg(long, default_value = "fast", value_name = "NAME|FILE")]
    pub model_config: String,
    /// Behaviour-cloning epochs.
    #[arg(long, default_value_t = 4)]
    pub epochs: usize,
    /// Samples per SGD step.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// SGD learning rate.
    #[arg(long, default_value_t = 0.02)]
    pub lr: f32,
    /// DAgger rounds after behaviour cloning (0: none; `dagger.safetensors` is then the BC net).
    #[arg(long, default_value_t = 3)]
    pub dagger_rounds: u32,
    /// Policy rollout episodes per training suite in each DAgger round.
    #[arg(long, default_value_t = 40)]
    pub dagger_episodes: u64,
    /// Fine-tuning epochs over all data after each DAgger round.
    #[arg(long, default_value_t = 1)]
    pub dagger_epochs: usize,
    /// Evaluation suites.
    #[arg(long, default_value = "test1,test2,test3,random,caves")]
    pub suites: String,
    /// Evaluation episodes per suite.
    #[arg(long, default_value_t = 200)]
    pub episodes: u64,
    /// Environments simulated side by side (results do not depend on it).
    #[arg(long, default_value_t = 64)]
    pub envs: u32,
    /// Master seed of the evaluation episodes, and of the weights and shuffles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
}

/// Where each artefact of a run lives under `--out`.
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

/// The contents of `report.json`: the settings and every driver's evaluation.
#[derive(Serialize)]
struct PipelineReport<'a> {
    schema: u32,
    settings: &'a PipelineArgs,
    /// In table order: expert, oracle, bc, dagger.
    drivers: Vec<NamedReport<'a>>,
}

#[derive(Serialize)]
struct NamedReport<'a> {
    name: &'static str,
    report: &'a EvalReport,
}

/// Runs `cavenav pipeline`.
pub fn run(args: PipelineArgs) -> Result<()> {
    ensure!(args.demo_episodes >= 1, "--demo-episodes must be at least 1");
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    let started = Instant::now();
    prepare_out(&args.out)?;
    let layout = Layout::new(&args.out);
    let stages = 3 + args.dagger_rounds;
    let mut stage = 0;
    let mut header = |what: String| {
        stage += 1;
        eprintln!(
            "\n[{stage}/{stages}] {what} ({:.0} s so far)",
            started.elapsed().as_secs_f64()
        );
    };

    header(format!(
        "expert demonstrations: {} episodes of each of {}",
        args.demo_episodes, args.train_suites
    ));
    super::collect::run(collect_args(&args, DemoDriver::Expert, None, args.demo_episodes, DEFAULT_COLLECT_SEED, &layout.demos))?;

    header(format!("behaviour cloning: `{}`, {} epochs", args.model_config, args.epochs));
    super::train::run(TrainArgs {
        data: vec![layout.demos.clone()],
        model_config: Some(args.model_config.clone()),
        init: None,
        epochs: args.epochs,
        batch: args.batch,
        lr: args.lr,
        seed: args.seed,
        val: 0.05,
        out: layout.bc.clone(),
    })?;

    let mut current = layout.bc.clone();
    for round in 1..=args.dagger_rounds {
        header(format!(
            "DAgger round {round}/{}: {} policy episodes of each of {}, expert labels, {} epoch(s) over all data",
            args.dagger_rounds, args.dagger_episodes, args.train_suites, args.dagger_epochs
        ));
        let seed = DEFAULT_COLLECT_SEED + u64::from(round);
        super::collect::run(collect_args(&args, DemoDriver::Policy, Some(&current), args.dagger_episodes, seed, &layout.dagger_data))?;
        let next = layout.round(round);
        super::train::run(TrainArgs {
            data: vec![layout.demos.clone(), layout.dagger_data.clone()],
            model_config: None,
            init: Some(current.clone()),
            epochs: args.dagger_epochs,
            batch: args.batch,
            lr: args.lr,
            seed: args.seed + u64::from(round),
            val: 0.05,
            out: next.clone(),
        })?;
        current = next;
    }
    std::fs::copy(&current, &layout.dagger)
        .with_context(|| format!("cannot copy {} to {}", current.display(), layout.dagger.display()))?;

    header(format!(
        "evaluation: expert, oracle, BC, DAgger on {}, {} episodes each (seed {})",
        args.suites, args.episodes, args.seed
    ));
    let drivers: [(&'static str, DriverArg, Option<&Path>); 4] = [
        ("expert", DriverArg::Expert, None),
        ("oracle", DriverArg::Oracle, None),
        ("bc", DriverArg::Policy, Some(&layout.bc)),
        ("dagger", DriverArg::Policy, Some(&layout.dagger)),
    ];
    let mut reports = Vec::new();
    for (name, driver, model) in drivers {
        let report = evaluate(&eval_args(&args, driver, model))?;
        report.write_dir(&layout.eval.join(name))?;
        reports.push((name, report));
    }
    write_reports(&args, &reports)?;
    let only: Vec<EvalReport> = reports.iter().map(|(_, r)| r.clone()).collect();
    println!("\n{}", comparison_markdown(&only));
    eprintln!(
        "pipeline done in {:.0} s: report in {}",
        started.elapsed().as_secs_f64(),
        args.out.join("report.md").display()
    );
    Ok(())
}

/// Creates `out`, clearing the artefacts of an earlier run there (datasets are appended to,
/// so stale ones would mix into this run).
fn prepare_out(out: &Path) -> Result<()> {
    ensure!(!out.is_file(), "--out {} is a file; give a folder", out.display());
    let data = out.join("data");
    if data.exists() {
        std::fs::remove_dir_all(&data).with_context(|| format!("cannot clear {}", data.display()))?;
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create --out {}", out.display()))?;
    let probe = out.join(format!(".probe-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("cannot write in --out {}", out.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn collect_args(args: &PipelineArgs, driver: DemoDriver, model: Option<&Path>, episodes: u64, seed: u64, out: &Path) -> CollectArgs {
    CollectArgs {
        driver,
        model: model.map(Path::to_path_buf),
        suite: args.train_suites.clone(),
        episodes,
        envs: args.envs,
        seed,
        preset: args.preset.clone(),
        sensors: None,
        noise: if driver == DemoDriver::Expert { args.noise } else { 0.0 },
        out: out.to_path_buf(),
    }
}

fn eval_args(args: &PipelineArgs, driver: DriverArg, model: Option<&Path>) -> EvalArgs {
    EvalArgs {
        driver,
        model: model.map(Path::to_path_buf),
        nudge_oscillation: false,
        suite: args.suites.clone(),
        episodes: args.episodes,
        envs: args.envs,
        seed: args.seed,
        preset: args.preset.clone(),
        sensors: None,
        json: None,
        report: None,
        shard: None,
    }
}

/// Writes `report.json` (every driver's report) and `report.md` (Table 2 side by side, then
/// links to each driver's own report and the training curves).
fn write_reports(args: &PipelineArgs, reports: &[(&'static str, EvalReport)]) -> Result<()> {
    let json = PipelineReport {
        schema: PIPELINE_SCHEMA,
        settings: args,
        drivers: reports.iter().map(|(name, report)| NamedReport { name, report }).collect(),
    };
    let mut text = serde_json::to_string_pretty(&json)?;
    text.push('\n');
    write_atomic(&args.out.join("report.json"), text.as_bytes())?;

    let only: Vec<EvalReport> = reports.iter().map(|(_, r)| r.clone()).collect();
    let mut md = String::from("# cavenav pipeline: the paper's Table 2, with the expert, the oracle, BC and DAgger\n\n");
    md.push_str(&format!(
        "Training: {} expert demonstration episodes per suite of `{}` (seed {}), model `{}`, {} BC epochs \
         (batch {}, lr {}), {} DAgger rounds of {} policy episodes per suite ({} epoch(s) each). \
         Evaluation: {} episodes per suite, seed {} (episodes no training stage saw).\n\n",
        args.demo_episodes,
        args.train_suites,
        DEFAULT_COLLECT_SEED,
        args.model_config,
        args.epochs,
        args.batch,
        args.lr,
        args.dagger_rounds,
        args.dagger_episodes,
        args.dagger_epochs,
        args.episodes,
        args.seed,
    ));
    md.push_str(&comparison_markdown(&only));
    md.push_str("\n## Details\n\n");
    for (name, _) in reports {
        md.push_str(&format!("- {name}: [report](eval/{name}/report.md), ![success](eval/{name}/success.svg)\n"));
    }
    md.push_str("\nTraining curves: [BC](bc.svg), [DAgger (last round)](dagger-round");
    md.push_str(&format!("{}.svg)\n", args.dagger_rounds.max(1)));
    write_atomic(&args.out.join("report.md"), md.as_bytes())
}
