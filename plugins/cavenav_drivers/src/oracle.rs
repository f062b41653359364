//! The oracle: plans the shortest feasible path once per episode (it knows the whole map and
//! the goal), then follows it with the paper's three actions.
//!
//! # Following a leg with quantised headings
//! The agent only faces its start heading plus multiples of the turn step (5 degrees), so a leg
//! at an arbitrary angle lies between two reachable headings. Turning whenever the bearing to
//! the waypoint is more than half a step off would chatter between those two headings on every
//! other tick (each forward step moves the bearing back across the threshold), doubling the
//! episode's length. The controller instead keeps a *lane* around each leg:
//! 1. at the start of a leg it turns in place (the shorter way) until its heading is within half
//!    a turn step of the leg's direction;
//! 2. it then goes forward, and turns one step back toward the leg only when its distance from
//!    the leg's line reaches the lane's half-width while moving outward; it thus zigzags between
//!    the lane's edges, one turn every few cells;
//! 3. it moves on to the next leg once it is within half a forward step of the waypoint along
//!    the leg (or past it).
//!
//! It never strays more than [`OracleConfig::deviation`] from the planned legs (the lane, one
//! step's drift, and half a step of overshoot at a waypoint), and the planner keeps
//! [`OracleConfig::margin`], which must exceed that, between the legs and the walls: the oracle
//! never touches a wall.
//!
//! # Narrow passages
//! If no path keeps the margin, the oracle plans again with [`OracleConfig::narrow_margin`] (on
//! a lattice twice as fine, and ending only `narrow_margin` into the goal cell) and follows
//! that plan in a lane of [`OracleConfig::narrow_lane_half_width`]: it passes gaps down to
//! about `2 * (radius + narrow_margin)` wide, at the price of a turn every cell or two.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use cavenav_core::{Action, Agent, AgentSettings, CaveMap, Environment, Episode, EpisodeStatus, InEnv, Pose, Preset};
use glam::Vec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::plan::{path_length, plan_path, PlanError, PlanSettings};

/// Headings closer than this (degrees) count as equal, absorbing `f32` drift after many turns.
const HEADING_EPS_DEG: f32 = 1e-3;

/// How the oracle plans and follows. The defaults suit the paper's agent (radius 1, step 0.1,
/// turns of 5 degrees): a deviation of at most 0.17 cells within a 0.25-cell margin, and
/// 0.063 within 0.08 in narrow passages.
#[derive(Resource, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleConfig {
    /// Clearance the planned legs keep from walls beyond the body radius, in cells. Must exceed
    /// the deviation for `lane_half_width`.
    pub margin: f32,
    /// Half-width of the lane the controller keeps around each leg, in cells. Wider lanes turn
    /// less often (one turn per `2 * lane / sin(angle off the leg)` cells) but need more margin.
    pub lane_half_width: f32,
    /// The margin of the second attempt, for maps where no path keeps `margin`; that attempt
    /// also searches a lattice twice as fine (at most 8 per cell) and ends the path
    /// `min(narrow_margin, goal_reach)` into the goal cell. At most `margin`; equal to it,
    /// there is no second attempt. Must exceed the deviation for `narrow_lane_half_width`.
    pub narrow_margin: f32,
    /// The lane's half-width when following a plan made with `narrow_margin`.
    pub narrow_lane_half_width: f32,
    /// How far into the goal cell the plan ends, in cells (see [`PlanSettings::goal_reach`]).
    /// Must exceed the deviation, so that passing the last waypoint touches the goal.
    pub goal_reach: f32,
    /// Lattice positions per cell along each axis for the planner, `1..=8`.
    pub subdivisions: u32,
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self {
            margin: 0.25,
            lane_half_width: 0.15,
            narrow_margin: 0.08,
            narrow_lane_half_width: 0.03,
            goal_reach: 0.25,
            subdivisions: 4,
        }
    }
}

impl OracleConfig {
    /// The farthest the controller's body centre strays from the planned legs when it keeps a
    /// lane of `lane_half_width`, in cells: the lane plus one step's outward drift, combined
    /// with half a forward step of overshoot at a waypoint.
    pub fn deviation(lane_half_width: f32, agent: &AgentSettings) -> f32 {
        let drift = agent.forward_step * agent.turn_step_deg.to_radians().sin();
        (lane_half_width + drift).hypot(agent.forward_step / 2.0)
    }

    /// Checks the values against each other and against the agent.
    pub fn validate(&self, agent: &AgentSettings) -> Result<(), PlanError> {
        let bad = |name, value: f32, why| Err(PlanError::BadSettings { name, value, why });
        const EXCEED: &str = "must exceed the deviation hypot(lane + forward_step * sin(turn_step), forward_step / 2)";
        for (name, lane) in [
            ("oracle.lane_half_width", self.lane_half_width),
            ("oracle.narrow_lane_half_width", self.narrow_lane_half_width),
        ] {
            if !(lane > 0.0 && lane.is_finite()) {
                return bad(name, lane, "must be positive");
            }
        }
        let deviation = Self::deviation(self.lane_half_width, agent);
        if self.margin.is_nan() || self.margin <= deviation {
            return bad("oracle.margin", self.margin, EXCEED);
        }
        if self.narrow_margin.is_nan() || self.narrow_margin <= Self::deviation(self.narrow_lane_half_width, agent) {
            return bad("oracle.narrow_margin", self.narrow_margin, EXCEED);
        }
        if self.narrow_margin > self.margin {
            return bad("oracle.narrow_margin", self.narrow_margin, "must not exceed oracle.margin");
        }
        if self.goal_reach.is_nan() || self.goal_reach <= deviation {
            return bad("oracle.goal_reach", self.goal_reach, EXCEED);
        }
        self.plan_settings(agent).validate()?;
        self.narrow_plan_settings(agent).validate()
    }

    /// The planner settings of the first attempt.
    pub fn plan_settings(&self, agent: &AgentSettings) -> PlanSettings {
        PlanSettings {
            radius: agent.radius,
            margin: self.margin,
            goal_reach: self.goal_reach,
            subdivisions: self.subdivisions,
        }
    }

    /// The planner settings of the second attempt, in narrow passages.
    pub fn narrow_plan_settings(&self, agent: &AgentSettings) -> PlanSettings {
        PlanSettings {
            radius: agent.radius,
            margin: self.narrow_margin,
            goal_reach: self.goal_reach.min(self.narrow_margin),
            subdivisions: (self.subdivisions * 2).clamp(1, 8),
        }
    }
}

/// An agent's plan and its progress along it: kept on the agent entity by [`decide_oracle`],
/// replanned when its environment's episode (index or seed) or map changes.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct OraclePlan {
    /// Index of the episode the plan was made for.
    pub episode: u64,
    /// Seed of the episode the plan was made for.
    pub seed: u64,
    /// The waypoints, the agent's position at planning time first. Empty when planning failed.
    pub waypoints: Vec<Vec2>,
    /// Index of the waypoint being driven to (`waypoints.len()` once all are passed).
    pub next: usize,
    /// Whether the heading has settled on the current leg (step 1 of the controller is done).
    pub aligned: bool,
    /// The goal cell's centre, aimed at once the waypoints are exhausted.
    pub goal_centre: Option<Vec2>,
    /// Half-width of the lane kept around each leg, in cells.
    pub lane_half_width: f32,
    /// Why planning failed; the agent then turns in place (it cannot crash, the episode times out).
    pub failure: Option<PlanError>,
}

impl OraclePlan {
    /// Plans from `start` on `map` (episode fields zero: see [`OraclePlan::for_episode`]). A
    /// failure is recorded in [`OraclePlan::failure`], never panics.
    pub fn plan(map: &CaveMap, start: Vec2, agent: &AgentSettings, config: &OracleConfig) -> Self {
        let goal_centre = map.goal().map(|g| g.as_vec2() + Vec2::splat(0.5));
        let planned = config.validate(agent).and_then(|()| match plan_path(map, start, &config.plan_settings(agent)) {
            Err(PlanError::Unreachable { .. }) if config.narrow_margin < config.margin => {
                plan_path(map, start, &config.narrow_plan_settings(agent))
                    .map(|path| (path, config.narrow_lane_half_width))
            }
            other => other.map(|path| (path, config.lane_half_width)),
        });
        match planned {
            Ok((waypoints, lane)) => Self::from_waypoints(waypoints, goal_centre, lane),
            Err(failure) => {
                Self { failure: Some(failure), ..Self::from_waypoints(Vec::new(), goal_centre, config.lane_half_width) }
            }
        }
    }

    /// A plan along given waypoints (the first is where the agent stands).
    pub fn from_waypoints(waypoints: Vec<Vec2>, goal_centre: Option<Vec2>, lane_half_width: f32) -> Self {
        Self { episode: 0, seed: 0, waypoints, next: 1, aligned: false, goal_centre, lane_half_width, failure: None }
    }

    /// The same plan, tagged with the episode it belongs to.
    pub fn for_episode(self, episode: &Episode) -> Self {
        Self { episode: episode.index, seed: episode.seed, ..self }
    }

    /// Whether the plan was made for this episode.
    pub fn is_for(&self, episode: &Episode) -> bool {
        self.episode == episode.index && self.seed == episode.seed
    }

    /// Length of the planned path, in cells.
    pub fn length(&self) -> f32 {
        path_length(&self.waypoints)
    }

    /// Steps the plan needs without zigzag corrections: the path length over the forward step,
    /// plus the turns that bring the heading within half a turn step of each leg in turn.
    pub fn estimated_steps(&self, start_heading_deg: f32, agent: &AgentSettings) -> u32 {
        let mut heading = start_heading_deg;
        let mut turns = 0u32;
        for leg in self.waypoints.windows(2) {
            let delta = heading_error(heading, bearing(leg[1] - leg[0]));
            let excess = delta.abs() - agent.turn_step_deg / 2.0 - HEADING_EPS_DEG;
            let k = (excess / agent.turn_step_deg).ceil().max(0.0);
            heading -= delta.signum() * k * agent.turn_step_deg;
            turns += k as u32;
        }
        (self.length() / agent.forward_step).ceil() as u32 + turns
    }
}

/// Direction of `v` in degrees (screen frame).
#[inline]
fn bearing(v: Vec2) -> f32 {
    v.y.atan2(v.x).to_degrees()
}

/// `heading - target`, wrapped into `(-180, 180]` degrees.
#[inline]
fn heading_error(heading: f32, target: f32) -> f32 {
    let d = (heading - target).rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// The turn that reduces a heading error (Left decreases the heading).
#[inline]
fn turn_toward(error: f32) -> Action {
    if error > 0.0 {
        Action::Left
    } else {
        Action::Right
    }
}

/// The oracle's action for an agent at `pose` following `plan` (advancing the plan's progress).
/// Pure: no ECS, no randomness; see the module documentation for the rule.
pub fn oracle_action(plan: &mut OraclePlan, pose: &Pose, s: &AgentSettings) -> Action {
    if plan.failure.is_some() || plan.waypoints.is_empty() {
        return Action::Left;
    }
    let p = pose.position;
    let half_turn = s.turn_step_deg / 2.0;
    // Move on past waypoints that are reached or passed.
    while plan.next < plan.waypoints.len() {
        let (a, b) = (plan.waypoints[plan.next - 1], plan.waypoints[plan.next]);
        let leg = b - a;
        let length = leg.length();
        let remaining = length - (p - a).dot(leg) / length.max(f32::MIN_POSITIVE);
        if length <= f32::EPSILON || remaining <= s.forward_step / 2.0 {
            plan.next += 1;
            plan.aligned = false;
        } else {
            break;
        }
    }
    if plan.next >= plan.waypoints.len() {
        // Past the last waypoint the body already touches the goal; head for its centre anyway.
        let Some(goal) = plan.goal_centre else { return Action::Left };
        let error = heading_error(pose.heading_deg, bearing(goal - p));
        return if error.abs() > half_turn + HEADING_EPS_DEG { turn_toward(error) } else { Action::Forward };
    }
    let (a, b) = (plan.waypoints[plan.next - 1], plan.waypoints[plan.next]);
    let along = (b - a).normalize();
    let error = heading_error(pose.heading_deg, bearing(along));
    if !plan.aligned {
        if error.abs() > half_turn + HEADING_EPS_DEG {
            return turn_toward(error);
        }
        plan.aligned = true;
    } else if error.abs() > s.turn_step_deg + HEADING_EPS_DEG {
        // Knocked off course (the pose was moved): turn back before going on.
        return turn_toward(error);
    }
    // Signed distance from the leg's line (positive on the side of increasing heading) and
    // the sign of the lateral motion a forward step would make.
    let offset = (p - a).dot(along.perp());
    let drifting_out = offset * error.to_radians().sin() >= 0.0;
    if offset.abs() >= plan.lane_half_width && drifting_out {
        return if offset > 0.0 { Action::Left } else { Action::Right };
    }
    Action::Forward
}

/// The agents [`decide_oracle`] reads and writes.
type AgentItem<'a> = (Entity, &'a InEnv, &'a Pose, &'a mut Action, Option<&'a mut OraclePlan>);

/// Marks the agents the oracle drives (driver `oracle`).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct OracleDriven;

/// What an agent's environment looks like this tick.
struct EnvView<'w> {
    map: &'w CaveMap,
    map_changed: bool,
    episode: &'w Episode,
}

/// One oracle agent's work for this tick.
struct Job<'w, 'e> {
    entity: Entity,
    env: &'e EnvView<'w>,
    pose: &'w Pose,
    action: Mut<'w, Action>,
    plan: Option<Mut<'w, OraclePlan>>,
}

/// What a job leaves for the sequential part: a plan to insert, a failure to report.
struct JobResult {
    new_plan: Option<OraclePlan>,
    failure: Option<(u64, u64, PlanError)>,
}

impl Job<'_, '_> {
    fn run(&mut self, agent: &AgentSettings, config: &OracleConfig) -> JobResult {
        let (env, pose) = (self.env, self.pose);
        let mut failure = None;
        let mut fresh_plan = || {
            let plan = OraclePlan::plan(env.map, pose.position, agent, config).for_episode(env.episode);
            failure = plan.failure.clone().map(|f| (env.episode.index, env.episode.seed, f));
            plan
        };
        let mut new_plan = None;
        let plan: &mut OraclePlan = match &mut self.plan {
            Some(plan) => {
                if env.map_changed || !plan.is_for(env.episode) {
                    **plan = fresh_plan();
                }
                plan
            }
            None => new_plan.insert(fresh_plan()),
        };
        let action = oracle_action(plan, pose, agent);
        self.action.set_if_neq(action);
        JobResult { new_plan, failure }
    }
}

/// Writes the [`Action`] of every agent the oracle drives ([`OracleDriven`]) whose environment is
/// running, planning (in parallel, one plan per episode) where its [`OraclePlan`] is missing
/// or stale. Agents are processed in parallel; each result depends on its agent alone, so the
/// output does not depend on the thread count. A failed plan is logged once and the agent turns
/// in place.
pub fn decide_oracle(
    mut commands: Commands,
    preset: Res<Preset>,
    config: Res<OracleConfig>,
    envs: Query<(Entity, Ref<CaveMap>, &Episode), With<Environment>>,
    mut agents: Query<AgentItem, (With<Agent>, With<OracleDriven>)>,
) {
    let envs: BTreeMap<Entity, EnvView> = envs
        .iter()
        .map(|(entity, map, episode)| {
            let map_changed = map.is_changed();
            (entity, EnvView { map: map.into_inner(), map_changed, episode })
        })
        .collect();
    let mut jobs: Vec<Job> = agents
        .iter_mut()
        .filter_map(|(entity, in_env, pose, action, plan)| {
            let env = envs.get(&in_env.0)?;
            (env.episode.status == EpisodeStatus::Running).then_some(Job { entity, env, pose, action, plan })
        })
        .collect();
    let (agent, config) = (&preset.agent, &*config);
    let results: Vec<JobResult> = jobs.par_iter_mut().map(|job| job.run(agent, config)).collect();
    for (job, result) in jobs.iter().zip(results) {
        if let Some((episode, seed, failure)) = result.failure {
            tracing::warn!(episode, seed, "the oracle cannot plan ({failure}); it turns in place");
        }
        if let Some(plan) = result.new_plan {
            commands.entity(job.entity).insert(plan);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{plan_path, PlanSettings};
    use crate::test_maps::{self, simulate, SimEnd, SimRun};

    /// Plans and drives `map`, printing the figures (`--nocapture` shows them).
    fn drive(map: &CaveMap, config: &OracleConfig) -> (OraclePlan, SimRun) {
        let agent = AgentSettings::default();
        let plan = OraclePlan::plan(map, map.start, &agent, config);
        assert_eq!(plan.failure, None);
        let mut follower = plan.clone();
        let run = simulate(map, &agent, 20_000, |pose| oracle_action(&mut follower, pose, &agent));
        println!(
            "{:?}: {} forward + {} turns; estimate {}; path {:.1} cells in {} legs; straight line \
             {:.0} steps; closest approach {:.3}",
            run.end,
            run.forwards,
            run.turns,
            plan.estimated_steps(map.start_heading_deg, &agent),
            plan.length(),
            plan.waypoints.len() - 1,
            straight_steps(map),
            run.min_gap
        );
        (plan, run)
    }

    fn straight_steps(map: &CaveMap) -> f32 {
        let g = map.goal().unwrap().as_vec2() + 0.5;
        (map.start.distance(g) - 1.0) / AgentSettings::default().forward_step
    }

    #[test]
    fn default_config_fits_the_paper_agent() {
        let agent = AgentSettings::default();
        let config = OracleConfig::default();
        config.validate(&agent).unwrap();
        let d = OracleConfig::deviation(config.lane_half_width, &agent);
        assert!(d > 0.16 && d < 0.17, "{d}");
        let narrow = OracleConfig::deviation(config.narrow_lane_half_width, &agent);
        assert!(narrow > 0.06 && narrow < config.narrow_margin, "{narrow}");
        let tight = OracleConfig { margin: 0.15, ..config.clone() };
        let wide = OracleConfig { narrow_margin: 0.3, ..config.clone() };
        assert!(wide.validate(&agent).unwrap_err().to_string().contains("oracle.narrow_margin"));
        assert!(tight.validate(&agent).unwrap_err().to_string().contains("oracle.margin"));
        let short = OracleConfig { goal_reach: 0.15, ..config };
        assert!(short.validate(&agent).unwrap_err().to_string().contains("oracle.goal_reach"));
    }

    #[test]
    fn heading_error_wraps_and_turns_the_short_way() {
        assert_eq!(heading_error(-90.0, 0.0), -90.0);
        assert_eq!(heading_error(170.0, -170.0), -20.0);
        assert_eq!(heading_error(-170.0, 170.0), 20.0);
        assert_eq!(turn_toward(heading_error(-90.0, 0.0)), Action::Right);
        assert_eq!(turn_toward(heading_error(10.0, 0.0)), Action::Left);
    }

    #[test]
    fn corridor_is_driven_straight() {
        let map = test_maps::corridor();
        let (plan, run) = drive(&map, &OracleConfig::default());
        let SimEnd::Goal(steps) = run.end else { panic!("{run:?}") };
        // Heading -90 to 0: 18 right turns, then straight along the axis (no zigzag at 0 deg).
        assert_eq!(run.turns, 18, "{run:?}");
        assert_eq!(run.turns + run.forwards, steps);
        assert!(steps <= plan.estimated_steps(map.start_heading_deg, &AgentSettings::default()) + 1);
        assert!((steps as f32) < straight_steps(&map) + 18.0 + 5.0, "{steps} steps");
        assert!(run.min_gap > 0.2, "{run:?}");
    }

    #[test]
    fn l_bend_and_serpentine_reach_without_touching() {
        for (name, map) in [("l_bend", test_maps::l_bend()), ("serpentine", test_maps::serpentine())] {
            let (plan, run) = drive(&map, &OracleConfig::default());
            let SimEnd::Goal(steps) = run.end else { panic!("{name}: {run:?}") };
            let estimate = plan.estimated_steps(map.start_heading_deg, &AgentSettings::default());
            assert!(steps as f32 <= estimate as f32 * 1.05 + 10.0, "{name}: {steps} vs {estimate}");
            assert!(run.min_gap > 0.0, "{name}: {run:?}");
        }
    }

    #[test]
    fn narrow_gap_is_passed_on_the_second_attempt() {
        let map = test_maps::diagonal_gap();
        let agent = AgentSettings::default();
        let config = OracleConfig::default();
        let first = plan_path(&map, map.start, &config.plan_settings(&agent));
        assert!(matches!(first, Err(PlanError::Unreachable { .. })), "{first:?}");
        let (plan, run) = drive(&map, &config);
        assert_eq!(plan.lane_half_width, config.narrow_lane_half_width);
        assert!(matches!(run.end, SimEnd::Goal(_)), "{run:?}");
        assert!(run.min_gap > 0.0, "{run:?}");
        // Without the second attempt the oracle refuses the map.
        let single = OracleConfig { narrow_margin: config.margin, ..config };
        let refused = OraclePlan::plan(&map, map.start, &agent, &single);
        assert!(matches!(refused.failure, Some(PlanError::Unreachable { .. })));
    }

    #[test]
    fn angled_legs_zigzag_rarely() {
        // A leg at 2.5 degrees from the nearest headings, the worst case for quantisation.
        let agent = AgentSettings::default();
        let open = test_maps::carved(60, 20, &[(1, 1, 59, 19)]);
        let start = Vec2::new(5.0, 10.0);
        let angle = 2.5f32.to_radians();
        let end = start + Vec2::new(angle.cos(), angle.sin()) * 40.0;
        let mut plan = OraclePlan::from_waypoints(vec![start, end], None, 0.15);
        let mut pose = Pose { position: start, heading_deg: 0.0 };
        let (mut turns, mut worst) = (0, 0.0f32);
        let normal = (end - start).normalize().perp();
        while plan.next < 2 {
            match oracle_action(&mut plan, &pose, &agent) {
                Action::Forward => pose.position += pose.forward() * agent.forward_step,
                Action::Left => {
                    pose.heading_deg -= agent.turn_step_deg;
                    turns += 1;
                }
                Action::Right => {
                    pose.heading_deg += agent.turn_step_deg;
                    turns += 1;
                }
            }
            worst = worst.max((pose.position - start).dot(normal).abs());
        }
        // 2 * 0.15 / sin(2.5 deg) = 6.9 cells between turns: about 6 turns over 40 cells.
        assert!(turns <= 8, "{turns} turns");
        assert!(worst <= OracleConfig::deviation(0.15, &agent), "{worst}");
        assert!(test_maps::wall_gap(&open, pose.position) > 1.0);
    }

    #[test]
    fn failed_plan_turns_in_place() {
        let mut map = test_maps::corridor();
        for y in 0..map.height() {
            map.set(20, y, cavenav_core::Cell::Wall);
        }
        let agent = AgentSettings::default();
        let mut plan = OraclePlan::plan(&map, map.start, &agent, &OracleConfig::default());
        assert!(matches!(plan.failure, Some(PlanError::Unreachable { .. })));
        let pose = Pose { position: map.start, heading_deg: 0.0 };
        assert_eq!(oracle_action(&mut plan, &pose, &agent), Action::Left);
    }

    /// What the oracle did on a set of maps.
    #[derive(Default)]
    struct Tally {
        steps: Vec<f32>,
        forwards: Vec<f32>,
        turns: Vec<f32>,
        /// Steps over the straight-line steps (distance to the goal's touching circle / step).
        ratios: Vec<f32>,
        refused: usize,
        /// The maps refused.
        refused_maps: Vec<CaveMap>,
        /// Maps planned only with the narrow margin.
        narrow: usize,
        min_gap: f32,
    }

    /// Drives the oracle on maps; every planned map must be solved without touching a wall,
    /// in about the plan's estimated steps.
    fn drive_many(maps: impl Iterator<Item = (u64, CaveMap)>) -> Tally {
        let agent = AgentSettings::default();
        let config = OracleConfig::default();
        let mut tally = Tally { min_gap: f32::MAX, ..Tally::default() };
        for (seed, map) in maps {
            let plan = OraclePlan::plan(&map, map.start, &agent, &config);
            if plan.failure.is_some() {
                tally.refused += 1;
                tally.refused_maps.push(map);
                continue;
            }
            let narrow = plan.lane_half_width < config.lane_half_width;
            tally.narrow += usize::from(narrow);
            let mut follower = plan.clone();
            let run = simulate(&map, &agent, 20_000, |pose| oracle_action(&mut follower, pose, &agent));
            let SimEnd::Goal(n) = run.end else { panic!("seed {seed}: {run:?} on plan {:?}", plan.waypoints) };
            let estimate = plan.estimated_steps(map.start_heading_deg, &agent);
            // The narrow lane zigzags more: a turn every 1.4 cells on the worst legs.
            let slack = if narrow { 1.10 } else { 1.03 };
            assert!(n as f32 <= estimate as f32 * slack + 10.0, "seed {seed}: {n} steps, estimate {estimate}");
            tally.min_gap = tally.min_gap.min(run.min_gap);
            tally.steps.push(n as f32);
            tally.forwards.push(run.forwards as f32);
            tally.turns.push(run.turns as f32);
            tally.ratios.push(n as f32 / straight_steps(&map).max(1.0));
        }
        tally
    }

    /// Mean, median and 90th percentile.
    fn summary(values: &[f32]) -> (f32, f32, f32) {
        let mut sorted = values.to_vec();
        sorted.sort_by(f32::total_cmp);
        let mean = sorted.iter().sum::<f32>() / sorted.len() as f32;
        (mean, sorted[sorted.len() / 2], sorted[sorted.len() * 9 / 10])
    }

    #[test]
    fn winding_maps_are_solved_without_touching_walls() {
        let tally = drive_many((0..200).map(|s| (s, test_maps::winding(s))));
        let within_2000 = tally.steps.iter().filter(|&&s| s <= 2000.0).count();
        let (mean, median, p90) = summary(&tally.steps);
        let (forwards, turns) = (summary(&tally.forwards).0, summary(&tally.turns).0);
        let (ratio_mean, ratio_median, _) = summary(&tally.ratios);
        println!(
            "winding: {}/200 planned, {within_2000} solved within 2000 steps; steps mean {mean:.0} \
             (forward {forwards:.0}, turns {turns:.0}) median {median:.0} p90 {p90:.0}; steps over \
             straight-line steps mean {ratio_mean:.2} median {ratio_median:.2}; closest approach \
             to a wall {:.3} cells",
            tally.steps.len(),
            tally.min_gap
        );
        assert!(tally.refused <= 2, "{} winding maps refused", tally.refused);
        assert!(within_2000 >= 180, "{within_2000} of 200 within 2000 steps");
    }

    #[test]
    fn cave_maps_never_crash_when_planned() {
        let tally = drive_many((0..60).map(|s| (s, test_maps::caves(s))));
        println!(
            "caves: {} planned ({} only with the narrow margin), {} refused, closest approach to a wall {:.3} cells",
            tally.steps.len(),
            tally.narrow,
            tally.refused,
            tally.min_gap
        );
        assert!(tally.steps.len() >= 40, "only {} of 60 cave maps planned", tally.steps.len());
        // What the oracle refuses, the bare body cannot do on the finest lattice either.
        let bare = PlanSettings { radius: 1.0, margin: 0.0, goal_reach: 0.0, subdivisions: 8 };
        for map in &tally.refused_maps {
            assert!(plan_path(map, map.start, &bare).is_err(), "refused a map the bare body can solve");
        }
    }
}
