//! The exploring expert (driver `explorer`): Yamauchi's frontier exploration on the agent's own
//! map memory, then a direct approach to the goal once the camera has shown it.
//!
//! Each replan, on a map made from the memory (known walls are walls, unknown cells are taken to
//! be floor, the remembered goal cell is the goal):
//! 1. Goal remembered: plan to it with the oracle's planner ([`OraclePlan::plan`]).
//! 2. Otherwise, or when no path leads there: a Dijkstra search over the known floor where the
//!    body fits (`agent.radius` plus the oracle's margin from every known wall) finds the
//!    frontier cells, reached floor with enough unknown cells round it (`explorer.
//!    frontier_unknown` of the 5 x 5). The nearest is the target, unless the one being driven
//!    to is still a frontier and no farther than `explorer.switch_cells` more; the planner
//!    makes the path to it.
//! 3. No frontier left and no goal: turn in place (the LiDAR sees only ahead).
//!
//! It follows the plan with the oracle's controller ([`oracle_action`]) from where the odometry
//! puts it, and replans when the plan's end is reached, when the goal is first seen, and every
//! `explorer.replan_every` ticks while the memory changes. The expert's contact test with the
//! bare body ([`contact_test`]) has the last word on every forward step. It never reads the map or the
//! goal: only its memory (its own LiDAR, camera and odometry) and this tick's readings.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, CaveMap, Cell, DriverAppExt, Episode, EpisodeStatus, InEnv, Lidar, Preset, SensorReadback,
    SimTick, TickSystems,
};
use cavenav_drivers::{contact_test, oracle_action, wall_distance, OracleConfig, OraclePlan, Perception};
use glam::{IVec2, Vec2};
use rayon::prelude::*;

use crate::{Known, MapMemory, MemoryPlugin, OccupancyGrid};

/// The driver name of the exploring expert.
pub const EXPLORER: &str = "explorer";

/// Cells of unknown floor kept round the known ones on the planning map.
const PAD: i32 = 3;
/// Frontiers tried in turn when the planner finds no path to the nearest.
const TRIES: usize = 4;

/// Marks the agents the exploring expert drives (driver `explorer`).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct ExplorerDriven;

/// Where the exploring expert is heading.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The remembered goal cell.
    Goal(IVec2),
    /// A frontier cell.
    Frontier(IVec2),
}

/// The exploring expert's state on an agent: its plan (in the memory's frame) and target.
#[derive(Component, Clone, Debug, Default)]
pub struct Explorer {
    /// The plan being followed.
    pub plan: Option<OraclePlan>,
    /// What the plan leads to.
    pub target: Option<Target>,
    episode: Option<(u64, u64)>,
    planned_at: u32,
    revision: u64,
    scratch: Perception,
    /// Cells (memory frame) where the contact test found a wall the plan ran into: walls on
    /// every later plan of the episode (the memory drifted, or missed a wall between rays).
    blocked: Vec<IVec2>,
    /// The contact test refused the plan's step: plan again next tick.
    refused: bool,
}

impl Explorer {
    /// Forgets the plan when `episode` is not the one it was made in.
    pub fn start_episode(&mut self, episode: &Episode) {
        let key = (episode.index, episode.seed);
        if self.episode != Some(key) {
            *self = Explorer { episode: Some(key), ..Explorer::default() };
        }
    }
}

/// The system set of [`ExplorerPlugin`], inside [`TickSystems::Decide`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ExplorerSystems;

/// Adds the exploring expert (driver [`EXPLORER`], marker [`ExplorerDriven`], reading both
/// sensors) and the [`MemoryPlugin`] it plans on.
///
/// - Resources: [`OracleConfig`] (its default, unless present): the planner's margins.
/// - Components: [`ExplorerDriven`] agents require an [`Explorer`].
/// - Systems, in [`SimTick`], in [`ExplorerSystems`] (inside [`TickSystems::Decide`]):
///   [`decide_explorer`].
#[derive(Clone, Debug, Default)]
pub struct ExplorerPlugin;

impl Plugin for ExplorerPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<MemoryPlugin>() {
            app.add_plugins(MemoryPlugin);
        }
        app.init_resource::<OracleConfig>();
        app.add_driver::<ExplorerDriven>(EXPLORER, SensorReadback::BOTH);
        app.register_required_components::<ExplorerDriven, Explorer>();
        app.configure_sets(SimTick, ExplorerSystems.in_set(TickSystems::Decide));
        app.add_systems(SimTick, decide_explorer.in_set(ExplorerSystems));
    }
}

/// The agents [`decide_explorer`] reads and writes.
type ExplorerItem<'a> = (&'a InEnv, &'a MapMemory, &'a Lidar, &'a Camera, &'a mut Explorer, &'a mut Action);

/// Writes the [`Action`] of every agent the exploring expert drives whose episode is running,
/// in parallel (each from its own memory and readings: the output does not depend on the
/// thread count).
pub fn decide_explorer(
    preset: Res<Preset>,
    config: Res<OracleConfig>,
    episodes: Query<&Episode>,
    mut agents: Query<ExplorerItem, (With<Agent>, With<ExplorerDriven>)>,
) {
    let (preset, config) = (&*preset, &*config);
    let mut jobs: Vec<_> = agents
        .iter_mut()
        .filter_map(|(in_env, memory, lidar, camera, explorer, action)| {
            Some((running(&episodes, in_env)?, memory, lidar, camera, explorer, action))
        })
        .collect();
    jobs.par_iter_mut().for_each(|(episode, memory, lidar, camera, explorer, action)| {
        let explorer = explorer.as_mut();
        explorer.start_episode(episode);
        let chosen = explorer_action(memory, explorer, lidar, camera, preset, config, episode.steps);
        action.set_if_neq(chosen);
    });
}

/// The episode of an agent's environment, when it is running.
pub(crate) fn running<'a>(episodes: &'a Query<&Episode>, in_env: &InEnv) -> Option<&'a Episode> {
    episodes.get(in_env.0).ok().filter(|e| e.status == EpisodeStatus::Running)
}

/// The exploring expert's action at tick `step` of the episode, from the agent's memory and
/// this tick's readings (see the module documentation for the rule).
pub fn explorer_action(
    memory: &MapMemory,
    state: &mut Explorer,
    lidar: &Lidar,
    camera: &Camera,
    preset: &Preset,
    config: &OracleConfig,
    step: u32,
) -> Action {
    let Some(grid) = &memory.grid else { return Action::Left };
    let goal = grid.goal();
    let finished = state.plan.as_ref().is_none_or(|p| p.failure.is_some() || p.next >= p.waypoints.len());
    let new_goal = goal.is_some_and(|g| state.target != Some(Target::Goal(g)));
    let stale = grid.revision() != state.revision && step >= state.planned_at + preset.explorer.replan_every;
    let at_goal = finished && matches!(state.target, Some(Target::Goal(_))) && state.plan.is_some();
    if (finished && !at_goal) || new_goal || stale || state.refused {
        replan(grid, memory, state, preset, config);
        state.revision = grid.revision();
        state.planned_at = step;
        state.refused = false;
    }
    let action = match &mut state.plan {
        Some(plan) => oracle_action(plan, &memory.pose, &preset.agent),
        None => Action::Left,
    };
    let tested = contact_test(action, lidar, camera, preset, &mut state.scratch, 0.0);
    if action == Action::Forward && tested != Action::Forward {
        remember_blocker(memory, state, preset);
    }
    tested
}

/// After the contact test refused a forward step: the wall points in the body's way (this
/// tick's readings, in the agent's frame) become blocked cells for the episode's later plans,
/// and the next tick plans again.
fn remember_blocker(memory: &MapMemory, state: &mut Explorer, preset: &Preset) {
    let radius = preset.agent.radius;
    let reach = radius + 2.0 * preset.agent.forward_step;
    let pose = &memory.pose;
    let (forward, right) = (pose.forward(), pose.forward().perp());
    for w in &state.scratch.walls {
        if w.x > 0.0 && w.x < reach && w.y.abs() < radius {
            // A little beyond the face, into the wall's cell.
            let at = pose.position + forward * w.x + right * w.y;
            let cell = (at + (at - pose.position).normalize_or_zero() * 0.05).floor().as_ivec2();
            if !state.blocked.contains(&cell) {
                state.blocked.push(cell);
            }
        }
    }
    state.refused = true;
}

/// Plans anew: to the remembered goal, else to the best frontier (module documentation).
fn replan(grid: &OccupancyGrid, memory: &MapMemory, state: &mut Explorer, preset: &Preset, config: &OracleConfig) {
    let here = memory.pose.position.floor().as_ivec2();
    let (lo, hi) = grid.bounds().unwrap_or((here, here));
    let (lo, hi) = (lo.min(here) - IVec2::splat(PAD), hi.max(here) + IVec2::splat(PAD));
    let size = (hi - lo + IVec2::ONE).as_uvec2();
    let goal = grid.goal();
    let mut map = CaveMap::filled(size.x, size.y, Cell::Free);
    for y in lo.y..=hi.y {
        for x in lo.x..=hi.x {
            let cell = IVec2::new(x, y);
            if grid.known(cell) == Known::Wall && Some(cell) != goal {
                let local = (cell - lo).as_uvec2();
                map.set(local.x, local.y, Cell::Wall);
            }
        }
    }
    for cell in &state.blocked {
        if cell.cmpge(lo).all() && cell.cmple(hi).all() && Some(*cell) != goal {
            let local = (*cell - lo).as_uvec2();
            map.set(local.x, local.y, Cell::Wall);
        }
    }
    let start = memory.pose.position - lo.as_vec2();
    // The body stands here, so no wall overlaps it: a remembered one is odometry's drift.
    clear_footprint(&mut map, start, preset.agent.radius);
    let shift = lo.as_vec2();
    let plan_to = |map: &mut CaveMap, cell: IVec2| {
        map.set_goal((cell - lo).as_uvec2());
        let mut plan = OraclePlan::plan(map, start, &preset.agent, config);
        tracing::trace!(?cell, failure = ?plan.failure, start = ?(start + shift), "explorer plan");
        plan.waypoints.iter_mut().for_each(|w| *w += shift);
        plan.goal_centre = plan.goal_centre.map(|g| g + shift);
        (plan.failure.is_none()).then_some(plan)
    };
    if let Some(g) = goal
        && let Some(plan) = plan_to(&mut map, g)
    {
        state.plan = Some(plan);
        state.target = Some(Target::Goal(g));
        return;
    }
    map.clear_goal();
    let clearance = preset.agent.radius + config.margin;
    let mut frontiers = frontiers(grid, &map, lo, start, clearance, preset.explorer.frontier_unknown);
    // Keep to the frontier being driven to while it is nearly as near as the nearest.
    if let Some(Target::Frontier(current)) = state.target
        && let Some(i) = frontiers.iter().position(|&(_, cell)| cell == current)
        && let Some(&(best, _)) = frontiers.first()
        && (frontiers[i].0 as f32) <= best as f32 + preset.explorer.switch_cells * STRAIGHT as f32
    {
        let kept = frontiers.remove(i);
        frontiers.insert(0, kept);
    }
    for &(_, cell) in frontiers.iter().take(TRIES) {
        if let Some(plan) = plan_to(&mut map, cell) {
            state.plan = Some(plan);
            state.target = Some(Target::Frontier(cell));
            return;
        }
    }
    state.plan = None;
    state.target = None;
}

/// Turns the walls of `map` that overlap the disk of `radius` round `centre` into floor.
fn clear_footprint(map: &mut CaveMap, centre: Vec2, radius: f32) {
    let (lo, hi) = ((centre - radius).floor().as_ivec2(), (centre + radius).floor().as_ivec2());
    for y in lo.y.max(0)..=hi.y.min(map.height() as i32 - 1) {
        for x in lo.x.max(0)..=hi.x.min(map.width() as i32 - 1) {
            let nearest = centre.clamp(Vec2::new(x as f32, y as f32), Vec2::new(x as f32 + 1.0, y as f32 + 1.0));
            if map.get(x, y) == Cell::Wall && nearest.distance_squared(centre) < radius * radius {
                map.set(x as u32, y as u32, Cell::Free);
            }
        }
    }
}

/// Dijkstra costs of a straight and a diagonal step.
const STRAIGHT: u32 = 10;
const DIAGONAL: u32 = 14;

/// The frontier cells reachable from `start` (planning-map frame; map origin `lo` in the
/// memory's), as (path cost, cell in the memory's frame), nearest first (ties by row, then
/// column: a fixed order). A cell is passable when it is known floor whose centre is at least
/// `clearance` from every known wall; a passable cell is a frontier when at least `unknown` of
/// the 5 x 5 cells round it are unknown.
pub fn frontiers(
    grid: &OccupancyGrid,
    map: &CaveMap,
    lo: IVec2,
    start: Vec2,
    clearance: f32,
    unknown: u32,
) -> Vec<(u32, IVec2)> {
    let (w, h) = (map.width() as i32, map.height() as i32);
    let index = |c: IVec2| (c.y * w + c.x) as usize;
    let passable: Vec<bool> = (0..h)
        .flat_map(|y| (0..w).map(move |x| IVec2::new(x, y)))
        .map(|c| grid.known(c + lo) == Known::Free && wall_distance(map, c.as_vec2() + 0.5, clearance) >= clearance)
        .collect();
    let mut cost = vec![u32::MAX; (w * h) as usize];
    let first = start.floor().as_ivec2().clamp(IVec2::ZERO, IVec2::new(w - 1, h - 1));
    let mut heap = BinaryHeap::new();
    cost[index(first)] = 0;
    heap.push(Reverse((0u32, first.y, first.x)));
    let ok = |c: IVec2| c.x >= 0 && c.y >= 0 && c.x < w && c.y < h && passable[index(c)];
    while let Some(Reverse((d, y, x))) = heap.pop() {
        let c = IVec2::new(x, y);
        if d > cost[index(c)] {
            continue;
        }
        for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
            let n = c + IVec2::new(dx, dy);
            let diagonal = dx != 0 && dy != 0;
            // No corner cutting: a diagonal step needs both cells beside it.
            if !ok(n) || (diagonal && !(ok(IVec2::new(n.x, c.y)) && ok(IVec2::new(c.x, n.y)))) {
                continue;
            }
            let nd = d + if diagonal { DIAGONAL } else { STRAIGHT };
            if nd < cost[index(n)] {
                cost[index(n)] = nd;
                heap.push(Reverse((nd, n.y, n.x)));
            }
        }
    }
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let c = IVec2::new(x, y);
            let d = cost[index(c)];
            if d == u32::MAX || !passable[index(c)] {
                continue;
            }
            let mut seen = 0;
            for dy in -2..=2 {
                for dx in -2..=2 {
                    seen += u32::from(grid.known(c + lo + IVec2::new(dx, dy)) == Known::Unknown);
                }
            }
            if seen >= unknown {
                out.push((d, c + lo));
            }
        }
    }
    out.sort_by_key(|&(d, c)| (d, c.y, c.x));
    out
}
