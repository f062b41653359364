//! The scripted expert: a teacher a network can learn from.
//!
//! Its choice depends only on what the agent itself senses this tick: the LiDAR ranges and the
//! camera image. From the image it reads the goal (red columns: bearing, and distance from the
//! shade) and a 64-column depth scan (the grey shade encodes distance, `d = range * (1 - v/255)`).
//! It never looks at the map or at a hidden goal, so every label it gives can be reproduced from
//! the observation alone.
//!
//! The rule, each tick:
//! 1. Obstacles are the LiDAR hits and the camera's depth columns, as points around the agent.
//!    For a candidate direction, the *free length* is how far the body, inflated by a margin, can
//!    go straight before touching one of them.
//! 2. Goal in view: head straight for it when the body, with a wide margin (`goal_margin`),
//!    fits along the way and the bare body fits over the last stretch (so a goal against a wall
//!    can still be touched); otherwise go round, keeping straight ahead while it is open unless
//!    another direction is much nearer the goal, or keep exploring until the angle opens up. The
//!    wide margin is for the learner: a network that copies the approach a little off still
//!    clears a wall tip beside the goal (with 0.15 cells, the pipeline's BC network crashed
//!    22, 20 and 21 times on test1-3; with 0.8, 6, 5 and 15).
//! 3. Otherwise explore: a direction reaches as far as the body (with a margin) can go along it
//!    and along its neighbours, so a sliver between two sampled wall points is no opening.
//!    Among the directions that reach nearly as far as any, take the opening (a run of such
//!    directions) nearest the heading, the followed side's on a tie. Where a wall's tip stands
//!    close beside one edge of the opening (a bend round a corner), aim near that edge: the
//!    shortest path hugs the inside of a bend. Elsewhere aim at the middle, and keep straight on
//!    while straight ahead reaches as far. At a dead end it turns away in place.
//!
//!    Every one of these choices is made afresh each tick from a scan sampled at angles fixed
//!    to the heading, so a 5-degree turn changes what the expert sees. A rule that flips
//!    between two answers as the heading moves makes the expert dither: turn, step, turn back.
//!    Preferring the opening ahead (and, going round, the way ahead) makes the heading itself
//!    the memory: once the expert turns toward an opening it keeps to it. Taking the opening
//!    nearest the followed side instead (`expert.opening = "side"`, a wall follower's rule at
//!    every fork), two openings of about the same reach took turns, and the expert turned 33%
//!    more than the oracle on test3's shared successes; now 15%, and 3.5% more steps in all.
//! 4. Turn toward the chosen direction when it is more than half a turn step away; else forward.
//! 5. A forward step that would touch a wall (as the sensors show it) before the goal is
//!    refused, whatever rules 2-4 said: the expert turns away from that wall instead. Turning in
//!    place never touches anything, so the expert does not crash where it sees the wall.

use bevy_ecs::prelude::*;
use cavenav_core::{Action, Agent, Camera, Episode, EpisodeStatus, Explore, InEnv, Lidar, Opening, Preset, WallSide};
use glam::Vec2;
use rayon::prelude::*;

/// The goal as the camera shows it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoalSighting {
    /// Bearing relative to the heading, degrees (negative = left).
    pub bearing_deg: f32,
    /// Distance to the goal's face, cells.
    pub distance: f32,
}

/// What the expert reads from one observation: obstacle points in the agent's frame
/// (x forward, y right) and the goal, if in view.
#[derive(Clone, Debug, Default)]
pub struct Perception {
    /// Points on walls and on the goal (everything that stops the body), agent frame.
    pub obstacles: Vec<Vec2>,
    /// The points of [`Perception::obstacles`] that are not the goal: the camera's grey columns
    /// and the LiDAR hits that no red column explains.
    pub walls: Vec<Vec2>,
    /// Points on the goal's face: the camera's red columns.
    pub goal_points: Vec<Vec2>,
    /// The goal, when some camera column shows it.
    pub goal: Option<GoalSighting>,
    /// Tables and buffers kept between calls.
    cache: Cache,
}

/// What [`Perception`] keeps between calls: the unit vectors of the fixed angles (the LiDAR's
/// rays, the camera's columns, the expert's candidate directions), which cost a `sin_cos`
/// each, and the exploring rule's buffers.
#[derive(Clone, Debug, Default)]
struct Cache {
    lidar: Fan,
    camera: Fan,
    candidates: Fan,
    raw: Vec<f32>,
    reach: Vec<(f32, f32)>,
}

/// The unit vectors of `n` angles spread evenly by a setting: rebuilt when either changes.
#[derive(Clone, Debug, Default)]
struct Fan {
    key: Option<(usize, u32)>,
    units: Vec<Vec2>,
}

impl Fan {
    /// `unit(angle(i))` for `i` in `0..n`; `angle` must depend only on `n`, `spread` and `i`.
    fn units(&mut self, n: usize, spread: f32, angle: impl Fn(usize) -> f32) -> &[Vec2] {
        if self.key != Some((n, spread.to_bits())) {
            self.units.clear();
            self.units.extend((0..n).map(|i| unit(angle(i))));
            self.key = Some((n, spread.to_bits()));
        }
        &self.units
    }
}

/// The expert's candidate directions `k * step` degrees for `k` in `-steps..=steps`, as unit
/// vectors at index `k + steps`.
fn candidates(fan: &mut Fan, steps: i32, step: f32) -> &[Vec2] {
    fan.units((2 * steps.max(0) + 1) as usize, step, |i| (i as i32 - steps) as f32 * step)
}

/// A LiDAR hit this close to a red camera point is taken to be on the goal (the LiDAR cannot
/// tell the goal from a wall; the camera's columns are ~1.9 degrees apart and its distances
/// are rounded to 12.4 / 510 cells).
const SAME_POINT: f32 = 0.15;

fn unit(deg: f32) -> Vec2 {
    let (s, c) = deg.to_radians().sin_cos();
    Vec2::new(c, s)
}

/// Reads obstacles and the goal out of a LiDAR scan and a camera image.
pub fn perceive(lidar: &Lidar, camera: &Camera, preset: &Preset, out: &mut Perception) {
    out.obstacles.clear();
    out.walls.clear();
    out.goal_points.clear();
    out.goal = None;
    let l = &preset.lidar;
    let n = lidar.ranges.len();
    let angle = |i: usize| if n > 1 { -l.fov_deg / 2.0 + i as f32 * l.fov_deg / (n - 1) as f32 } else { 0.0 };
    let units = out.cache.lidar.units(n, l.fov_deg, angle);
    for (&r, u) in lidar.ranges.iter().zip(units) {
        if r < l.max_range {
            out.obstacles.push(*u * r);
        }
    }
    let lidar_hits = out.obstacles.len();
    let c = &preset.camera;
    if camera.width == 0 || camera.height == 0 {
        out.walls.extend_from_slice(&out.obstacles);
        return;
    }
    let row = camera.height / 2;
    let (mut sum_bearing, mut count, mut nearest) = (0.0f32, 0u32, f32::INFINITY);
    let width = camera.width;
    let angle =
        |col: usize| if width > 1 { -c.fov_deg / 2.0 + col as f32 * c.fov_deg / (width - 1) as f32 } else { 0.0 };
    let units = out.cache.camera.units(width as usize, c.fov_deg, angle);
    for (col, u) in (0..width).zip(units) {
        let [r, g, _] = camera.pixel(col, row);
        let goal = r > g;
        let value = if goal { r } else { g };
        if value == 0 {
            continue; // nothing within range (or exactly at it): no obstacle seen
        }
        let a = angle(col as usize);
        let d = c.max_range * (1.0 - value as f32 / 255.0);
        let point = *u * d;
        out.obstacles.push(point);
        if goal {
            out.goal_points.push(point);
            sum_bearing += a;
            count += 1;
            nearest = nearest.min(d);
        } else {
            out.walls.push(point);
        }
    }
    // LiDAR hits last: a hit on the goal's face has a red camera point beside it.
    let goal_points = &out.goal_points;
    let on_goal = |p: &Vec2| goal_points.iter().any(|g| g.distance_squared(*p) < SAME_POINT * SAME_POINT);
    for i in 0..lidar_hits {
        let p = out.obstacles[i];
        if !on_goal(&p) {
            out.walls.push(p);
        }
    }
    if count > 0 {
        out.goal = Some(GoalSighting { bearing_deg: sum_bearing / count as f32, distance: nearest });
    }
}

/// How far a disk of `radius` can travel from the origin along `dir` (unit) before it touches
/// one of `points`, ignoring points further along than `horizon`. Returns at most `horizon`.
pub fn free_length(points: &[Vec2], dir: Vec2, radius: f32, horizon: f32) -> f32 {
    let r2 = radius * radius;
    let reach = horizon + radius;
    // A point counts when it lies ahead, within the horizon, and less than `radius` beside the
    // path (moving away from a point never brings the body closer to it); one that does not
    // counts as the horizon. Every value is finite, so `min` is exact in any order: the points
    // go in lanes, branch-free, which the compiler turns into vector instructions (the hot loop
    // of the expert).
    let touch = |p: &Vec2| {
        let along = p.dot(dir);
        let side = p.perp_dot(dir);
        let gap = r2 - side * side;
        let touch = (along - gap.max(0.0).sqrt()).max(0.0);
        if along > 0.0 && along <= reach && gap > 0.0 {
            touch
        } else {
            horizon
        }
    };
    let min = |a: f32, b: f32| if b < a { b } else { a };
    const LANES: usize = 8;
    let mut lanes = [horizon; LANES];
    let chunks = points.chunks_exact(LANES);
    let rest = chunks.remainder().iter().fold(horizon, |free, p| min(free, touch(p)));
    for chunk in chunks {
        for (lane, p) in lanes.iter_mut().zip(chunk) {
            *lane = min(*lane, touch(p));
        }
    }
    lanes.into_iter().fold(rest, min)
}

/// The expert's action for one observation, given the action it applied last tick (its own
/// command, which the agent knows). `scratch` is reused between calls.
///
/// Turning back right after a turn the other way is refused: the sampled rays see a wall a
/// little differently at each heading, and without this rule two headings 5 degrees apart can
/// each point at the other forever. The agent steps forward instead when it safely can, which
/// changes the view; otherwise it keeps turning the way it was. Every forward step passes the
/// contact guard of rule 5 (module doc) last.
pub fn expert_action(
    lidar: &Lidar,
    camera: &Camera,
    preset: &Preset,
    previous: Action,
    scratch: &mut Perception,
) -> Action {
    let proposed = propose(lidar, camera, preset, scratch);
    let reverses = matches!((previous, proposed), (Action::Left, Action::Right) | (Action::Right, Action::Left));
    if !reverses {
        return guard_forward(proposed, scratch, preset, 0.0);
    }
    let radius = preset.agent.radius;
    let step = preset.agent.forward_step;
    let action = if free_length(&scratch.obstacles, Vec2::X, radius + 0.05, 2.0 * step) >= 2.0 * step {
        Action::Forward
    } else {
        previous
    };
    guard_forward(action, scratch, preset, 0.0)
}

/// Slack, in cells, of [`guard_forward`]'s contact test: the camera's distances are rounded to
/// 12.4 / 510 cells, and its columns sample a wall's face only so densely.
const GUARD_SLACK: f32 = 0.03;

/// How much wider than the body [`contact_guard`] tests the path, in cells. Near a wall the
/// LiDAR's rays, 9.47 degrees apart, hit it 0.165 cells apart at one cell from the centre, and a
/// corner between two hits stands up to 0.083 cells beyond the line joining them; the camera
/// does not see beside the body. The expert keeps its distance from walls and tests the bare
/// body (with this slack it lost a test3 episode); a network grazes walls, and with the bare
/// body the guarded caves-only BC network of the pipeline (`--demos caves=100`) still crashed
/// 21 times in 200 caves episodes; with 0.03, 8; with 0.06, 2; with 0.1, none (2 once the
/// bare body is tested near the goal, which took the default DAgger network from 97.5% to
/// 98.5% on test2).
const REFLEX_WIDTH_SLACK: f32 = 0.1;

/// The last word on a forward step: refused when it would bring the body, widened by
/// `width_slack` on each side (not within a cell of the goal), onto a wall (as the sensors show
/// it) before it touches the goal.
/// The expert turns away from that wall instead; turning in place never touches anything.
fn guard_forward(action: Action, p: &Perception, preset: &Preset, width_slack: f32) -> Action {
    if action != Action::Forward {
        return action;
    }
    let radius = preset.agent.radius;
    let reach = preset.agent.forward_step + GUARD_SLACK;
    // Within a cell of the goal, the bare body: the goal often stands against a wall, which the
    // widened body would touch first.
    let width_slack = if p.goal_points.iter().any(|g| g.length() < radius + 1.0) { 0.0 } else { width_slack };
    let wall = free_length(&p.walls, Vec2::X, radius + width_slack, reach);
    if wall >= reach || free_length(&p.goal_points, Vec2::X, radius, reach) + GUARD_SLACK < wall {
        return action;
    }
    // The wall point that blocks first is the one nearest ahead within the (widened) body's width.
    let blocker =
        p.walls.iter().filter(|w| w.x > 0.0 && w.y.abs() < radius + width_slack).min_by(|a, b| a.x.total_cmp(&b.x));
    match blocker {
        Some(w) if w.y > 0.0 => Action::Left,
        _ => Action::Right,
    }
}

/// The expert's contact guard (rule 5) on its own, for any driver's action: a forward step that
/// would bring the body, [`REFLEX_WIDTH_SLACK`] wider on each side, onto a wall, as this tick's
/// LiDAR and camera show it, becomes the turn away from that wall. Every other action passes
/// unchanged. `scratch` is reused between calls.
pub fn contact_guard(
    action: Action,
    lidar: &Lidar,
    camera: &Camera,
    preset: &Preset,
    scratch: &mut Perception,
) -> Action {
    contact_test(action, lidar, camera, preset, scratch, REFLEX_WIDTH_SLACK)
}

/// The expert's contact test (rule 5) for any driver's action, with the body widened by
/// `width_slack` on each side (the expert's own: 0, the bare body; [`contact_guard`]'s: 0.1).
/// A driver that keeps its own clearance from walls, as the exploring expert does in narrow
/// passages (0.08 cells), tests the bare body.
pub fn contact_test(
    action: Action,
    lidar: &Lidar,
    camera: &Camera,
    preset: &Preset,
    scratch: &mut Perception,
    width_slack: f32,
) -> Action {
    if action != Action::Forward {
        return action;
    }
    perceive(lidar, camera, preset, scratch);
    guard_forward(action, scratch, preset, width_slack)
}

/// Turn toward `bearing` (degrees, negative = left) when it is more than `half_step` away; else
/// forward (rule 4).
fn steer_toward(bearing: f32, half_step: f32) -> Action {
    if bearing > half_step {
        Action::Right
    } else if bearing < -half_step {
        Action::Left
    } else {
        Action::Forward
    }
}

/// The rule's choice for this observation alone.
fn propose(lidar: &Lidar, camera: &Camera, preset: &Preset, scratch: &mut Perception) -> Action {
    let settings = &preset.expert;
    perceive(lidar, camera, preset, scratch);
    let radius = preset.agent.radius;
    let half_step = preset.agent.turn_step_deg / 2.0;
    let steer = |bearing: f32| steer_toward(bearing, half_step);

    let steps = (settings.candidate_span_deg / settings.candidate_step_deg).round() as i32;
    if let Some(goal) = scratch.goal {
        // Points at or behind the goal's face are the goal and the wall it stands on: touching
        // the goal first wins, so only what lies before it can block.
        let padded = radius + settings.goal_margin;
        let clear = free_length(&scratch.obstacles, unit(goal.bearing_deg), padded, goal.distance);
        // Close to the goal the margin's slack would let a wall beside it through: there the
        // bare body must reach the goal's face before touching anything else.
        let touch = free_length(&scratch.obstacles, unit(goal.bearing_deg), radius + 0.02, goal.distance);
        if clear >= (goal.distance - padded - 0.3).max(0.0) && touch >= goal.distance - radius - 0.1 {
            // Far away, a small bearing error still brings the body onto the goal: go straight
            // on while the goal would pass within `goal_miss` radii of the body's centre and the
            // way straight ahead is as clear as the way to the goal (else a wall beside the
            // goal could be touched first).
            let miss = (goal.distance + radius) * goal.bearing_deg.to_radians().sin().abs();
            let on_course = goal.bearing_deg.abs() <= half_step
                || (miss <= settings.goal_miss * radius
                    && free_length(&scratch.obstacles, Vec2::X, padded, goal.distance) >= clear - 0.05);
            return if on_course { Action::Forward } else { steer(goal.bearing_deg) };
        }
        // Blocked: go around, along the open direction nearest the goal's bearing; straight
        // ahead is kept unless another is `around_keep_deg` nearer (the sampled scan opens and
        // closes directions beside the heading from one tick to the next).
        let off_goal = |b: f32| (b - goal.bearing_deg).abs() + if b == 0.0 { 0.0 } else { settings.around_keep_deg };
        let need = (goal.distance - padded).clamp(0.2, 2.0);
        let units = candidates(&mut scratch.cache.candidates, steps, settings.candidate_step_deg);
        let nearest = (-steps..=steps)
            .zip(units)
            .filter(|(_, u)| free_length(&scratch.obstacles, **u, padded + 0.2, need) >= need)
            .map(|(k, _)| k as f32 * settings.candidate_step_deg)
            .min_by(|a, b| off_goal(*a).total_cmp(&off_goal(*b)));
        if let Some(bearing) = nearest {
            return steer(bearing);
        }
    }

    match settings.explore {
        Explore::Farthest => explore_farthest(scratch, preset, steps, steer),
        Explore::WallFollow => explore_wall(scratch, preset, steps, steer),
    }
}

/// `+1` when the followed wall is on the right (positive bearings), `-1` on the left.
fn side_sign(side: WallSide) -> f32 {
    match side {
        WallSide::Right => 1.0,
        WallSide::Left => -1.0,
    }
}

/// `k` steps toward the followed side (`sign` from [`side_sign`]) as a signed step count:
/// `sign * k` (bearing `sign * k * step` is candidate `sign * k` of [`candidates`]).
fn side_steps(sign: f32, k: i32) -> i32 {
    if sign < 0.0 {
        -k
    } else {
        k
    }
}

/// The turn away from the followed wall.
fn turn_away(side: WallSide) -> Action {
    match side {
        WallSide::Right => Action::Left,
        WallSide::Left => Action::Right,
    }
}

/// Heads for the farthest open space, preferring branches on the followed side (see the module
/// doc, rule 3).
fn explore_farthest(scratch: &mut Perception, preset: &Preset, steps: i32, steer: impl Fn(f32) -> Action) -> Action {
    let settings = &preset.expert;
    let radius = preset.agent.radius;
    let inflated = radius + settings.explore_margin;
    let sign = side_sign(settings.side);
    let Cache { candidates: fan, raw, reach, .. } = &mut scratch.cache;
    let units = candidates(fan, steps, settings.candidate_step_deg);
    // How far the inflated body could go along each candidate, from the followed side over:
    // candidate `i` is bearing `sign * (steps - i)` steps.
    let bearing_of = |i: usize| sign * (steps - i as i32) as f32 * settings.candidate_step_deg;
    let unit_of = |i: usize| units[(steps + side_steps(sign, steps - i as i32)) as usize];
    raw.clear();
    raw.extend(
        (0..=2 * steps as usize).map(|i| free_length(&scratch.obstacles, unit_of(i), inflated, settings.open_length)),
    );
    // Eroded: a direction reaches only as far as its neighbours do. The scan is sampled (the
    // LiDAR's rays are 9.5 degrees apart), and the body can slip between two samples of one
    // wall along a single candidate; such a sliver flickers in and out from tick to tick.
    let e = settings.open_erosion as usize;
    reach.clear();
    reach.extend((0..raw.len()).map(|i| {
        let near = &raw[i.saturating_sub(e)..=(i + e).min(raw.len() - 1)];
        (bearing_of(i), near.iter().copied().fold(f32::INFINITY, f32::min))
    }));
    let reach = &reach[..];
    let best = reach.iter().map(|r| r.1).fold(0.0f32, f32::max);
    if best < settings.dead_end_length {
        // Boxed in (a dead end or a tight spot): turn away from the followed wall, in place.
        return turn_away(settings.side);
    }
    // The openings: runs of directions that reach (almost) as far as any.
    let threshold = settings.open_fraction * best;
    let mut runs = openings(reach, threshold);
    let (first, width) = match settings.opening {
        // How many candidates the heading lies outside a run (0: inside). `min_by_key` keeps
        // the first of equals: ties go to the followed side.
        Opening::Ahead => runs.min_by_key(|&(a, w)| {
            let (a, b, ahead) = (a as i32, (a + w - 1) as i32, steps);
            (a - ahead).max(ahead - b).max(0)
        }),
        Opening::Side => runs.next(),
    }
    .unwrap_or((0, reach.len())); // never: the best direction is in a run
    let (last, middle) = (first + width - 1, reach[first + width / 2].0);
    // A bend round a corner: an obstacle close beside one edge of the opening (the corner's
    // tip). Aim near that edge, as the shortest path hugs the inside of a bend; elsewhere aim
    // at the middle, which cuts the corner of a bend seen from afar.
    let before = first.checked_sub(1).map_or(f32::INFINITY, |i| reach[i].1);
    let after = reach.get(last + 1).map_or(f32::INFINITY, |r| r.1);
    let corner = before.min(after) < settings.corner_fraction * best;
    let bearing = if corner {
        let edge = if before <= after { reach[first].0 } else { reach[last].0 };
        edge + settings.corner_aim * (middle - edge)
    } else {
        middle
    };
    // A branch well to the followed side is taken (the wall follower's rule). Short of that,
    // and away from corners, keep going while straight ahead reaches as far: long straight
    // legs, no dithering.
    if !corner && sign * bearing < settings.branch_angle_deg && reach[steps as usize].1 >= threshold {
        return Action::Forward;
    }
    // One turn step off is noise in the sampled scan, not a reason to turn.
    if bearing.abs() <= settings.explore_deadband_deg {
        return Action::Forward;
    }
    steer(bearing)
}

/// The runs of consecutive directions reaching at least `threshold`, as `(first, width)`, from
/// the followed side over.
fn openings(reach: &[(f32, f32)], threshold: f32) -> impl Iterator<Item = (usize, usize)> + '_ {
    let mut i = 0;
    std::iter::from_fn(move || {
        let first = i + reach[i..].iter().position(|r| r.1 >= threshold)?;
        let width = reach[first..].iter().take_while(|r| r.1 >= threshold).count();
        i = first + width;
        Some((first, width))
    })
}

/// A wall follower: keeps the followed wall beside it, at least `radius + wall_margin` off and
/// further with `wall_inset_deg`, wraps around corners toward that side, turns away from walls
/// ahead, and goes straight to find a wall when none is near. Complete on caves without loops
/// around islands.
fn explore_wall(scratch: &mut Perception, preset: &Preset, steps: i32, steer: impl Fn(f32) -> Action) -> Action {
    let settings = &preset.expert;
    let radius = preset.agent.radius;
    let inflated = radius + settings.wall_margin;
    let sign = side_sign(settings.side);
    let away = turn_away(settings.side);
    let look = settings.wall_lookahead;
    // Is there a wall on the followed side, near enough to follow?
    let near_wall = scratch.obstacles.iter().any(|p| sign * p.y > 0.0 && p.length() <= inflated + settings.wall_search);
    if !near_wall {
        return if free_length(&scratch.obstacles, Vec2::X, inflated, look) >= look { Action::Forward } else { away };
    }
    // The direction nearest the followed side along which the body, kept `wall_margin` off the
    // walls, can go `wall_lookahead` cells; then `wall_inset_deg` further inside, within that
    // direction's run of open ones, so a copy that drifts a little toward the wall still clears it.
    let units = candidates(&mut scratch.cache.candidates, steps, settings.candidate_step_deg);
    let open = |k: i32| {
        // Bearing `sign * k * step`.
        let u = units[(steps + side_steps(sign, k)) as usize];
        free_length(&scratch.obstacles, u, inflated, look) >= look
    };
    let bearing = (-steps..=steps).rev().find(|&k| open(k)).map(|edge| {
        let inset = (settings.wall_inset_deg / settings.candidate_step_deg).round() as i32;
        let run = (1..=2 * inset).take_while(|&j| edge - j >= -steps && open(edge - j)).count() as i32;
        sign * (edge - inset.min(run / 2)) as f32 * settings.candidate_step_deg
    });
    match bearing {
        Some(b) if b.abs() <= settings.explore_deadband_deg => Action::Forward,
        Some(b) => steer(b),
        None => away,
    }
}

/// Marks the agents the scripted expert drives (driver `expert`).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct ExpertDriven;

/// Writes the expert's action for every agent it drives ([`ExpertDriven`]) in a running
/// episode.
#[allow(clippy::type_complexity)]
pub fn decide_expert(
    preset: Res<Preset>,
    mut agents: Query<(&InEnv, &Lidar, &Camera, &mut Action), (With<Agent>, With<ExpertDriven>)>,
    episodes: Query<&Episode>,
) {
    let preset = &*preset;
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter(|(in_env, ..)| episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running))
        .map(|(_, lidar, camera, action)| (lidar, camera, action))
        .collect();
    work.par_iter_mut().for_each_init(Perception::default, |scratch, (lidar, camera, action)| {
        let next = expert_action(lidar, camera, preset, **action, scratch);
        if **action != next {
            **action = next;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A blank paper-sized camera whose middle row shows the goal, red, at `distance` in
    /// columns `cols`.
    fn camera_with_goal(preset: &Preset, cols: std::ops::Range<u32>, distance: f32) -> Camera {
        let (w, h) = (preset.camera.width, preset.camera.height);
        let mut camera = Camera { width: w, height: h, pixels: vec![0; (w * h * 3) as usize] };
        let shade = (255.0 * (1.0 - distance / preset.camera.max_range) + 0.5) as u8;
        for col in cols {
            camera.pixels[((h / 2 * w + col) * 3) as usize] = shade;
        }
        camera
    }

    /// A paper-sized LiDAR scan with one hit: ray `ray` at `range`; every other ray sees nothing.
    fn lidar_with_hit(preset: &Preset, ray: usize, range: f32) -> Lidar {
        let n = preset.lidar.rays as usize;
        let mut ranges = vec![preset.lidar.max_range; n];
        ranges[ray] = range;
        Lidar { ranges, hit_goal: vec![false; n] }
    }

    #[test]
    fn lidar_hits_on_the_goal_are_not_walls() {
        let preset = Preset::paper();
        let mut ranges = vec![preset.lidar.max_range; 20];
        // Rays 9 and 10 (-4.7 and +4.7 degrees) hit the goal, 2 cells ahead; ray 0 (-90
        // degrees) a wall 3 cells to the left.
        ranges[9] = 2.0;
        ranges[10] = 2.0;
        ranges[0] = 3.0;
        let lidar = Lidar { ranges, hit_goal: vec![false; 20] };
        let camera = camera_with_goal(&preset, 29..35, 2.0);
        let mut p = Perception::default();
        perceive(&lidar, &camera, &preset, &mut p);
        assert_eq!(p.goal_points.len(), 6);
        assert_eq!(p.obstacles.len(), 9, "3 LiDAR hits and 6 red columns");
        assert_eq!(p.walls.len(), 1, "{:?}", p.walls);
        assert!((p.walls[0] - Vec2::new(0.0, -3.0)).length() < 1e-5, "{:?}", p.walls);
        let goal = p.goal.expect("the red columns are the goal");
        assert!(goal.bearing_deg.abs() < 2.0 && (goal.distance - 2.0).abs() < 0.03, "{goal:?}");
    }

    #[test]
    fn a_wall_beside_the_way_to_the_goal_is_given_the_goal_margin() {
        // The goal 4 cells straight ahead; one LiDAR hit (ray 13, +33.2 degrees, 2.6 cells) on a
        // wall 2.2 cells ahead and 1.42 to the right of the way there.
        let mut preset = Preset::paper();
        let lidar = lidar_with_hit(&preset, 13, 2.6);
        let camera = camera_with_goal(&preset, 29..35, 4.0);
        let mut scratch = Perception::default();
        // The paper preset's margin (0.8) wants 1.8 cells beside the body's centre: it goes round,
        // away from the wall.
        assert_eq!(expert_action(&lidar, &camera, &preset, Action::Forward, &mut scratch), Action::Left);
        // With 0.15 the body squeezes past and heads straight on.
        preset.expert.goal_margin = 0.15;
        assert_eq!(expert_action(&lidar, &camera, &preset, Action::Forward, &mut scratch), Action::Forward);
    }

    #[test]
    fn going_round_to_the_goal_keeps_straight_ahead() {
        // The goal 6 cells off at +9.5 degrees; a LiDAR hit (ray 14, +42.6 degrees, 3.175 cells)
        // lies within the goal margin of the way there. Straight ahead and +5 degrees are open.
        let mut preset = Preset::paper();
        let lidar = lidar_with_hit(&preset, 14, 3.175);
        let camera = camera_with_goal(&preset, 36..38, 6.0);
        let mut scratch = Perception::default();
        assert_eq!(expert_action(&lidar, &camera, &preset, Action::Forward, &mut scratch), Action::Forward);
        // Without the preference for the way ahead, +5 degrees is nearer the goal: turn right.
        preset.expert.around_keep_deg = 0.0;
        assert_eq!(expert_action(&lidar, &camera, &preset, Action::Forward, &mut scratch), Action::Right);
    }

    /// Points every 0.2 cells along a wall from `a` to `b`, as far as the sensors reach.
    fn wall(a: (f32, f32), b: (f32, f32)) -> Vec<Vec2> {
        let (a, b) = (Vec2::from(a), Vec2::from(b));
        let n = (a.distance(b) / 0.2).ceil() as usize;
        (0..=n).map(|i| a.lerp(b, i as f32 / n as f32)).filter(|p| p.length() <= 12.4).collect()
    }

    /// What the expert does while exploring among `points` (no goal in view), by the preset's
    /// `expert.explore` rule.
    fn explore(points: Vec<Vec2>, preset: &Preset) -> Action {
        let mut p = Perception { obstacles: points.clone(), walls: points, ..Default::default() };
        let steps = (preset.expert.candidate_span_deg / preset.expert.candidate_step_deg).round() as i32;
        let half_step = preset.agent.turn_step_deg / 2.0;
        let steer = |b| steer_toward(b, half_step);
        match preset.expert.explore {
            Explore::Farthest => explore_farthest(&mut p, preset, steps, steer),
            Explore::WallFollow => explore_wall(&mut p, preset, steps, steer),
        }
    }

    #[test]
    fn a_bend_round_a_corner_is_taken_on_its_inside() {
        // The corridor bends left round a wall tip 4 ahead and 3 to the left; the outer wall is
        // 13 ahead. Straight ahead still reaches far, but the shortest way hugs the tip.
        let mut points = wall((-5.0, -3.0), (4.0, -3.0));
        points.extend(wall((-5.0, 5.0), (13.0, 5.0)));
        points.extend(wall((13.0, 5.0), (13.0, -20.0)));
        let mut preset = Preset::paper();
        assert_eq!(explore(points.clone(), &preset), Action::Left);
        // Without the corner rule it keeps straight on, toward the outer wall.
        preset.expert.corner_fraction = 0.0;
        assert_eq!(explore(points, &preset), Action::Forward);
    }

    #[test]
    fn a_sliver_between_wall_samples_is_not_an_opening() {
        // Ahead, a wall 8 cells off with a gap the inflated body (2.7 wide) fits through along
        // one candidate direction only; a wider opening to the left reaches 9 cells.
        let mut points = wall((8.0, -4.0), (8.0, -1.6));
        points.extend(wall((8.0, 1.6), (8.0, 8.0)));
        points.extend(wall((-5.0, 3.0), (8.0, 3.0)));
        points.extend(wall((-5.0, -9.0), (12.0, -9.0)));
        let mut preset = Preset::paper();
        assert_eq!(explore(points.clone(), &preset), Action::Left);
        // Without erosion the sliver is the farthest opening, and the expert heads for it.
        preset.expert.open_erosion = 0;
        assert_eq!(explore(points, &preset), Action::Forward);
    }

    #[test]
    fn of_two_openings_the_one_ahead_is_kept() {
        // A corridor 9 wide straight ahead, and a branch 12 wide off to the right that reaches as
        // far; a pillar 6 cells off, at 25 degrees, stands between the two.
        let mut points = wall((-5.0, -4.5), (20.0, -4.5));
        points.extend(wall((-5.0, 4.5), (0.0, 4.5)));
        points.extend(wall((0.0, 4.5), (0.0, 20.0)));
        points.extend((0..12).map(|i| Vec2::new(5.4, 2.5) + 0.5 * unit(30.0 * i as f32)));
        points.extend(wall((12.0, 20.0), (12.0, 4.5)));
        points.extend(wall((12.0, 4.5), (20.0, 4.5)));
        let mut preset = Preset::paper();
        assert_eq!(explore(points.clone(), &preset), Action::Forward);
        // Taking the opening nearest the followed side, the expert turns into the branch.
        preset.expert.opening = Opening::Side;
        assert_eq!(explore(points, &preset), Action::Right);
    }

    #[test]
    fn the_wall_follower_keeps_its_inset_off_the_wall() {
        // A straight wall 1.9 to the right, nothing to the left: the body (1.3 with its margin)
        // fits along bearings up to 20 degrees right, the edge the follower grazes without inset.
        let points = wall((-5.0, 1.9), (20.0, 1.9));
        let mut preset = Preset::paper();
        preset.expert.explore = Explore::WallFollow;
        let mut follow = |inset: f32| {
            preset.expert.wall_inset_deg = inset;
            explore(points.clone(), &preset)
        };
        assert_eq!(follow(0.0), Action::Right);
        // 20 degrees inside that edge is straight ahead; 30 degrees inside, away from the wall.
        assert_eq!(follow(20.0), Action::Forward);
        assert_eq!(follow(30.0), Action::Left);
    }

    #[test]
    fn a_forward_step_onto_a_wall_is_refused() {
        let preset = Preset::paper();
        // A wall face across the path, 1.05 ahead of the centre: the next 0.1 step touches it.
        let face: Vec<Vec2> = (-10..=10).map(|i| Vec2::new(1.05, i as f32 * 0.1)).collect();
        let p = Perception { obstacles: face.clone(), walls: face, ..Default::default() };
        assert_ne!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Forward);
        // Turns are never refused.
        assert_eq!(guard_forward(Action::Left, &p, &preset, 0.0), Action::Left);
        // Only the right half of the face: turn left, away from it.
        let right: Vec<Vec2> = (2..=10).map(|i| Vec2::new(1.05, i as f32 * 0.1)).collect();
        let p = Perception { obstacles: right.clone(), walls: right, ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Left);
        // 1.2 ahead there is room for the step.
        let far: Vec<Vec2> = (-10..=10).map(|i| Vec2::new(1.2, i as f32 * 0.1)).collect();
        let p = Perception { obstacles: far.clone(), walls: far, ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Forward);
    }

    #[test]
    fn the_reflex_guard_tests_a_wider_body_than_the_expert() {
        let preset = Preset::paper();
        // A wall face beside the path on the right, 1.05 off the centre line (0.05 beyond the
        // body): the bare body passes it, the widened one does not and turns away from it.
        let side: Vec<Vec2> = (0..=5).map(|i| Vec2::new(i as f32 * 0.1, 1.05)).collect();
        let p = Perception { obstacles: side.clone(), walls: side.clone(), ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Forward);
        assert_eq!(guard_forward(Action::Forward, &p, &preset, REFLEX_WIDTH_SLACK), Action::Left);
        // 1.2 off, both pass.
        let far: Vec<Vec2> = side.iter().map(|w| Vec2::new(w.x, 1.2)).collect();
        let p = Perception { obstacles: far.clone(), walls: far, ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, REFLEX_WIDTH_SLACK), Action::Forward);
        // With the goal's face 1.5 ahead, the wall beside the way to it is tested with the bare
        // body: the goal often stands against a wall.
        let goal: Vec<Vec2> = (-2..=2).map(|i| Vec2::new(1.5, i as f32 * 0.1)).collect();
        let p = Perception { obstacles: side.clone(), walls: side, goal_points: goal, ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, REFLEX_WIDTH_SLACK), Action::Forward);
    }

    #[test]
    fn a_step_that_touches_the_goal_first_is_allowed() {
        let preset = Preset::paper();
        // The goal's face 1.02 ahead (-0.4..0.4 across), walls beside it 0.95 ahead (0.5..1.0
        // across, reached after 0.08): the goal is touched first, on this very step.
        let goal: Vec<Vec2> = (-4..=4).map(|i| Vec2::new(1.02, i as f32 * 0.1)).collect();
        let walls: Vec<Vec2> =
            (5..=10).flat_map(|i| [Vec2::new(0.95, i as f32 * 0.1), Vec2::new(0.95, -i as f32 * 0.1)]).collect();
        let obstacles = goal.iter().chain(&walls).copied().collect();
        let p = Perception { obstacles, walls: walls.clone(), goal_points: goal, ..Default::default() };
        assert_eq!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Forward);
        // With the goal further than the walls, the same step is refused.
        let goal: Vec<Vec2> = (-4..=4).map(|i| Vec2::new(1.3, i as f32 * 0.1)).collect();
        let p = Perception { obstacles: walls.clone(), walls, goal_points: goal, ..Default::default() };
        assert_ne!(guard_forward(Action::Forward, &p, &preset, 0.0), Action::Forward);
    }

    #[test]
    fn free_length_stops_at_a_wall_ahead() {
        // A wall of points 5 cells ahead across the path.
        let wall: Vec<Vec2> = (-10..=10).map(|i| Vec2::new(5.0, i as f32 * 0.2)).collect();
        let f = free_length(&wall, Vec2::X, 1.0, 20.0);
        assert!((f - 4.0).abs() < 0.05, "{f}");
        // Sideways there is nothing in the way.
        assert_eq!(free_length(&wall, Vec2::Y, 1.0, 20.0), 20.0);
    }

    #[test]
    fn free_length_sees_a_point_beside_the_path() {
        // A point 0.5 to the side, 3 ahead: a body of radius 1 touches it before getting there.
        let f = free_length(&[Vec2::new(3.0, 0.5)], Vec2::X, 1.0, 10.0);
        assert!((f - (3.0 - 0.75f32.sqrt())).abs() < 1e-5, "{f}");
        // Radius 0.4 passes it.
        assert_eq!(free_length(&[Vec2::new(3.0, 0.5)], Vec2::X, 0.4, 10.0), 10.0);
    }
}
