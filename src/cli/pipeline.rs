//! `cavenav pipeline`: the paper's whole method, headless, then DAgger, then the comparison.
//!
//! 1. The scripted expert demonstrates (`cavenav collect --noise`) on the demonstration suites:
//!    now and then a burst of random actions pushes the agent off course, and the expert's labels
//!    show the way back.
//! 2. Behaviour cloning (`cavenav train`) on those demonstrations: `bc.safetensors`.
//! 3. DAgger rounds: the current policy drives, the expert labels every state it visits
//!    (`cavenav collect --driver policy`), the labelled states join the data, and the policy is
//!    fine-tuned on everything so far: `dagger.safetensors`.
//! 4. The expert, the oracle, the BC policy and the DAgger policy are evaluated on the same
//!    episodes (`cavenav eval`), which no training stage ever saw: training episodes come from
//!    master seeds `1000 + round`, evaluation from `--seed` (0). The expert and the oracle are
//!    evaluated on a thread of their own from the start, and BC while DAgger trains, on the
//!    cores the other stages leave idle; the reports are the same as one stage after another.
//!
//! The policies drive with the contact guard (`eval --contact-guard`) unless
//! `--no-contact-guard` is given: in DAgger's rollouts and in the evaluation, and every report
//! says so.
//!
//! Everything lands in `--out`: the datasets, the checkpoints with their loss curves, one
//! evaluation folder per driver, and `report.json` / `report.md` with all four side by side.
//! The same flags give the same bytes.

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::background::Background;
use super::collect::{CollectArgs, DEFAULT_COLLECT_SEED, DemoDriver};
use super::eval::{EvalArgs, evaluate};
use super::frames::FrameCache;
use super::train::{LrSchedule, TrainArgs};
use super::DriverArg;
use crate::report::{EvalReport, SuiteReport, comparison_markdown, write_atomic};
use cavenav_core::{EpisodeEnded, Outcome};

/// Master seed of the validation episodes that pick the DAgger round (neither training nor
/// evaluation uses it).
pub const VALIDATION_SEED: u64 = 2000;

/// The drivers of the report, in table order.
const DRIVERS: [&str; 4] = ["expert", "oracle", "bc", "dagger"];

/// Version of `report.json`'s layout.
pub const PIPELINE_SCHEMA: u32 = 2;

/// Arguments of `cavenav pipeline`. The defaults took 14.7 minutes on 2 EPYC cores of a
/// shared host with other tenants at work (15.6 when busier), 15 on 2 Xeon cores before later speed-ups.
#[derive(Args, Debug, Clone, Serialize)]
pub struct PipelineArgs {
    /// Folder for everything the pipeline writes (created; an existing run there is replaced).
    #[arg(long, default_value = "runs/pipeline", value_name = "DIR")]
    pub out: PathBuf,
    /// Expert demonstrations: `suite=episodes`, comma-separated (never the evaluation's test
    /// maps). `approach` episodes start a short drive from the goal, so that goals in corners and
    /// against walls, rare at the end of a long drive, are demonstrated often: with
    /// `random=200,caves=50` alone, BC reached 99, 83.5 and 75% on test1-3, with `approach=300`
    /// added 97, 94.5 and 88.5%. Caves teach the wall follower that the expert uses there (without
    /// them, and without the guard, DAgger reached 26.5% in caves).
    #[arg(long, default_value = "random=200,caves=50,approach=300", value_name = "SUITE=N,...")]
    pub demos: String,
    /// Exploration noise of the expert's demonstrations (`cavenav collect --noise`).
    #[arg(long, default_value_t = 0.2, value_name = "RATE")]
    pub noise: f32,
    /// Network: `fast` (stride-2 convolutions, previous action as input), `paper` (the
    /// authors' network: about 13x slower), or a ModelConfig file.
    #[arg(long, default_value = "fast", value_name = "NAME|FILE")]
    pub model_config: String,
    /// Behaviour-cloning epochs (DAgger's rounds train on the same demonstrations again).
    #[arg(long, default_value_t = 5)]
    pub epochs: usize,
    /// Samples per SGD step.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// SGD learning rate.
    #[arg(long, default_value_t = 0.02)]
    pub lr: f32,
    /// How the learning rate moves over each training run: BC's, and each DAgger round's
    /// fine-tuning (`cavenav train --lr-schedule`). With `cosine` (and demonstrations on winding
    /// maps alone), DAgger reached 98, 98.5, 94.5 and 95.5% on test1-3 and random (constant:
    /// 99.5, 100, 94.5 and 95.5%).
    #[arg(long, value_enum, default_value_t = LrSchedule::Constant)]
    pub lr_schedule: LrSchedule,
    /// DAgger rounds after behaviour cloning (0: none; `dagger.safetensors` is then the BC net).
    #[arg(long, default_value_t = 3)]
    pub dagger_rounds: u32,
    /// Policy rollouts of each DAgger round: `suite=episodes`, comma-separated (with `caves=30`
    /// instead of 20, DAgger reached 95% in caves but 93.5% on test3, not 85.5 and 95.5%).
    #[arg(long, default_value = "random=90,caves=20,approach=60", value_name = "SUITE=N,...")]
    pub rollouts: String,
    /// Fine-tuning epochs after each DAgger round.
    #[arg(long, default_value_t = 1)]
    pub dagger_epochs: usize,
    /// Frames of each fine-tuning epoch, drawn afresh from all data, demonstrations and every
    /// round's rollouts (`cavenav train --epoch-samples`; 0: all of them, about 290,000 frames
    /// of demonstrations and 160,000 more a round). With 4 BC epochs, 200,000 saved 194 s of
    /// training, but the evaluation took 110 s longer: DAgger fell from 94 and 86.5% to 91 and
    /// 78% on test3 and in caves, and failing episodes run to their step limit.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub dagger_samples: usize,
    /// SGD learning rate of DAgger's fine-tuning (each round starts from the last network).
    #[arg(long, default_value_t = 0.02)]
    pub dagger_lr: f32,
    /// Validation episodes per rollout suite on which every DAgger round's network is scored;
    /// the best one becomes `dagger.safetensors` (0: keep the last round; 100 costs about a
    /// minute per round here, caves episodes being long).
    #[arg(long, default_value_t = 0)]
    pub select_episodes: u64,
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
    /// When a policy drives (DAgger's rollouts, its round selection, the evaluation of BC and
    /// DAgger): move forward whenever the last four actions alternate left and right, as the
    /// authors' evaluator does.
    #[arg(long)]
    pub nudge_oscillation: bool,
    /// Let the networks drive alone. By default the policies drive with `eval --contact-guard`:
    /// a forward step that would bring the body onto a wall the sensors show becomes a turn away
    /// from it (named in every report). Without it networks graze walls: in caves, where the
    /// expert follows the wall, BC on caves alone reached 72.5% unguarded and 79.5% guarded.
    #[arg(long)]
    pub no_contact_guard: bool,
}

impl PipelineArgs {
    /// The policy driver's rules of every policy this run drives.
    fn reflexes(&self) -> super::eval::Reflexes {
        super::eval::Reflexes { nudge_oscillation: self.nudge_oscillation, contact_guard: !self.no_contact_guard }
    }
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
    /// How `dagger.safetensors` was chosen among the rounds.
    selection: &'a Selection,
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
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    super::train::check_lr("--lr", args.lr)?;
    super::train::check_lr("--dagger-lr", args.dagger_lr)?;
    super::collect::check_noise(args.noise)?;
    let demos = parse_counts("--demos", &args.demos)?;
    let rollouts = parse_counts("--rollouts", &args.rollouts)?;
    let started = Instant::now();
    prepare_out(&args.out)?;
    let layout = Layout::new(&args.out);
    let selecting = args.dagger_rounds > 0 && args.select_episodes > 0;
    let stages = 3 + args.dagger_rounds + u32::from(selecting);
    // The teachers need nothing that training makes: they are evaluated on the cores that the
    // stages before the evaluation leave idle, and so is BC while DAgger trains.
    let mut background = Background::default();
    background.start(vec![
        ("expert", eval_args(&args, DriverArg::Expert, None)),
        ("oracle", eval_args(&args, DriverArg::Oracle, None)),
    ])?;
    eprintln!("evaluating the expert and the oracle in the background");
    let mut stage = 0;
    // Each stage starts by collecting the background evaluations that have ended (an error
    // in one stops the run there).
    let mut header = |what: String, background: &mut Background| -> Result<()> {
        background.poll()?;
        stage += 1;
        eprintln!(
            "\n[{stage}/{stages}] {what} ({:.0} s so far)",
            started.elapsed().as_secs_f64()
        );
        Ok(())
    };

    header(format!("expert demonstrations ({}), noise {}", args.demos, args.noise), &mut background)?;
    for (suite, episodes) in &demos {
        super::collect::run(collect_args(&args, suite, *episodes, DemoDriver::Expert, None, DEFAULT_COLLECT_SEED, &layout.demos))?;
    }

    header(format!("behaviour cloning: `{}`, {} epochs", args.model_config, args.epochs), &mut background)?;
    // The frames stay in memory from one training to the next: each round reads only the
    // episodes its rollouts appended.
    let mut frames = FrameCache::default();
    super::train::run_cached(TrainArgs {
        data: vec![layout.demos.clone()],
        model_config: Some(args.model_config.clone()),
        init: None,
        epochs: args.epochs,
        epoch_samples: None,
        batch: args.batch,
        lr: args.lr,
        lr_schedule: args.lr_schedule,
        class_weights: Vec::new(),
        seed: args.seed,
        val: 0.05,
        out: layout.bc.clone(),
    }, &mut frames)?;
    background.start(vec![("bc", eval_args(&args, DriverArg::Policy, Some(&layout.bc)))])?;
    eprintln!("evaluating BC in the background");

    let mut current = layout.bc.clone();
    for round in 1..=args.dagger_rounds {
        header(format!(
            "DAgger round {round}/{}: policy rollouts ({}) labelled by the expert, {} epoch(s) of {} (demonstrations and rollouts)",
            args.dagger_rounds, args.rollouts, args.dagger_epochs, samples_text(args.dagger_samples)
        ), &mut background)?;
        let seed = DEFAULT_COLLECT_SEED + u64::from(round);
        for (suite, episodes) in &rollouts {
            super::collect::run(collect_args(&args, suite, *episodes, DemoDriver::Policy, Some(&current), seed, &layout.dagger_data))?;
        }
        let next = layout.round(round);
        super::train::run_cached(TrainArgs {
            data: vec![layout.demos.clone(), layout.dagger_data.clone()],
            model_config: None,
            init: Some(current.clone()),
            epochs: args.dagger_epochs,
            epoch_samples: (args.dagger_samples > 0).then_some(args.dagger_samples),
            batch: args.batch,
            lr: args.dagger_lr,
            lr_schedule: args.lr_schedule,
            class_weights: Vec::new(),
            seed: args.seed + u64::from(round),
            val: 0.05,
            out: next.clone(),
        }, &mut frames)?;
        current = next;
    }
    drop(frames);
    if selecting {
        header(format!(
            "DAgger: every round's network on {} validation episodes per rollout suite (seed {VALIDATION_SEED})",
            args.select_episodes
        ), &mut background)?;
    }
    let selection = select_round(&args, &layout, &rollouts)?;
    let chosen = match selection.chosen() {
        None | Some(0) => layout.bc.clone(),
        Some(round) => layout.round(round),
    };
    std::fs::copy(&chosen, &layout.dagger)
        .with_context(|| format!("cannot copy {} to {}", chosen.display(), layout.dagger.display()))?;

    header(format!(
        "evaluation: expert, oracle, BC, DAgger on {}, {} episodes each (seed {})",
        args.suites, args.episodes, args.seed
    ), &mut background)?;
    let pending = background.pending();
    if !pending.is_empty() {
        eprintln!("still in the background: {}", pending.join(", "));
    }
    let dagger = evaluate(&eval_args(&args, DriverArg::Policy, Some(&layout.dagger)))?;
    let mut reports = background.finish()?;
    reports.push(("dagger", dagger));
    // Table order, whichever ended first.
    reports.sort_by_key(|(name, _)| DRIVERS.iter().position(|d| d == name));
    for (name, report) in &reports {
        report.write_dir(&layout.eval.join(name))?;
    }
    write_reports(&args, &reports, &selection)?;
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

/// The success rate of every network of the DAgger sequence on validation episodes, and the
/// one kept as `dagger.safetensors`: the best (the later on ties), as Ross et al. (2011) return
/// the best policy of the sequence. Round 0 is the BC network, the sequence's first policy
/// (DAgger's first iteration trains on the expert's data alone). A network's closed-loop
/// success moves a lot from one fine-tuning to the next, more than its validation loss shows.
#[derive(Clone, Debug, Serialize)]
struct Selection {
    /// Validation episodes per rollout suite, and their master seed.
    episodes: u64,
    seed: u64,
    /// `(round, success rate over the rollout suites' validation episodes)`.
    rounds: Vec<(u32, f64)>,
}

impl Selection {
    /// The round kept; 0 (or none scored) is the BC network.
    fn chosen(&self) -> Option<u32> {
        self.rounds
            .iter()
            .fold(None::<(u32, f64)>, |best, &(round, rate)| match best {
                Some((_, b)) if b > rate => best,
                _ => Some((round, rate)),
            })
            .map(|(round, _)| round)
    }

    fn markdown(&self) -> String {
        if self.episodes == 0 {
            return self.rounds.last().map_or_else(String::new, |(round, _)| {
                format!(
                    "\n## DAgger: which round\n\nNo validation episodes (`--select-episodes 0`): \
                     `dagger.safetensors` is the last round's network, round {round}.\n"
                )
            });
        }
        if self.rounds.is_empty() {
            return String::new();
        }
        let mut md = format!(
            "\n## DAgger: which round\n\nSuccess on {} validation episodes per rollout suite (seed {}); \
             `dagger.safetensors` is the best round.\n\n| round | validation success |\n|---:|---:|\n",
            self.episodes, self.seed
        );
        for (round, rate) in &self.rounds {
            let bc = if *round == 0 { " (BC)" } else { "" };
            let mark = if Some(*round) == self.chosen() { " (kept)" } else { "" };
            md.push_str(&format!("| {round}{bc}{mark} | {:.1}% |\n", 100.0 * rate));
        }
        md
    }
}

/// Scores every DAgger round's network on validation episodes of the rollout suites.
fn select_round(args: &PipelineArgs, layout: &Layout, rollouts: &[(String, u64)]) -> Result<Selection> {
    let mut selection = Selection { episodes: args.select_episodes, seed: VALIDATION_SEED, rounds: Vec::new() };
    if args.dagger_rounds == 0 || args.select_episodes == 0 {
        if args.dagger_rounds > 0 {
            selection.rounds.push((args.dagger_rounds, f64::NAN));
        }
        return Ok(selection);
    }
    let suites: Vec<&str> = rollouts.iter().map(|(s, _)| s.as_str()).collect();
    for round in 0..=args.dagger_rounds {
        let model = if round == 0 { layout.bc.clone() } else { layout.round(round) };
        let mut eval = eval_args(args, DriverArg::Policy, Some(&model));
        eval.suite = suites.join(",");
        eval.episodes = args.select_episodes;
        eval.seed = VALIDATION_SEED;
        let report = evaluate(&eval)?;
        let goals: u64 = report.suites.iter().map(|s| s.summary.outcomes.goal).sum();
        let total: u64 = report.suites.iter().map(|s| s.summary.episodes).sum();
        let rate = goals as f64 / total.max(1) as f64;
        eprintln!("round {round}{}: {:.1}% on validation episodes", if round == 0 { " (BC)" } else { "" }, 100.0 * rate);
        selection.rounds.push((round, rate));
    }
    Ok(selection)
}

/// Parses `suite=episodes,...`; every count at least 1, no suite twice.
fn parse_counts(flag: &str, list: &str) -> Result<Vec<(String, u64)>> {
    let mut out: Vec<(String, u64)> = Vec::new();
    for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (suite, count) = item
            .split_once('=')
            .with_context(|| format!("{flag}: `{item}` is not SUITE=EPISODES (e.g. random=100)"))?;
        let count: u64 = count
            .trim()
            .parse()
            .ok()
            .filter(|&n| n >= 1)
            .with_context(|| format!("{flag}: `{item}`: the episode count must be a whole number >= 1"))?;
        let suite = suite.trim().to_string();
        ensure!(!out.iter().any(|(s, _)| *s == suite), "{flag}: suite `{suite}` is listed twice");
        out.push((suite, count));
    }
    ensure!(!out.is_empty(), "{flag} names no suite (e.g. random=100)");
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn collect_args(
    args: &PipelineArgs,
    suite: &str,
    episodes: u64,
    driver: DemoDriver,
    model: Option<&Path>,
    seed: u64,
    out: &Path,
) -> CollectArgs {
    CollectArgs {
        driver,
        model: model.map(Path::to_path_buf),
        suite: suite.to_string(),
        episodes,
        envs: args.envs,
        seed,
        preset: args.preset.clone(),
        sensors: None,
        reflexes: if driver == DemoDriver::Policy { args.reflexes() } else { Default::default() },
        noise: if driver == DemoDriver::Expert { args.noise } else { 0.0 },
        out: out.to_path_buf(),
    }
}

fn eval_args(args: &PipelineArgs, driver: DriverArg, model: Option<&Path>) -> EvalArgs {
    EvalArgs {
        driver,
        model: model.map(Path::to_path_buf),
        reflexes: if driver == DriverArg::Policy { args.reflexes() } else { Default::default() },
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
fn write_reports(args: &PipelineArgs, reports: &[(&'static str, EvalReport)], selection: &Selection) -> Result<()> {
    let json = PipelineReport {
        schema: PIPELINE_SCHEMA,
        settings: args,
        selection,
        drivers: reports.iter().map(|(name, report)| NamedReport { name, report }).collect(),
    };
    let mut text = serde_json::to_string_pretty(&json)?;
    text.push('\n');
    write_atomic(&args.out.join("report.json"), text.as_bytes())?;

    let only: Vec<EvalReport> = reports.iter().map(|(_, r)| r.clone()).collect();
    let mut md = String::from("# cavenav pipeline: the paper's Table 2, with the expert, the oracle, BC and DAgger\n\n");
    let schedule = match args.lr_schedule {
        LrSchedule::Constant => String::new(),
        other => format!(", {} schedule", other.name()),
    };
    let rules = args.reflexes();
    let reflexes = match (rules.nudge_oscillation, rules.contact_guard) {
        (false, false) => "",
        (true, false) => " The policies drive with the oscillation nudge, in DAgger's rollouts too.",
        (false, true) => " The policies drive with the contact guard, in DAgger's rollouts too.",
        (true, true) => " The policies drive with the oscillation nudge and the contact guard, in DAgger's rollouts too.",
    };
    md.push_str(&format!(
        "Training: expert demonstrations `{}` (episodes per suite, seed {}, noise {}), model `{}`, \
         {} BC epochs (batch {}, lr {}{schedule}), {} DAgger rounds of policy rollouts `{}` ({} epoch(s) of {} at lr {} each). \
         Evaluation: {} episodes per suite, seed {} (episodes no training stage saw).{reflexes}\n\n",
        args.demos,
        DEFAULT_COLLECT_SEED,
        args.noise,
        args.model_config,
        args.epochs,
        args.batch,
        args.lr,
        args.dagger_rounds,
        args.rollouts,
        args.dagger_epochs,
        samples_text(args.dagger_samples),
        args.dagger_lr,
        args.episodes,
        args.seed,
    ));
    md.push_str(&comparison_markdown(&only));
    md.push_str(&comparison_with_teachers(reports));
    md.push_str(&selection.markdown());
    md.push_str("\n## Details\n\n");
    for (name, _) in reports {
        md.push_str(&format!("- {name}: [report](eval/{name}/report.md), ![success](eval/{name}/success.svg)\n"));
    }
    md.push_str("\nTraining curves: [BC](bc.svg)");
    if args.dagger_rounds > 0 {
        md.push_str(&format!(", [DAgger, last round](dagger-round{}.svg)", args.dagger_rounds));
    }
    md.push('\n');
    write_atomic(&args.out.join("report.md"), md.as_bytes())
}

/// The paper's Table 2 accuracy per test map (its policy, on its own three maps).
const PAPER_ACCURACY: [(&str, f64); 3] = [("test1", 0.85), ("test2", 0.85), ("test3", 0.80)];

/// Mean steps of `a` and of `b` over the episodes both ended at the goal (same episode index),
/// and how many there were.
fn paired_steps(a: &SuiteReport, b: &SuiteReport) -> Option<(f64, f64, usize)> {
    let goal = |r: &EpisodeEnded| r.outcome == Outcome::Goal;
    let pairs: Vec<(u32, u32)> = a
        .results
        .iter()
        .filter(|r| goal(r))
        .filter_map(|ra| b.results.iter().find(|rb| rb.episode == ra.episode && goal(rb)).map(|rb| (ra.steps, rb.steps)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let mean = |f: fn(&(u32, u32)) -> u32| pairs.iter().map(|p| f64::from(f(p))).sum::<f64>() / n;
    Some((mean(|p| p.0), mean(|p| p.1), pairs.len()))
}

/// Per suite: the policies' success next to the paper's and the teachers', and their steps
/// against the expert's on the episodes both solved.
fn comparison_with_teachers<'a>(reports: &'a [(&'static str, EvalReport)]) -> String {
    let find = |name: &str| reports.iter().find(|(n, _)| *n == name).map(|(_, r)| r);
    let (Some(expert), Some(oracle)) = (find("expert"), find("oracle")) else {
        return String::new();
    };
    let mut out = String::from(
        "\n## Against the paper and the teachers\n\n\
         Success rates; `x oracle` / `x expert` divide by the oracle's / expert's success rate on the same \
         episodes; `steps x expert` is the mean steps of the episodes both the policy and the expert \
         solved, divided by the expert's mean on those episodes.\n\n\
         | Map | paper | expert | oracle | BC | BC steps x expert | DAgger | DAgger x oracle | DAgger x expert | DAgger steps x expert |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let pct = |v: f64| format!("{:.1}%", 100.0 * v);
    for e in &expert.suites {
        let name = e.summary.name.as_str();
        let suite = |r: Option<&'a EvalReport>| r.and_then(|r| r.suites.iter().find(|s| s.summary.name == name));
        let o = suite(Some(oracle));
        let paper = PAPER_ACCURACY.iter().find(|(n, _)| *n == name).map_or("-".into(), |(_, a)| pct(*a));
        let policy = |label: &str| -> (String, String) {
            match suite(find(label)) {
                Some(p) => (
                    pct(p.summary.success_rate),
                    paired_steps(p, e).map_or("-".into(), |(a, b, n)| format!("{:.2} ({n} eps)", a / b)),
                ),
                None => ("-".into(), "-".into()),
            }
        };
        let ratio = |num: Option<&SuiteReport>, den: Option<&SuiteReport>| match (num, den) {
            (Some(n), Some(d)) if d.summary.success_rate > 0.0 => format!("{:.3}", n.summary.success_rate / d.summary.success_rate),
            _ => "-".into(),
        };
        let dagger = suite(find("dagger"));
        let (bc_rate, bc_steps) = policy("bc");
        let (dagger_rate, dagger_steps) = policy("dagger");
        out.push_str(&format!(
            "| {name} | {paper} | {} | {} | {bc_rate} | {bc_steps} | {dagger_rate} | {} | {} | {dagger_steps} |\n",
            pct(e.summary.success_rate),
            o.map_or("-".into(), |o| pct(o.summary.success_rate)),
            ratio(dagger, o),
            ratio(dagger, Some(e)),
        ));
    }
    out
}

/// How many frames each DAgger fine-tuning epoch draws, in words.
fn samples_text(samples: usize) -> String {
    match samples {
        0 => "all frames".to_string(),
        n => format!("{n} frames"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ended(episode: u64, outcome: Outcome, steps: u32) -> EpisodeEnded {
        EpisodeEnded { env: None, episode, seed: episode, outcome, steps, distance: 0.0, oscillating: false }
    }

    #[test]
    fn counts_parse_and_refuse_bad_lists() {
        assert_eq!(
            parse_counts("--demos", "random=150, caves=40").unwrap(),
            vec![("random".to_string(), 150), ("caves".to_string(), 40)]
        );
        for bad in ["random", "random=0", "random=x", "random=1,random=2", ""] {
            let err = parse_counts("--demos", bad).unwrap_err().to_string();
            assert!(err.contains("--demos"), "{bad}: {err}");
        }
    }

    #[test]
    fn steps_are_compared_on_episodes_both_solved() {
        let policy = SuiteReport::new(
            "test1",
            100,
            vec![ended(0, Outcome::Goal, 30), ended(1, Outcome::Goal, 50), ended(2, Outcome::Crash, 5)],
        );
        let expert = SuiteReport::new(
            "test1",
            100,
            vec![ended(0, Outcome::Goal, 20), ended(1, Outcome::Timeout, 100), ended(2, Outcome::Goal, 10)],
        );
        // Only episode 0 was solved by both.
        assert_eq!(paired_steps(&policy, &expert), Some((30.0, 20.0, 1)));
        let none = SuiteReport::new("test1", 100, vec![ended(0, Outcome::Crash, 3)]);
        assert_eq!(paired_steps(&none, &expert), None);
    }

    #[test]
    fn the_round_table_names_the_kept_round_and_never_prints_nan() {
        let scored = Selection { episodes: 100, seed: VALIDATION_SEED, rounds: vec![(0, 0.9), (1, 0.95), (2, 0.95), (3, 0.9)] };
        assert_eq!(scored.chosen(), Some(2), "the later of two equal rounds");
        assert!(scored.markdown().contains("| 2 (kept) | 95.0% |"), "{}", scored.markdown());
        let unscored = Selection { episodes: 0, seed: VALIDATION_SEED, rounds: vec![(3, f64::NAN)] };
        assert_eq!(unscored.chosen(), Some(3));
        let md = unscored.markdown();
        assert!(md.contains("round 3") && !md.contains("NaN"), "{md}");
    }
}
