//! Agent-steps per second of the whole tick at several environment counts.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Instant;

use bevy_ecs::prelude::*;
use cavenav_core::{Action, Progress};
use cavenav_drivers::{ExternalAction, ExternalDriverPlugin};
use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::ensure;
use crate::sim::{add_tick_profiler, EvalRun, RunSpec, TickProfile, PHASES};
use crate::{assets, sensors, suites, Result, SensorChoice};

/// What to measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BenchSpec {
    /// Environment counts to measure, in order.
    pub envs: Vec<u32>,
    /// Agent-steps to time at each count (after a warm-up of a tenth as many).
    pub agent_steps: u64,
    /// Suite the episodes come from.
    pub suite: String,
    /// Who drives.
    pub driver: BenchDriver,
    /// Preset: a built-in name (`paper`) or a TOML file.
    pub preset: String,
    /// Sensor backend (`None`: the preset's).
    pub sensors: Option<SensorChoice>,
}

impl Default for BenchSpec {
    fn default() -> Self {
        Self {
            envs: vec![1, 16, 64, 256, 1024],
            agent_steps: 400_000,
            suite: "random".into(),
            driver: BenchDriver::Expert,
            preset: "paper".into(),
            sensors: None,
        }
    }
}

/// Who drives a bench.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchDriver {
    /// The scripted expert: the episodes an evaluation of the paper's teacher runs.
    #[default]
    Expert,
    /// The planner that knows the map.
    Oracle,
    /// Actions handed in from outside before each tick, as the Python environments do:
    /// uniformly random, from a fixed seed. The simulator's own cost, with no decision-maker
    /// in the tick; random actions crash soon, so episodes start far more often.
    External,
}

impl BenchDriver {
    /// The driver name, as registered in the App.
    pub fn name(self) -> &'static str {
        match self {
            BenchDriver::Expert => cavenav_drivers::EXPERT,
            BenchDriver::Oracle => cavenav_drivers::ORACLE,
            BenchDriver::External => cavenav_drivers::EXTERNAL,
        }
    }
}

/// Hands a random action to every external agent (the bench's outside world).
struct RandomActions {
    rng: ChaCha8Rng,
    agents: QueryState<&'static mut ExternalAction>,
}

impl RandomActions {
    fn new(world: &mut World) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(0), agents: world.query::<&mut ExternalAction>() }
    }

    fn hand_in(&mut self, world: &mut World) {
        for mut next in self.agents.iter_mut(world) {
            next.0 = Action::from_label(self.rng.random_range(0..3u8));
        }
    }
}

/// One environment count's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchRun {
    /// Environments side by side.
    pub envs: u32,
    /// Ticks timed.
    pub ticks: u64,
    /// Agent-steps per second of wall time.
    pub agent_steps_per_s: f64,
    /// Microseconds per tick of all environments.
    pub us_per_tick: f64,
    /// Microseconds of one core per agent-step: wall time times worker threads, per step.
    pub us_per_agent_step_core: f64,
    /// Share of the tick's time per phase.
    pub phases: BTreeMap<&'static str, f64>,
    /// Resident memory of the process after warm-up, bytes (Linux only).
    pub resident_bytes: Option<f64>,
    /// Resident memory per environment beyond the first, from the difference to the 1-env run
    /// (Linux only; needs the counts to start at 1).
    pub memory_per_env_bytes: Option<f64>,
}

/// Every count's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchReport {
    /// Worker threads.
    pub threads: usize,
    /// The suite.
    pub suite: String,
    /// Who drove.
    pub driver: String,
    /// One per environment count, in order.
    pub runs: Vec<BenchRun>,
}

impl BenchReport {
    /// The figures as a Markdown table.
    pub fn table(&self) -> String {
        let mut out = String::new();
        out.push_str(
            "| envs | ticks | agent-steps/s | us/tick | us/step/core | sense | decide | physics | judge | reset | mem/env |\n",
        );
        out.push_str(
            "|-----:|------:|--------------:|--------:|-------------:|------:|-------:|--------:|------:|------:|--------:|\n",
        );
        for r in &self.runs {
            let pct = |k: &str| 100.0 * r.phases[k];
            let _ = writeln!(
                out,
                "| {:>4} | {:>5} | {:>13.0} | {:>7.1} | {:>12.2} | {:>4.0}% | {:>5.0}% | {:>6.0}% | {:>4.0}% | {:>4.0}% | {:>7} |",
                r.envs,
                r.ticks,
                r.agent_steps_per_s,
                r.us_per_tick,
                r.us_per_agent_step_core,
                pct("sense"),
                pct("decide"),
                pct("physics"),
                pct("judge"),
                pct("reset"),
                r.memory_per_env_bytes.map_or("-".into(), |m| format!("{:.0} KB", m / 1024.0)),
            );
        }
        out
    }
}

fn resident_bytes() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0)
}

/// Measures the tick as `spec` says; `progress` hears one task per environment count.
pub fn bench(spec: &BenchSpec, progress: &dyn Progress) -> Result<BenchReport> {
    ensure!(!spec.envs.is_empty() && spec.envs.iter().all(|&n| n >= 1), "envs needs counts >= 1");
    ensure!(spec.agent_steps >= 1, "agent steps must be at least 1");
    let preset = assets::load_preset(&spec.preset)?;
    let suite = suites::resolve_suite(&spec.suite, &preset)?;
    let backend = sensors::resolve(spec.sensors, &preset);
    sensors::check(backend, progress)?;
    let mut runs = Vec::new();
    let mut baseline = None;
    for &n in &spec.envs {
        let ticks = (spec.agent_steps / n as u64).max(10);
        let warm_up = (ticks / 10).max(2);
        progress.start(&format!("{n} envs"), ticks);
        let external = spec.driver == BenchDriver::External;
        let mut run = EvalRun::with_plugins(
            RunSpec {
                preset: preset.clone(),
                suite: suite.clone(),
                seed: 0,
                // More episodes than the run can finish (each lasts a tick at least): every
                // environment stays busy.
                episodes: (0..n as u64 * (warm_up + ticks + 1)).collect(),
                envs: n,
                driver: spec.driver.name().to_string(),
            },
            |app| {
                sensors::add(app, backend);
                if external {
                    app.add_plugins(ExternalDriverPlugin);
                }
                add_tick_profiler(app);
            },
        )?;
        let mut outside = external.then(|| RandomActions::new(run.app_mut().world_mut()));
        let mut tick = |run: &mut EvalRun| {
            if let Some(outside) = &mut outside {
                outside.hand_in(run.app_mut().world_mut());
            }
            run.tick()
        };
        for _ in 0..warm_up {
            tick(&mut run)?;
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
        for t in 0..ticks {
            tick(&mut run)?;
            if t % 64 == 0 {
                progress.update(t + 1, None);
            }
        }
        let secs = t0.elapsed().as_secs_f64();
        progress.finish();
        let profile = run.app_mut().world().resource::<TickProfile>().clone();
        let total: f64 = profile.spent.iter().map(|d| d.as_secs_f64()).sum::<f64>().max(1e-12);
        let phases = PHASES
            .iter()
            .map(|(name, _)| name)
            .zip(profile.spent)
            .map(|(name, d)| (*name, d.as_secs_f64() / total))
            .collect::<BTreeMap<_, _>>();
        runs.push(BenchRun {
            envs: n,
            ticks,
            agent_steps_per_s: (n as u64 * ticks) as f64 / secs,
            us_per_tick: secs * 1e6 / ticks as f64,
            us_per_agent_step_core: secs * 1e6 * rayon::current_num_threads() as f64 / (n as u64 * ticks) as f64,
            phases,
            resident_bytes: resident,
            memory_per_env_bytes: memory,
        });
    }
    Ok(BenchReport {
        threads: rayon::current_num_threads(),
        suite: spec.suite.clone(),
        driver: spec.driver.name().to_string(),
        runs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_external_driver_hands_in_actions_every_tick() {
        let mut world = World::new();
        let agents: Vec<Entity> = (0..64).map(|_| world.spawn(ExternalAction::default()).id()).collect();
        let mut outside = RandomActions::new(&mut world);
        outside.hand_in(&mut world);
        let actions: Vec<Action> = agents.iter().map(|a| world.get::<ExternalAction>(*a).unwrap().0.unwrap()).collect();
        for action in [Action::Forward, Action::Left, Action::Right] {
            assert!(actions.contains(&action), "{actions:?}");
        }
        // The same seed gives the same actions.
        let mut again = World::new();
        let twins: Vec<Entity> = (0..64).map(|_| again.spawn(ExternalAction::default()).id()).collect();
        RandomActions::new(&mut again).hand_in(&mut again);
        let repeated: Vec<Action> = twins.iter().map(|a| again.get::<ExternalAction>(*a).unwrap().0.unwrap()).collect();
        assert_eq!(actions, repeated);
    }

    #[test]
    fn a_bench_of_random_actions_reports_each_count() {
        let spec =
            BenchSpec { envs: vec![1, 3], agent_steps: 600, driver: BenchDriver::External, ..Default::default() };
        let report = bench(&spec, &crate::Silent).unwrap();
        assert_eq!(report.driver, "external");
        assert_eq!(report.runs.len(), 2);
        for r in &report.runs {
            assert!(r.agent_steps_per_s > 0.0 && r.us_per_agent_step_core > 0.0, "{r:?}");
        }
    }
}
