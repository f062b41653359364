//! Evaluation reports: JSON for machines, a table for people.

use anyhow::{Context, Result};
use cavenav_core::EpisodeEnded;
use cavenav_judge::SuiteSummary;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// Version of the report layout; bumped when a field changes meaning.
pub const REPORT_SCHEMA: u32 = 1;

/// One suite's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    /// The summary (name, episodes, success rate, interval, steps, outcomes).
    #[serde(flatten)]
    pub summary: SuiteSummary,
    /// The step limit the suite ran under.
    pub max_steps: u32,
    /// Every episode, sorted by index.
    pub results: Vec<EpisodeEnded>,
}

/// A whole evaluation: one driver over one or more suites. Holds results only (no timings or
/// dates), so the same command gives a byte-identical file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// [`REPORT_SCHEMA`].
    pub schema: u32,
    /// Who drove.
    pub driver: String,
    /// Preset name.
    pub preset: String,
    /// Master seed.
    pub seed: u64,
    /// One entry per suite, in the order asked for.
    pub suites: Vec<SuiteReport>,
}

impl SuiteReport {
    /// Builds a suite's report from its results (sorted here).
    pub fn new(name: &str, max_steps: u32, mut results: Vec<EpisodeEnded>) -> Self {
        results.sort_by_key(|r| r.episode);
        Self { summary: SuiteSummary::new(name, &results), max_steps, results }
    }
}

impl EvalReport {
    /// Pretty JSON, newline-terminated.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("reports always serialise");
        s.push('\n');
        s
    }

    /// Writes the JSON to `path` (through a temporary file, so a crash leaves no half report).
    pub fn write_json(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_json().as_bytes())
    }

    /// The table printed at the end of `cavenav eval`.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "driver {} | preset {} | seed {}",
            self.driver, self.preset, self.seed
        );
        let _ = writeln!(
            out,
            "| suite  | episodes | success | 95% CI        | mean steps (success) | goal | crash | timeout | oscillating |"
        );
        let _ = writeln!(
            out,
            "|--------|---------:|--------:|---------------|---------------------:|-----:|------:|--------:|------------:|"
        );
        for s in &self.suites {
            let m = &s.summary;
            let steps = m.mean_steps_success.map_or("-".to_string(), |v| format!("{v:.0}"));
            let _ = writeln!(
                out,
                "| {:<6} | {:>8} | {:>6.1}% | [{:>5.1}, {:>5.1}]% | {:>20} | {:>4} | {:>5} | {:>7} | {:>11} |",
                m.name,
                m.episodes,
                100.0 * m.success_rate,
                100.0 * m.ci95[0],
                100.0 * m.ci95[1],
                steps,
                m.outcomes.goal,
                m.outcomes.crash,
                m.outcomes.timeout,
                m.oscillating_timeouts,
            );
        }
        out
    }
}

/// Writes `bytes` to `path` via a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create directory {}", dir.display()))?;
    let name = path.file_name().with_context(|| format!("{} is not a file path", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
