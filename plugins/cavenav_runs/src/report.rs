//! Evaluation reports: JSON for machines; a table, Markdown and SVG plots for people; and the
//! merge of sharded runs.
//!
//! A report holds results only (no timings, dates or host names), so the same command gives a
//! byte-identical file. A run split with `--shard I/N` records its shard; [`merge`] joins the
//! N shard files into the report the unsharded run writes, byte for byte: the merged report,
//! like an unsharded one, has no `shard` field at all.

use crate::error::io;
use crate::{Context, Result};
use cavenav_core::{EpisodeEnded, Outcome};
use cavenav_judge::SuiteSummary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Version of the report layout; bumped when a field changes meaning.
///
/// 2: added `episodes` (per suite, all shards together), `shard` and `policy`.
pub const REPORT_SCHEMA: u32 = 2;

/// Largest report file read: about ten million episodes' results.
pub const MAX_REPORT_BYTES: u64 = 1 << 30;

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

/// The trained network that drove a `policy` evaluation, so that reports of different
/// networks are told apart (and refused by [`merge`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyInfo {
    /// The checkpoint's file name (without its folder, which differs between machines).
    pub checkpoint: String,
    /// FNV-1a (64-bit, hex) of the checkpoint file's bytes: its identity.
    pub checkpoint_fnv1a64: String,
    /// Whether alternating left/right was overridden with a forward step.
    pub nudge_oscillation: bool,
    /// Whether the expert's contact guard turned forward steps onto walls into turns.
    #[serde(default)]
    pub contact_guard: bool,
}

/// A whole evaluation: one driver over one or more suites.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// [`REPORT_SCHEMA`].
    pub schema: u32,
    /// Who drove.
    pub driver: String,
    /// The network, for `--driver policy` (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyInfo>,
    /// Preset name.
    pub preset: String,
    /// Master seed.
    pub seed: u64,
    /// Episodes per suite asked for, all shards together (indices `0..episodes`).
    pub episodes: u64,
    /// The slice of the episodes this report holds; absent for a whole run (and a merged one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// One entry per suite, in the order asked for.
    pub suites: Vec<SuiteReport>,
}

/// One of `count` disjoint slices of the episodes: those whose index `% count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Shard {
    /// Which slice, `0..count`.
    pub index: u64,
    /// How many slices.
    pub count: u64,
}

/// A shard that cannot be: what `--shard` was given and why it is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not of the form `I/N`.
    #[error("`{0}` is not a shard: write I/N with whole numbers, e.g. 0/10")]
    Format(String),
    /// `N` is zero.
    #[error("the shard count must be at least 1 (got {index}/0)")]
    ZeroCount {
        /// The index given.
        index: u64,
    },
    /// `I` is not below `N`.
    #[error("shard {index}/{count} does not exist: shards of {count} are numbered 0 to {}", count - 1)]
    IndexTooLarge {
        /// The index given.
        index: u64,
        /// The count given.
        count: u64,
    },
}

impl Shard {
    /// The whole run as a single shard, `0/1`.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Shard `index` of `count`, checked.
    pub fn new(index: u64, count: u64) -> Result<Self, ShardError> {
        if count == 0 {
            return Err(ShardError::ZeroCount { index });
        }
        if index >= count {
            return Err(ShardError::IndexTooLarge { index, count });
        }
        Ok(Self { index, count })
    }

    /// Whether episode `episode` belongs to this shard.
    pub fn contains(&self, episode: u64) -> bool {
        self.count != 0 && episode % self.count == self.index
    }

    /// This shard's episode indices out of `0..total`, ascending.
    pub fn episodes(&self, total: u64) -> Vec<u64> {
        let step = usize::try_from(self.count.max(1)).unwrap_or(usize::MAX);
        (self.index..total).step_by(step).collect()
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = ShardError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let format = || ShardError::Format(s.to_string());
        let (index, count) = s.split_once('/').ok_or_else(format)?;
        let index = index.trim().parse().map_err(|_| format())?;
        let count = count.trim().parse().map_err(|_| format())?;
        Shard::new(index, count)
    }
}

impl SuiteReport {
    /// Builds a suite's report from its results (sorted here).
    pub fn new(name: &str, max_steps: u32, mut results: Vec<EpisodeEnded>) -> Self {
        results.sort_by_key(|r| r.episode);
        Self { summary: SuiteSummary::new(name, &results), max_steps, results }
    }

    /// Mean steps over all episodes, whatever their outcome (`None` without episodes).
    pub fn mean_steps_all(&self) -> Option<f64> {
        let n = self.results.len();
        (n > 0).then(|| self.results.iter().map(|r| r.steps as f64).sum::<f64>() / n as f64)
    }

    /// Steps of the successful episodes, in episode order.
    pub fn success_steps(&self) -> Vec<u32> {
        self.results.iter().filter(|r| r.outcome == Outcome::Goal).map(|r| r.steps).collect()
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

    /// Reads a report written by [`EvalReport::write_json`] (at most [`MAX_REPORT_BYTES`]),
    /// checking its schema.
    pub fn read_json(path: &Path) -> Result<Self, ReportError> {
        let text = cavenav_core::read_capped_to_string(path, MAX_REPORT_BYTES)
            .map_err(|source| ReportError::Read { path: path.to_path_buf(), source })?;
        Self::from_json(&text).map_err(|e| e.at(path))
    }

    /// Parses a report from JSON text; errors name the file as `<text>` until
    /// [`ReportError::at`] names it.
    pub fn from_json(text: &str) -> Result<Self, ReportError> {
        let not_a_report = |reason: String| ReportError::NotAReport { path: PathBuf::from("<text>"), reason };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| not_a_report(format!("not JSON ({e})")))?;
        let schema = value
            .get("schema")
            .and_then(|s| s.as_u64())
            .ok_or_else(|| not_a_report("it has no `schema` number".into()))?;
        if schema != REPORT_SCHEMA as u64 {
            return Err(ReportError::Schema { path: PathBuf::from("<text>"), found: schema });
        }
        let report: Self = serde_json::from_value(value).map_err(|e| not_a_report(e.to_string()))?;
        report.check().map_err(not_a_report)?;
        Ok(report)
    }

    /// Refuses what no run can write: no suite at all, a summary that is not its episodes' (an edited success
    /// rate, an interval out of [0, 1]), an episode beyond the run's count or listed twice, steps
    /// beyond the step limit, a distance that is not a finite non-negative number.
    pub fn check(&self) -> Result<(), String> {
        if self.suites.is_empty() {
            return Err("it holds no suite".into());
        }
        if self.shard.is_some_and(|s| Shard::new(s.index, s.count).is_err()) {
            return Err(format!("impossible shard {}", describe(self.shard)));
        }
        for suite in &self.suites {
            let name = &suite.summary.name;
            let mut seen = std::collections::BTreeSet::new();
            for r in &suite.results {
                let bad = |what: String| Err(format!("suite {name}, episode {}: {what}", r.episode));
                if r.episode >= self.episodes {
                    return bad(format!("beyond the run's {} episodes", self.episodes));
                }
                if !seen.insert(r.episode) {
                    return bad("listed twice".into());
                }
                if r.steps > suite.max_steps {
                    return bad(format!("{} steps, beyond the step limit {}", r.steps, suite.max_steps));
                }
                if !(r.distance.is_finite() && r.distance >= 0.0) {
                    return bad(format!("distance {}", r.distance));
                }
            }
            let recomputed = SuiteReport::new(name, suite.max_steps, suite.results.clone());
            if !same_summary(&recomputed.summary, &suite.summary) {
                return Err(format!(
                    "suite {name}: its summary is not that of its episodes (success {} for {} goals in {} episodes): \
                     the file was edited",
                    suite.summary.success_rate, recomputed.summary.outcomes.goal, recomputed.summary.episodes
                ));
            }
        }
        Ok(())
    }

    /// The driver as a label: the name, and the network for `policy`.
    pub fn driver_label(&self) -> String {
        match &self.policy {
            None => self.driver.clone(),
            Some(p) => {
                let nudge = if p.nudge_oscillation { ", nudged" } else { "" };
                let guard = if p.contact_guard { ", guarded" } else { "" };
                format!("{} ({}{nudge}{guard})", self.driver, p.checkpoint)
            }
        }
    }

    /// The table printed at the end of `cavenav eval`.
    pub fn table(&self) -> String {
        let mut out = String::new();
        let shard = self.shard.map_or(String::new(), |s| format!(" | shard {s}"));
        let _ = writeln!(out, "driver {} | preset {} | seed {}{shard}", self.driver_label(), self.preset, self.seed);
        let _ = writeln!(
            out,
            "| suite  | episodes | success | 95% CI          | mean steps (success) | goal | crash | timeout | oscillating |"
        );
        let _ = writeln!(
            out,
            "|--------|---------:|--------:|-----------------|---------------------:|-----:|------:|--------:|------------:|"
        );
        for s in &self.suites {
            let m = &s.summary;
            let _ = writeln!(
                out,
                "| {:<6} | {:>8} | {:>6.1}% | [{:>5.1}, {:>5.1}]% | {:>20} | {:>4} | {:>5} | {:>7} | {:>11} |",
                m.name,
                m.episodes,
                100.0 * m.success_rate,
                100.0 * m.ci95[0],
                100.0 * m.ci95[1],
                steps_or_dash(m.mean_steps_success),
                m.outcomes.goal,
                m.outcomes.crash,
                m.outcomes.timeout,
                m.oscillating_timeouts,
            );
        }
        out
    }

    /// A Markdown report: the run, the paper's Table 2 (accuracy and average time per map) with
    /// the 95% interval, and the failure breakdown. Deterministic: results only.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "# Evaluation of `{}`\n", md_cell(&self.driver_label()));
        let _ = writeln!(out, "| run | |\n|---|---|");
        let _ = writeln!(out, "| driver | {} |", md_cell(&self.driver));
        if let Some(p) = &self.policy {
            let _ = writeln!(out, "| checkpoint | `{}` (FNV-1a {}) |", md_cell(&p.checkpoint), p.checkpoint_fnv1a64);
            let _ = writeln!(out, "| oscillation nudge | {} |", if p.nudge_oscillation { "on" } else { "off" });
            if p.contact_guard {
                let _ = writeln!(out, "| contact guard | on |");
            }
        }
        let _ = writeln!(out, "| preset | {} |", md_cell(&self.preset));
        let _ = writeln!(out, "| seed | {} |", self.seed);
        let _ = writeln!(out, "| episodes per suite | {} |", self.episodes);
        if let Some(s) = self.shard {
            let _ = writeln!(
                out,
                "| shard | {s}: episodes with index % {} = {} only (`cavenav report merge` joins the shards) |",
                s.count, s.index
            );
        }
        let _ = writeln!(out, "\n## Accuracy and time per map (the paper's Table 2)\n");
        let _ = writeln!(
            out,
            "| Map | Accuracy | 95% CI | Average Time | Median Time | Mean steps, all episodes | Episodes |"
        );
        let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
        for s in &self.suites {
            let m = &s.summary;
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                md_cell(&m.name),
                percent(m.success_rate),
                interval(m.ci95),
                steps_unit(m.mean_steps_success),
                steps_unit(m.median_steps_success),
                steps_unit(s.mean_steps_all()),
                m.episodes,
            );
        }
        let _ = writeln!(
            out,
            "\nAccuracy = successes / episodes (the paper's eq. 1); the 95% CI is the Wilson score \
             interval. Average and Median Time are over the successful episodes, in steps of \
             the simulation (`-` when none succeeded).\n"
        );
        let _ = writeln!(out, "## Failures\n");
        let _ = writeln!(
            out,
            "| Map | Goal | Crash | Timeout | Oscillating timeouts | Step limit | Mean distance (cells) |"
        );
        let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|---:|");
        for s in &self.suites {
            let m = &s.summary;
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {:.1} |",
                md_cell(&m.name),
                m.outcomes.goal,
                m.outcomes.crash,
                m.outcomes.timeout,
                m.oscillating_timeouts,
                s.max_steps,
                m.mean_distance,
            );
        }
        let _ =
            writeln!(out, "\nOscillating timeouts: timeouts during which the agent was alternating left and right.");
        out
    }

    /// Writes the report for people and machines into `dir`: `report.json` (as `--json`),
    /// `report.md` ([`EvalReport::markdown`] with the plots), `success.svg` and `steps.svg`
    /// (see [`crate::plot`]).
    pub fn write_dir(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io(format!("cannot create directory {}", dir.display())))?;
        #[cfg_attr(not(feature = "plots"), allow(unused_mut))]
        let mut md = self.markdown();
        #[cfg(feature = "plots")]
        {
            let success = crate::plot::success_svg(self).map_err(|e| crate::Error::Format(e.to_string()))?;
            let steps = crate::plot::steps_svg(self).map_err(|e| crate::Error::Format(e.to_string()))?;
            md.push_str(
                "\n## Plots\n\n![Success rate per suite with its 95% Wilson interval](success.svg)\n\n\
                 ![Steps of the successful episodes per suite](steps.svg)\n",
            );
            write_atomic(&dir.join("success.svg"), success.as_bytes())?;
            write_atomic(&dir.join("steps.svg"), steps.as_bytes())?;
        }
        self.write_json(&dir.join("report.json"))?;
        write_atomic(&dir.join("report.md"), md.as_bytes())?;
        Ok(())
    }
}

/// Several evaluations side by side: one Markdown table with a row per driver x suite, in the
/// order given (e.g. expert, oracle, then policies).
pub fn comparison_markdown(reports: &[EvalReport]) -> String {
    let mut out = String::new();
    let same = |f: fn(&EvalReport) -> String| reports.windows(2).all(|w| f(&w[0]) == f(&w[1]));
    let common_run = same(|r| r.preset.clone()) && same(|r| r.seed.to_string());
    if let (true, Some(first)) = (common_run, reports.first()) {
        let _ = writeln!(out, "preset `{}`, seed {}\n", md_cell(&first.preset), first.seed);
    }
    let _ = writeln!(out, "| Driver | Map | Accuracy | 95% CI | Average Time | Crash | Timeout | Episodes |");
    let _ = writeln!(out, "|---|---|---:|---:|---:|---:|---:|---:|");
    for r in reports {
        let mut label = r.driver_label();
        if !common_run {
            let _ = write!(label, " [preset {}, seed {}]", r.preset, r.seed);
        }
        if let Some(s) = r.shard {
            let _ = write!(label, " [shard {s}]");
        }
        for s in &r.suites {
            let m = &s.summary;
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                md_cell(&label),
                md_cell(&m.name),
                percent(m.success_rate),
                interval(m.ci95),
                steps_unit(m.mean_steps_success),
                m.outcomes.crash,
                m.outcomes.timeout,
                m.episodes,
            );
        }
    }
    out
}

/// Why reports cannot be read or merged; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a cavenav report.
    #[error("{} is not a cavenav report: {reason}", path.display())]
    NotAReport {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The file is a report of another layout.
    #[error("{} has report schema {found}; this cavenav reads schema {REPORT_SCHEMA} (rerun the evaluation)", path.display())]
    Schema {
        /// The file.
        path: PathBuf,
        /// Its schema.
        found: u64,
    },
    /// Nothing to merge.
    #[error("no reports to merge")]
    NoInputs,
    /// Two files are of different runs.
    #[error("{} does not fit {}: its {field} is {found}, but {expected} there", path.display(), first.display())]
    Mismatch {
        /// The file that does not fit.
        path: PathBuf,
        /// The first file, which the others are compared with.
        first: PathBuf,
        /// Which field differs.
        field: &'static str,
        /// Its value in `path`.
        found: String,
        /// Its value in `first`.
        expected: String,
    },
    /// Two files split the episodes differently.
    #[error("{} is {found} but {} is {expected}: shards of different splits overlap or leave gaps", path.display(), first.display())]
    SplitMismatch {
        /// The file that does not fit.
        path: PathBuf,
        /// The first file.
        first: PathBuf,
        /// Its shard, in words.
        found: String,
        /// The first file's shard, in words.
        expected: String,
    },
    /// Two files hold the same shard.
    #[error("{} and {} are both shard {shard}: their episodes overlap", path.display(), other.display())]
    Overlap {
        /// The second file with the shard.
        path: PathBuf,
        /// The first file with the shard.
        other: PathBuf,
        /// The shard.
        shard: Shard,
    },
    /// Shards are missing.
    #[error("{how_many} of {count} shards missing (shard {missing}): their episodes are in none of {given}")]
    Missing {
        /// The files given, comma-separated.
        given: String,
        /// How many shards are missing.
        how_many: u64,
        /// The shard count.
        count: u64,
        /// The first missing shard indices, comma-separated.
        missing: String,
    },
    /// A file does not hold exactly its shard's episodes.
    #[error("{}, suite {suite}: {detail}", path.display())]
    Episodes {
        /// The file.
        path: PathBuf,
        /// The suite.
        suite: String,
        /// What is wrong.
        detail: String,
    },
}

impl ReportError {
    /// The same error naming `path` as the file.
    pub fn at(mut self, file: &Path) -> Self {
        match &mut self {
            Self::Read { path, .. }
            | Self::NotAReport { path, .. }
            | Self::Schema { path, .. }
            | Self::Episodes { path, .. } => *path = file.to_path_buf(),
            _ => {}
        }
        self
    }
}

/// Merges the reports of the shards of one run (`(file, report)`, any order) into the report
/// of the whole run, byte-identical to the unsharded run's. Refuses reports of different runs
/// (driver, network, preset, seed, episodes, suites), shards of different splits, the same
/// shard twice, missing shards, and a file whose episodes are not exactly its shard's. A report
/// without a shard counts as shard `0/1`.
pub fn merge(inputs: &[(PathBuf, EvalReport)]) -> Result<EvalReport, ReportError> {
    let (first_path, first) = inputs.first().ok_or(ReportError::NoInputs)?;
    let split = first.shard.unwrap_or(Shard::WHOLE);
    let mut holder: BTreeMap<u64, &PathBuf> = BTreeMap::new();
    for (path, report) in inputs {
        check_same_run(path, report, first_path, first)?;
        let shard = report.shard.unwrap_or(Shard::WHOLE);
        if Shard::new(shard.index, shard.count).is_err() {
            return Err(ReportError::NotAReport { path: path.clone(), reason: format!("impossible shard {shard}") });
        }
        if shard.count != split.count {
            return Err(ReportError::SplitMismatch {
                path: path.clone(),
                first: first_path.clone(),
                found: describe(report.shard),
                expected: describe(first.shard),
            });
        }
        if let Some(other) = holder.insert(shard.index, path) {
            return Err(ReportError::Overlap { path: path.clone(), other: other.clone(), shard });
        }
        check_episodes(path, report, shard)?;
    }
    let how_many = split.count - holder.len() as u64;
    if how_many > 0 {
        // At most `inputs.len()` indices are present, so the first few missing come quickly.
        let mut missing: Vec<String> =
            (0..split.count).filter(|i| !holder.contains_key(i)).take(8).map(|i| i.to_string()).collect();
        if how_many > 8 {
            missing.push("...".into());
        }
        let mut given: Vec<String> = holder.values().take(4).map(|p| p.display().to_string()).collect();
        if holder.len() > 4 {
            given.push(format!("and {} more", holder.len() - 4));
        }
        let given = given.join(", ");
        return Err(ReportError::Missing { given, how_many, count: split.count, missing: missing.join(", ") });
    }
    let suites = first
        .suites
        .iter()
        .enumerate()
        .map(|(i, suite)| {
            let results = inputs.iter().flat_map(|(_, r)| r.suites[i].results.iter().cloned()).collect();
            SuiteReport::new(&suite.summary.name, suite.max_steps, results)
        })
        .collect();
    Ok(EvalReport { shard: None, suites, ..first.clone() })
}

/// Checks that `report` (from `path`) is of the same run as `first`.
fn check_same_run(path: &Path, report: &EvalReport, first_path: &Path, first: &EvalReport) -> Result<(), ReportError> {
    let suites = |r: &EvalReport| {
        r.suites.iter().map(|s| format!("{} ({} steps)", s.summary.name, s.max_steps)).collect::<Vec<_>>().join(", ")
    };
    let policy = |r: &EvalReport| {
        r.policy.as_ref().map_or("none".to_string(), |p| {
            let nudge = if p.nudge_oscillation { "on" } else { "off" };
            let guard = if p.contact_guard { "on" } else { "off" };
            format!(
                "{} (FNV-1a {}, oscillation nudge {nudge}, contact guard {guard})",
                p.checkpoint, p.checkpoint_fnv1a64
            )
        })
    };
    let fields: [(&'static str, String, String); 6] = [
        ("schema", report.schema.to_string(), first.schema.to_string()),
        ("driver", report.driver.clone(), first.driver.clone()),
        ("policy", policy(report), policy(first)),
        ("preset", report.preset.clone(), first.preset.clone()),
        ("seed", report.seed.to_string(), first.seed.to_string()),
        ("episodes per suite", report.episodes.to_string(), first.episodes.to_string()),
    ];
    let fields = fields.into_iter().chain([("suites", suites(report), suites(first))]);
    for (field, found, expected) in fields {
        if found != expected {
            return Err(ReportError::Mismatch {
                path: path.to_path_buf(),
                first: first_path.to_path_buf(),
                field,
                found,
                expected,
            });
        }
    }
    Ok(())
}

/// Checks that every suite of `report` holds exactly the episodes of `shard`, each once.
fn check_episodes(path: &Path, report: &EvalReport, shard: Shard) -> Result<(), ReportError> {
    let expected = shard.episodes(report.episodes);
    for suite in &report.suites {
        let error = |detail: String| ReportError::Episodes {
            path: path.to_path_buf(),
            suite: suite.summary.name.clone(),
            detail,
        };
        let mut found: Vec<u64> = suite.results.iter().map(|r| r.episode).collect();
        found.sort_unstable();
        if let Some(w) = found.windows(2).find(|w| w[0] == w[1]) {
            return Err(error(format!("episode {} appears twice", w[0])));
        }
        if let Some(&e) = found.iter().find(|&&e| e >= report.episodes || !shard.contains(e)) {
            return Err(error(format!("episode {e} does not belong to shard {shard} of {} episodes", report.episodes)));
        }
        if let Some(e) = expected.iter().find(|e| found.binary_search(e).is_err()) {
            return Err(error(format!("episode {e} of shard {shard} is missing")));
        }
        if suite.summary.episodes != found.len() as u64 {
            return Err(error(format!("it says {} episodes but holds {}", suite.summary.episodes, found.len())));
        }
    }
    Ok(())
}

/// A report's shard in words, for errors.
fn describe(shard: Option<Shard>) -> String {
    shard.map_or("a whole run (not sharded)".to_string(), |s| format!("shard {s}"))
}

fn steps_or_dash(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.0}"))
}

fn steps_unit(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.0} steps"))
}

fn percent(p: f64) -> String {
    format!("{:.1}%", 100.0 * p)
}

fn interval(ci: [f64; 2]) -> String {
    format!("{:.1}–{:.1}%", 100.0 * ci[0], 100.0 * ci[1])
}

/// Whether two summaries agree: counts exactly, figures to 1e-9 (JSON may round a float's last
/// bit).
fn same_summary(a: &SuiteSummary, b: &SuiteSummary) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0);
    let close_opt = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => close(x, y),
        (x, y) => x.is_none() && y.is_none(),
    };
    a.name == b.name
        && a.episodes == b.episodes
        && a.outcomes == b.outcomes
        && a.oscillating_timeouts == b.oscillating_timeouts
        && close(a.success_rate, b.success_rate)
        && close(a.ci95[0], b.ci95[0])
        && close(a.ci95[1], b.ci95[1])
        && close(a.mean_distance, b.mean_distance)
        && close_opt(a.mean_steps_success, b.mean_steps_success)
        && close_opt(a.median_steps_success, b.median_steps_success)
}

/// Text made safe for a Markdown table cell.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// Writes `bytes` to `path` via a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io(format!("cannot create directory {}", dir.display())))?;
    let name = path.file_name().with_context(|| format!("{} is not a file path", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    std::fs::write(&tmp, bytes).map_err(io(format!("cannot write {}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(io(format!("cannot write {}", path.display())))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ended(episode: u64, outcome: Outcome, steps: u32) -> EpisodeEnded {
        EpisodeEnded {
            env: None,
            episode,
            seed: episode * 7,
            outcome,
            steps,
            distance: 0.1 * steps as f32,
            oscillating: false,
        }
    }

    /// A report of `total` episodes per suite, holding those of `shard`.
    fn report(total: u64, shard: Option<Shard>, seed: u64) -> EvalReport {
        let episodes = shard.unwrap_or(Shard::WHOLE).episodes(total);
        let suite = |name: &str| {
            let results = episodes
                .iter()
                .map(|&e| ended(e, if e % 4 == 3 { Outcome::Timeout } else { Outcome::Goal }, 100 + e as u32))
                .collect();
            SuiteReport::new(name, 2000, results)
        };
        EvalReport {
            schema: REPORT_SCHEMA,
            driver: "expert".into(),
            policy: None,
            preset: "paper".into(),
            seed,
            episodes: total,
            shard,
            suites: vec![suite("test1"), suite("random")],
        }
    }

    fn shards(total: u64, count: u64) -> Vec<(PathBuf, EvalReport)> {
        (0..count)
            .map(|i| (PathBuf::from(format!("s{i}.json")), report(total, Some(Shard::new(i, count).unwrap()), 0)))
            .collect()
    }

    #[test]
    fn shards_parse_and_are_checked() {
        assert_eq!("2/5".parse::<Shard>(), Ok(Shard { index: 2, count: 5 }));
        assert_eq!("3/3".parse::<Shard>(), Err(ShardError::IndexTooLarge { index: 3, count: 3 }));
        assert_eq!("0/0".parse::<Shard>(), Err(ShardError::ZeroCount { index: 0 }));
        for bad in ["x", "1", "1/", "/2", "-1/2", "1/2/3", "a/b"] {
            assert!(matches!(bad.parse::<Shard>(), Err(ShardError::Format(_))), "{bad}");
        }
        assert!("3/3".parse::<Shard>().unwrap_err().to_string().contains("0 to 2"));
    }

    #[test]
    fn shards_partition_the_episodes() {
        let mut all: Vec<u64> = (0..3).flat_map(|i| Shard::new(i, 3).unwrap().episodes(10)).collect();
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert_eq!(Shard::new(1, 3).unwrap().episodes(10), vec![1, 4, 7]);
        assert!(Shard::new(2, 3).unwrap().episodes(2).is_empty());
    }

    #[test]
    fn merged_shards_equal_the_whole_run_byte_for_byte() {
        let whole = report(11, None, 0);
        let mut parts = shards(11, 4);
        parts.reverse();
        // Through JSON, as files would go.
        let parts: Vec<_> = parts.into_iter().map(|(p, r)| (p, EvalReport::from_json(&r.to_json()).unwrap())).collect();
        let merged = merge(&parts).unwrap();
        assert_eq!(merged.to_json(), whole.to_json());
        assert!(!merged.to_json().contains("shard"));
    }

    #[test]
    fn merge_refuses_what_does_not_fit() {
        let err = |inputs: &[(PathBuf, EvalReport)]| merge(inputs).unwrap_err().to_string();
        let mut parts = shards(9, 3);
        parts[2].1.seed = 5;
        let e = err(&parts);
        assert!(e.contains("s2.json") && e.contains("seed") && e.contains("s0.json"), "{e}");

        let mut parts = shards(9, 3);
        parts[1] = (PathBuf::from("dup.json"), parts[0].1.clone());
        let e = err(&parts);
        assert!(e.contains("dup.json") && e.contains("s0.json") && e.contains("overlap"), "{e}");

        let parts = shards(9, 3)[..2].to_vec();
        let e = err(&parts);
        assert!(e.contains("1 of 3 shards missing (shard 2)"), "{e}");

        let mut parts = shards(9, 3);
        parts[1].1.shard = Some(Shard::new(1, 2).unwrap());
        assert!(err(&parts).contains("different splits"));

        let mut parts = shards(9, 3);
        parts[1].1.suites[1].results.pop();
        let e = err(&parts);
        assert!(e.contains("s1.json") && e.contains("random") && e.contains("episode 7"), "{e}");

        let mut parts = shards(9, 3);
        for (i, (_, part)) in parts.iter_mut().enumerate() {
            part.policy = Some(PolicyInfo {
                checkpoint: "net.safetensors".into(),
                checkpoint_fnv1a64: "0123456789abcdef".into(),
                nudge_oscillation: false,
                contact_guard: i == 1,
            });
        }
        let e = err(&parts);
        assert!(e.contains("s1.json") && e.contains("contact guard on") && e.contains("contact guard off"), "{e}");

        let mut parts = shards(9, 3);
        parts[0].1.suites.pop();
        assert!(err(&parts[..]).contains("suites"));
        assert!(matches!(merge(&[]), Err(ReportError::NoInputs)));
    }

    #[test]
    fn non_reports_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.json");
        for (text, needle) in [("nope", "not JSON"), ("{\"a\": 1}", "schema"), ("{\"schema\": 2}", "missing field")] {
            std::fs::write(&path, text).unwrap();
            let e = EvalReport::read_json(&path).unwrap_err().to_string();
            assert!(e.contains("x.json") && e.contains(needle), "{e}");
        }
        std::fs::write(&path, "{\"schema\": 1}").unwrap();
        let e = EvalReport::read_json(&path).unwrap_err().to_string();
        assert!(e.contains("x.json") && e.contains("schema 1"), "{e}");
    }

    #[test]
    fn markdown_has_table_2_and_the_failures() {
        let md = report(8, None, 0).markdown();
        assert!(md.contains("| Map | Accuracy | 95% CI | Average Time |"), "{md}");
        // 8 episodes, 3 and 7 time out: 75% accuracy; successes take 100+e steps.
        let mean = [0, 1, 2, 4, 5, 6].iter().map(|&e| 100.0 + e as f64).sum::<f64>() / 6.0;
        assert!(md.contains("| test1 | 75.0% | ") && md.contains(&format!("{mean:.0} steps")), "{md}");
        assert!(md.contains("| random | 6 | 0 | 2 | 0 | 2000 |"), "{md}");
        assert!(!md.contains("shard"));
        let part = report(8, Some(Shard::new(1, 2).unwrap()), 0).markdown();
        assert!(part.contains("shard | 1/2"), "{part}");
    }

    #[test]
    fn comparison_has_a_row_per_driver_and_suite() {
        let expert = report(4, None, 0);
        let mut oracle = report(4, None, 0);
        oracle.driver = "oracle".into();
        let table = comparison_markdown(&[expert, oracle]);
        let rows: Vec<&str> =
            table.lines().filter(|l| l.starts_with("| expert") || l.starts_with("| oracle")).collect();
        assert_eq!(rows.len(), 4, "{table}");
        assert!(rows[0].contains("test1") && rows[3].starts_with("| oracle | random"), "{table}");
        assert!(table.starts_with("preset `paper`, seed 0"), "{table}");
    }
}
