//! Statistics of a suite's episodes: success rate with a Wilson interval, outcome counts, steps.

use cavenav_core::{EpisodeEnded, Outcome};
use serde::{Deserialize, Serialize};

/// The 95% Wilson score interval of `successes` out of `n` trials, `[low, high]`.
pub fn wilson_interval(successes: u64, n: u64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let n_f = n as f64;
    let p = successes as f64 / n_f;
    let z2 = z * z;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// Counts of each outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutcomeCounts {
    /// Episodes that reached the goal.
    pub goal: u64,
    /// Episodes that ended in a wall.
    pub crash: u64,
    /// Episodes that ran out of steps.
    pub timeout: u64,
}

/// The summary of one suite's episodes, as reports print it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuiteSummary {
    /// Suite name (`test1`, `random`, ...).
    pub name: String,
    /// Number of episodes.
    pub episodes: u64,
    /// Fraction of episodes that reached the goal.
    pub success_rate: f64,
    /// 95% Wilson interval of the success rate.
    pub ci95: [f64; 2],
    /// Mean steps of the successful episodes (`null` when none succeeded).
    pub mean_steps_success: Option<f64>,
    /// Median steps of the successful episodes.
    pub median_steps_success: Option<f64>,
    /// Mean distance driven over all episodes, in cells.
    pub mean_distance: f64,
    /// Outcome counts.
    pub outcomes: OutcomeCounts,
    /// Timeouts during which the agent was alternating left and right.
    pub oscillating_timeouts: u64,
}

impl SuiteSummary {
    /// Summarises `results` (any order) of the suite `name`.
    pub fn new(name: &str, results: &[EpisodeEnded]) -> Self {
        let mut outcomes = OutcomeCounts::default();
        let mut steps: Vec<u32> = Vec::new();
        let mut oscillating_timeouts = 0;
        let mut distance = 0.0f64;
        for r in results {
            distance += r.distance as f64;
            match r.outcome {
                Outcome::Goal => {
                    outcomes.goal += 1;
                    steps.push(r.steps);
                }
                Outcome::Crash => outcomes.crash += 1,
                Outcome::Timeout => {
                    outcomes.timeout += 1;
                    oscillating_timeouts += r.oscillating as u64;
                }
            }
        }
        steps.sort_unstable();
        let n = results.len() as u64;
        let mean_steps_success =
            (!steps.is_empty()).then(|| steps.iter().map(|&s| s as f64).sum::<f64>() / steps.len() as f64);
        let median_steps_success = (!steps.is_empty()).then(|| {
            let m = steps.len() / 2;
            if steps.len() % 2 == 1 {
                steps[m] as f64
            } else {
                (steps[m - 1] as f64 + steps[m] as f64) / 2.0
            }
        });
        Self {
            name: name.to_string(),
            episodes: n,
            success_rate: if n == 0 { 0.0 } else { outcomes.goal as f64 / n as f64 },
            ci95: wilson_interval(outcomes.goal, n),
            mean_steps_success,
            median_steps_success,
            mean_distance: if n == 0 { 0.0 } else { distance / n as f64 },
            outcomes,
            oscillating_timeouts,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_known_values() {
        // 85 of 100: the textbook interval is about [0.767, 0.907].
        let [lo, hi] = wilson_interval(85, 100);
        assert!((lo - 0.7672).abs() < 1e-3 && (hi - 0.9069).abs() < 1e-3, "{lo} {hi}");
        // All successes: the upper bound is 1, the lower bound stays below it.
        let [lo, hi] = wilson_interval(20, 20);
        assert!(hi == 1.0 && lo < 0.9 && lo > 0.8, "{lo}");
    }

    #[test]
    fn summary_counts_outcomes_and_steps() {
        let e = |outcome, steps| EpisodeEnded {
            env: None,
            episode: 0,
            seed: 0,
            outcome,
            steps,
            distance: 1.0,
            oscillating: true,
        };
        let s = SuiteSummary::new(
            "x",
            &[e(Outcome::Goal, 10), e(Outcome::Goal, 30), e(Outcome::Crash, 5), e(Outcome::Timeout, 99)],
        );
        assert_eq!(s.outcomes, OutcomeCounts { goal: 2, crash: 1, timeout: 1 });
        assert_eq!(s.mean_steps_success, Some(20.0));
        assert_eq!(s.oscillating_timeouts, 1);
        assert_eq!(s.success_rate, 0.5);
    }
}
