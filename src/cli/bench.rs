//! `cavenav bench`: agent-steps per second of the whole tick at several environment counts.

use anyhow::{ensure, Result};
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

use super::DriverArg;
use crate::report::write_atomic;
use crate::sim::{add_tick_profiler, EvalRun, RunSpec, TickProfile, PHASES};
use crate::{assets, suites};

/// Arguments of `cavenav bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Environment counts to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,16,64,256,1024")]
    pub envs: Vec<u32>,
    /// Agent-steps to time at each count (after a warm-up of a tenth as many).
    #[arg(long, default_value_t = 400_000)]
    pub agent_steps: u64,
    /// Suite the episodes come from.
    #[arg(long, default_value = "random")]
    pub suite: String,
    /// Who drives.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sensor backend: cpu, gpu (wgpu compute; an error without a GPU) or auto (a hardware GPU
    /// when there is one, else the CPU). The results are the same. Default: the preset's
    /// `sensors.backend` (cpu in `paper`).
    #[arg(long, value_name = "BACKEND")]
    pub sensors: Option<cavenav_gpu::SensorChoice>,
    /// Write the figures as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

#[derive(Serialize)]
struct BenchRun {
    envs: u32,
    ticks: u64,
    agent_steps_per_s: f64,
    us_per_tick: f64,
    /// Share of the tick's time per phase.
    phases: std::collections::BTreeMap<&'static str, f64>,
    /// Resident memory of the process after warm-up, bytes (Linux only).
    resident_bytes: Option<f64>,
    /// Resident memory per environment beyond the first, from the difference to the 1-env run
    /// (Linux only; needs `--envs` to start at 1).
    memory_per_env_bytes: Option<f64>,
}

#[derive(Serialize)]
struct BenchReport {
    threads: usize,
    suite: String,
    driver: String,
    runs: Vec<BenchRun>,
}

fn resident_bytes() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0)
}

/// Runs `cavenav bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    ensure!(!args.envs.is_empty() && args.envs.iter().all(|&n| n >= 1), "--envs needs counts >= 1");
    ensure!(args.agent_steps >= 1, "--agent-steps must be at least 1");
    anyhow::ensure!(
        args.driver != DriverArg::Policy,
        "--driver policy needs a model, which `cavenav bench` does not load yet: use `cavenav eval --driver policy --model FILE`"
    );
    let preset = assets::load_preset(&args.preset)?;
    let suite = suites::resolve_suite(&args.suite, &preset)?;
    let sensors = super::resolve_sensors(args.sensors, &preset);
    super::check_sensors(sensors)?;
    let mut runs = Vec::new();
    let mut baseline = None;
    println!("| envs | ticks | agent-steps/s | us/tick | sense | decide | physics | judge | reset | mem/env |");
    println!("|-----:|------:|--------------:|--------:|------:|-------:|--------:|------:|------:|--------:|");
    for &n in &args.envs {
        let ticks = (args.agent_steps / n as u64).max(10);
        let mut run = EvalRun::with_plugins(
            RunSpec {
                preset: preset.clone(),
                suite: suite.clone(),
                seed: 0,
                // Far more episodes than the run can finish: every environment stays busy.
                episodes: (0..(n as u64 * 64).max(4096)).collect(),
                envs: n,
                driver: args.driver.into(),
            },
            |app| {
                super::add_sensors(app, sensors);
                add_tick_profiler(app);
            },
        );
        for _ in 0..(ticks / 10).max(2) {
            run.tick();
        }
        let resident = resident_bytes();
        if n == 1 {
            baseline = resident;
        }
        let memory = match (baseline, resident) {
            (Some(b), Some(a)) if n > 1 => Some((a - b).max(0.0) / (n - 1) as f64),
            _ => None,
        };
        *run.app_mut().world_mut().resource_mut::<TickProfile>() = TickProfile::default();
        let t0 = Instant::now();
        for _ in 0..ticks {
            run.tick();
        }
        let secs = t0.elapsed().as_secs_f64();
        let profile = run.app_mut().world().resource::<TickProfile>().clone();
        let total: f64 = profile.spent.iter().map(|d| d.as_secs_f64()).sum::<f64>().max(1e-12);
        let phases = PHASES
            .iter()
            .map(|(name, _)| name)
            .zip(profile.spent)
            .map(|(name, d)| (*name, d.as_secs_f64() / total))
            .collect::<std::collections::BTreeMap<_, _>>();
        let r = BenchRun {
            envs: n,
            ticks,
            agent_steps_per_s: (n as u64 * ticks) as f64 / secs,
            us_per_tick: secs * 1e6 / ticks as f64,
            phases,
            resident_bytes: resident,
            memory_per_env_bytes: memory,
        };
        let pct = |k: &str| 100.0 * r.phases[k];
        println!(
            "| {:>4} | {:>5} | {:>13.0} | {:>7.1} | {:>4.0}% | {:>5.0}% | {:>6.0}% | {:>4.0}% | {:>4.0}% | {:>7} |",
            n,
            ticks,
            r.agent_steps_per_s,
            r.us_per_tick,
            pct("sense"),
            pct("decide"),
            pct("physics"),
            pct("judge"),
            pct("reset"),
            memory.map_or("-".into(), |m| format!("{:.0} KB", m / 1024.0)),
        );
        runs.push(r);
    }
    if let Some(path) = &args.json {
        let report = BenchReport {
            threads: rayon::current_num_threads(),
            suite: args.suite.clone(),
            driver: format!("{:?}", args.driver).to_lowercase(),
            runs,
        };
        write_atomic(path, (serde_json::to_string_pretty(&report)? + "\n").as_bytes())?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
