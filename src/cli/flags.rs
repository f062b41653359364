//! Flags that several subcommands share, declared once with one name and one default, and the
//! progress bars every command draws.

use std::sync::Mutex;

use cavenav_runs::{DriverChoice, Progress, Reflexes, SensorChoice};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

/// The most episodes per suite, environments or steps a flag takes: beyond, a run would not
/// end in a lifetime or its buffers would not fit in memory.
pub const MAX_EPISODES: u64 = 100_000_000;
/// The most environments side by side.
pub const MAX_ENVS: u32 = 65_536;

/// The settings and the sensor backend of a run.
#[derive(Args, Debug, Clone)]
pub struct Setup {
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper", value_name = "NAME|FILE")]
    pub preset: String,
    /// Sensor backend: cpu, gpu (wgpu compute; an error without a GPU) or auto (a hardware GPU
    /// when there is one, else the CPU). The results are the same. Default: the preset's
    /// `sensors.backend` (cpu in `paper`).
    #[arg(long, value_name = "BACKEND")]
    pub sensors: Option<SensorChoice>,
}

/// Environments side by side.
#[derive(Args, Debug, Clone, Copy)]
pub struct Envs {
    /// Environments simulated side by side, 1 to 65536 (results do not depend on it).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=MAX_ENVS as i64), allow_negative_numbers = true)]
    pub envs: u32,
}

/// The evaluation episodes: which suites, how many, under which seed.
#[derive(Args, Debug, Clone)]
pub struct EvalEpisodes {
    /// Suites, comma-separated: test1, test2, test3, random, caves, approach; the mine families
    /// pillars, drifts, loops, chambers, ramps, pinches, mixed (a fresh map each episode); handdrawn
    /// (the hand-drawn maps in turn) or handdrawn/NAME (one of them); or map files.
    #[arg(long, value_delimiter = ',', default_value = "test1,test2,test3,random,caves", value_name = "SUITE,...")]
    pub suite: Vec<String>,
    /// Episodes per suite.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(1..=MAX_EPISODES), allow_negative_numbers = true)]
    pub episodes: u64,
    /// Master seed of the episodes.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub seed: u64,
}

/// The policy driver's rules beyond the network.
#[derive(Args, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReflexFlags {
    /// When a policy drives: move forward whenever the last four actions alternate left and
    /// right, as the authors' evaluator does.
    #[arg(long)]
    pub nudge_oscillation: bool,
    /// When a policy drives: let the network drive alone, as the paper's did. By default the
    /// scripted expert's contact guard runs under it: a forward step that would bring the body
    /// (0.1 cells wider) onto a wall, as the sensors show it, becomes a turn away from it.
    #[arg(long)]
    pub no_contact_guard: bool,
}

impl ReflexFlags {
    /// The rules, refused when no policy drives (they steer a network's actions).
    pub fn for_driver(self, driver: DriverChoice) -> anyhow::Result<Reflexes> {
        let policy = driver == DriverChoice::Policy;
        anyhow::ensure!(policy || !self.nudge_oscillation, "--nudge-oscillation is only used with --driver policy");
        anyhow::ensure!(policy || !self.no_contact_guard, "--no-contact-guard is only used with --driver policy");
        Ok(Reflexes { nudge_oscillation: self.nudge_oscillation, contact_guard: !self.no_contact_guard })
    }
}

/// Drivers selectable on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriverArg {
    /// The scripted expert (sees only its own sensors).
    Expert,
    /// The planner that knows the map and the goal.
    Oracle,
    /// A trained network (`--model FILE`), from the agent's own camera and LiDAR.
    Policy,
    /// The exploring expert: frontier exploration on its own map memory (beyond the paper).
    Explorer,
}

impl From<DriverArg> for DriverChoice {
    fn from(d: DriverArg) -> Self {
        match d {
            DriverArg::Expert => DriverChoice::Expert,
            DriverArg::Oracle => DriverChoice::Oracle,
            DriverArg::Policy => DriverChoice::Policy,
            DriverArg::Explorer => DriverChoice::Explorer,
        }
    }
}

/// Progress bars on stderr (hidden when stderr is not a terminal), one task at a time; notes
/// and warnings are printed above them.
#[derive(Default)]
pub struct Bars {
    bar: Mutex<Option<ProgressBar>>,
}

impl Bars {
    fn with_bar(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(bar) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            f(bar);
        }
    }

    fn print(&self, line: &str) {
        let guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        match guard.as_ref() {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}

impl Progress for Bars {
    fn start(&self, name: &str, total: u64) {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg} ({eta})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_prefix(name.to_string());
        if let Some(old) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).replace(bar) {
            old.finish_and_clear();
        }
    }

    fn update(&self, done: u64, status: Option<&str>) {
        self.with_bar(|bar| {
            bar.set_position(done);
            if let Some(status) = status {
                bar.set_message(status.to_string());
            }
        });
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            bar.finish_and_clear();
        }
    }

    fn note(&self, text: &str) {
        self.print(text);
    }

    fn warn(&self, text: &str) {
        self.print(&format!("warning: {text}"));
    }
}

/// Teachers selectable on the command line.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TeacherArg {
    /// The scripted expert, the paper's teacher.
    #[default]
    Expert,
    /// The exploring expert, on the agent's map memory (beyond the paper).
    Explorer,
}

impl From<TeacherArg> for cavenav_runs::Teacher {
    fn from(t: TeacherArg) -> Self {
        match t {
            TeacherArg::Expert => cavenav_runs::Teacher::Expert,
            TeacherArg::Explorer => cavenav_runs::Teacher::Explorer,
        }
    }
}
