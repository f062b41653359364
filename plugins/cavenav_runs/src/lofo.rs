//! Leave one family out: for each map family in turn, the pipeline trained on all the others
//! and evaluated on the one left out, beside its teacher and the oracle on the same episodes.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use cavenav_core::Progress;

use crate::collect::Teacher;
use crate::error::ensure;
use crate::pipeline::{pipeline, Counts, NamedReport, PipelineSpec};
use crate::report::write_atomic;
use crate::report::SuiteReport;
use crate::Result;

/// Version of the leave-one-out `report.json`'s layout.
pub const LOFO_SCHEMA: u32 = 1;

/// The families of maps a leave-one-out run goes through by default: the mine families,
/// the paper's winding maps and the caves.
pub const DEFAULT_FAMILIES: [&str; 9] =
    ["random", "caves", "pillars", "drifts", "loops", "chambers", "ramps", "pinches", "mixed"];

/// A leave-one-family-out run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LofoSpec {
    /// The families (generated suites), each left out in turn. At least two.
    pub families: Vec<String>,
    /// Demonstrations per family trained on.
    pub demos: u64,
    /// DAgger rollouts per family trained on, per round.
    pub rollouts: u64,
    /// Everything else of each fold's pipeline (teacher, model, epochs, rounds, evaluation
    /// episodes, seed); its `demos`, `rollouts` and `suites` are set per fold, and `out` is the
    /// folder of the whole run (each fold in `out/FAMILY`).
    pub pipeline: PipelineSpec,
}

impl Default for LofoSpec {
    fn default() -> Self {
        Self {
            families: DEFAULT_FAMILIES.iter().map(|f| f.to_string()).collect(),
            demos: 60,
            rollouts: 20,
            pipeline: PipelineSpec {
                out: PathBuf::from("runs/lofo"),
                teacher: Teacher::Explorer,
                model_config: "memory".into(),
                ..PipelineSpec::default()
            },
        }
    }
}

/// One fold: the family left out and every driver's evaluation on it.
#[derive(Clone, Debug, Serialize)]
pub struct Fold {
    /// The family left out of training, the one evaluated.
    pub left_out: String,
    /// The fold's pipeline evaluations on it (teachers, oracle, BC, DAgger).
    pub drivers: Vec<NamedReport>,
}

/// What [`lofo`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct LofoReport {
    /// [`LOFO_SCHEMA`].
    pub schema: u32,
    /// The run's settings.
    pub settings: LofoSpec,
    /// One per family, in `families` order.
    pub folds: Vec<Fold>,
}

impl LofoSpec {
    /// The pipeline of the fold that leaves `family` out.
    fn fold(&self, family: &str) -> Result<PipelineSpec> {
        let others: Vec<String> = self.families.iter().filter(|f| *f != family).cloned().collect();
        let list = |n: u64| -> Result<Counts> {
            others.iter().map(|f| format!("{f}={n}")).collect::<Vec<_>>().join(",").parse()
        };
        Ok(PipelineSpec {
            out: self.pipeline.out.join(family),
            demos: list(self.demos)?,
            rollouts: list(self.rollouts)?,
            suites: vec![family.to_string()],
            ..self.pipeline.clone()
        })
    }

    /// Checks every setting (and every fold's pipeline) before anything is written.
    pub fn check(&self) -> Result<()> {
        ensure!(self.families.len() >= 2, "leave-one-out needs at least two families, not {:?}", self.families);
        for (i, f) in self.families.iter().enumerate() {
            ensure!(!self.families[..i].contains(f), "family `{f}` is listed twice");
        }
        ensure!(self.demos >= 1 && self.rollouts >= 1, "demos and rollouts per family must be at least 1");
        for family in &self.families {
            self.fold(family)?.check()?;
        }
        Ok(())
    }
}

/// Runs every fold's pipeline in turn and writes `out/report.md` and `out/report.json`: per
/// family left out, DAgger's success on it with its interval and mean steps, beside the
/// teacher and the oracle on the same episodes.
pub fn lofo(spec: &LofoSpec, progress: &dyn Progress) -> Result<LofoReport> {
    spec.check()?;
    let mut folds = Vec::with_capacity(spec.families.len());
    for (i, family) in spec.families.iter().enumerate() {
        progress.note(&format!(
            "\n=== fold {}/{}: trained without `{family}`, evaluated on it",
            i + 1,
            spec.families.len()
        ));
        let report = pipeline(&spec.fold(family)?, progress)?;
        folds.push(Fold { left_out: family.clone(), drivers: report.drivers });
    }
    let report = LofoReport { schema: LOFO_SCHEMA, settings: spec.clone(), folds };
    std::fs::create_dir_all(&spec.pipeline.out)
        .map_err(crate::error::io(format!("cannot create {}", spec.pipeline.out.display())))?;
    let mut json = serde_json::to_string_pretty(&report)?;
    json.push('\n');
    write_atomic(&spec.pipeline.out.join("report.json"), json.as_bytes())?;
    write_atomic(&spec.pipeline.out.join("report.md"), report.markdown().as_bytes())?;
    progress.note(&format!("leave-one-out done: report in {}", spec.pipeline.out.join("report.md").display()));
    Ok(report)
}

impl LofoReport {
    /// The table: one row per family left out.
    pub fn markdown(&self) -> String {
        let s = &self.settings;
        // The name of the teacher's evaluation in each fold: its driver's.
        let teacher = s.pipeline.teacher.driver().name();
        let mut md = String::from("# cavenav: leave one family out\n\n");
        md.push_str(&format!(
            "Each row: the pipeline (teacher `{teacher}`, model `{}`, {} BC epochs, {} DAgger rounds) trained on \
             {} demonstrations and {} rollouts per round of every other family, evaluated on {} episodes of the \
             family left out (seed {}), beside the teacher and the oracle on the same episodes.\n\n",
            s.pipeline.model_config,
            s.pipeline.epochs,
            s.pipeline.dagger_rounds,
            s.demos,
            s.rollouts,
            s.pipeline.episodes,
            s.pipeline.seed
        ));
        md.push_str(&format!(
            "| left out | DAgger | 95% CI | mean steps | BC | {teacher} | oracle | DAgger / {teacher} |\n|---|---:|---|---:|---:|---:|---:|---:|\n"
        ));
        for fold in &self.folds {
            let suite = |name: &str| -> Option<&SuiteReport> {
                fold.drivers.iter().find(|d| d.name == name).and_then(|d| d.report.suites.first())
            };
            let rate =
                |name: &str| suite(name).map_or("-".to_string(), |s| format!("{:.1}%", 100.0 * s.summary.success_rate));
            let (dagger, taught) = (suite("dagger"), suite(teacher));
            let (ci, steps) = dagger.map_or(("-".into(), "-".into()), |d| {
                let [lo, hi] = d.summary.ci95;
                let steps = d.summary.mean_steps_success.map_or("-".into(), |m| format!("{m:.0}"));
                (format!("[{:.1}, {:.1}]%", 100.0 * lo, 100.0 * hi), steps)
            });
            let ratio = match (dagger, taught) {
                (Some(d), Some(t)) if t.summary.success_rate > 0.0 => {
                    format!("{:.3}", d.summary.success_rate / t.summary.success_rate)
                }
                _ => "-".into(),
            };
            md.push_str(&format!(
                "| {} | {} | {ci} | {steps} | {} | {} | {} | {ratio} |\n",
                fold.left_out,
                rate("dagger"),
                rate("bc"),
                rate(teacher),
                rate("oracle")
            ));
        }
        md.push_str("\nEach fold's own report: `FAMILY/report.md`.\n");
        md
    }
}
