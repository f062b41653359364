//! `cavenav report`: work with evaluation reports (JSON written by `eval --json`).

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;

use cavenav_runs::report::{comparison_markdown, merge, write_atomic, EvalReport};

/// Arguments of `cavenav report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// What to do with the reports.
    #[command(subcommand)]
    pub action: ReportAction,
}

/// The `report` subcommands.
#[derive(Subcommand, Debug)]
pub enum ReportAction {
    /// Join the reports of the shards of one run (`eval --shard I/N`) into the whole run's
    /// report, byte-identical to the unsharded run's JSON.
    Merge(MergeArgs),
    /// Print several reports side by side: one Markdown row per driver x suite.
    Compare(CompareArgs),
}

/// Arguments of `cavenav report merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shard reports, in any order: all N shards of one run, each once.
    #[arg(required = true, value_name = "FILES")]
    pub files: Vec<PathBuf>,
    /// Where to write the merged JSON.
    #[arg(long, value_name = "FILE.json")]
    pub out: PathBuf,
    /// Also write the report for people into this folder (as `eval --report`).
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
}

/// Arguments of `cavenav report compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The reports, in the order of the rows.
    #[arg(required = true, value_name = "FILES")]
    pub files: Vec<PathBuf>,
    /// Write the table here instead of printing it.
    #[arg(long, value_name = "FILE.md")]
    pub out: Option<PathBuf>,
}

/// Runs `cavenav report`.
pub fn run(args: ReportArgs) -> Result<()> {
    match args.action {
        ReportAction::Merge(args) => run_merge(args),
        ReportAction::Compare(args) => run_compare(args),
    }
}

fn read_all(files: &[PathBuf]) -> Result<Vec<(PathBuf, EvalReport)>> {
    files.iter().map(|path| Ok((path.clone(), EvalReport::read_json(path)?))).collect()
}

fn run_merge(args: MergeArgs) -> Result<()> {
    let inputs = read_all(&args.files)?;
    let merged = merge(&inputs).context("cannot merge the shard reports")?;
    print!("{}", merged.table());
    merged.write_json(&args.out)?;
    eprintln!("merged {} reports into {}", inputs.len(), args.out.display());
    if let Some(dir) = &args.report {
        merged.write_dir(dir)?;
        eprintln!("wrote {}/report.md, report.json, success.svg, steps.svg", dir.display());
    }
    Ok(())
}

fn run_compare(args: CompareArgs) -> Result<()> {
    let reports: Vec<EvalReport> = read_all(&args.files)?.into_iter().map(|(_, r)| r).collect();
    let table = comparison_markdown(&reports);
    match &args.out {
        Some(path) => {
            write_atomic(path, table.as_bytes())?;
            eprintln!("wrote {}", path.display());
        }
        None => print!("{table}"),
    }
    Ok(())
}
