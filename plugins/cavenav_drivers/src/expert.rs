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
//! 2. Goal in view: head straight for it when the body fits along the way (a tight margin, so a
//!    goal against a wall can be touched); otherwise keep exploring until the angle opens up.
//! 3. Otherwise explore: among the directions along which the body (with a wide margin) reaches
//!    nearly as far as along any, take the one nearest the followed side. In a corridor that
//!    heads for the far end and cuts corners; at a fork it takes the branch on the followed side
//!    (a wall follower's rule with a long look-ahead); at a dead end it turns away in place.
//! 4. Turn toward the chosen direction when it is more than half a turn step away; else forward.

use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, Driver, Episode, EpisodeStatus, Explore, InEnv, Lidar, Preset, WallSide,
};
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
    /// Points on walls (and the goal), agent frame.
    pub obstacles: Vec<Vec2>,
    /// The goal, when some camera column shows it.
    pub goal: Option<GoalSighting>,
}

fn unit(deg: f32) -> Vec2 {
    let (s, c) = deg.to_radians().sin_cos();
    Vec2::new(c, s)
}

/// Reads obstacles and the goal out of a LiDAR scan and a camera image.
pub fn perceive(lidar: &Lidar, camera: &Camera, preset: &Preset, out: &mut Perception) {
    out.obstacles.clear();
    out.goal = None;
    let l = &preset.lidar;
    let n = lidar.ranges.len();
    for (i, &r) in lidar.ranges.iter().enumerate() {
        if r < l.max_range {
            let a = if n > 1 { -l.fov_deg / 2.0 + i as f32 * l.fov_deg / (n - 1) as f32 } else { 0.0 };
            out.obstacles.push(unit(a) * r);
        }
    }
    let c = &preset.camera;
    if camera.width == 0 || camera.height == 0 {
        return;
    }
    let row = camera.height / 2;
    let (mut sum_bearing, mut count, mut nearest) = (0.0f32, 0u32, f32::INFINITY);
    for col in 0..camera.width {
        let [r, g, _] = camera.pixel(col, row);
        let a = if camera.width > 1 {
            -c.fov_deg / 2.0 + col as f32 * c.fov_deg / (camera.width - 1) as f32
        } else {
            0.0
        };
        let goal = r > g;
        let value = if goal { r } else { g };
        if value == 0 {
            continue; // nothing within range (or exactly at it): no obstacle seen
        }
        let d = c.max_range * (1.0 - value as f32 / 255.0);
        out.obstacles.push(unit(a) * d);
        if goal {
            sum_bearing += a;
            count += 1;
            nearest = nearest.min(d);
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
    // Branch-free over the points (the hot loop of the expert): a point counts when it lies
    // ahead, within the horizon, and less than `radius` beside the path; moving away from a
    // point never brings the body closer to it. The order-free `min` keeps the result exact.
    points.iter().fold(horizon, |free, p| {
        let along = p.dot(dir);
        let side = p.perp_dot(dir);
        let gap = r2 - side * side;
        let touch = (along - gap.max(0.0).sqrt()).max(0.0);
        if along > 0.0 && along <= reach && gap > 0.0 { free.min(touch) } else { free }
    })
}

/// The expert's action for one observation, given the action it applied last tick (its own
/// command, which the agent knows). `scratch` is reused between calls.
///
/// Turning back right after a turn the other way is refused: the sampled rays see a wall a
/// little differently at each heading, and without this rule two headings 5 degrees apart can
/// each point at the other forever. The agent steps forward instead when it safely can, which
/// changes the view; otherwise it keeps turning the way it was.
pub fn expert_action(
    lidar: &Lidar,
    camera: &Camera,
    preset: &Preset,
    previous: Action,
    scratch: &mut Perception,
) -> Action {
    let proposed = propose(lidar, camera, preset, scratch);
    let reverses = matches!(
        (previous, proposed),
        (Action::Left, Action::Right) | (Action::Right, Action::Left)
    );
    if !reverses {
        return proposed;
    }
    let radius = preset.agent.radius;
    let step = preset.agent.forward_step;
    if free_length(&scratch.obstacles, Vec2::X, radius + 0.05, 2.0 * step) >= 2.0 * step {
        Action::Forward
    } else {
        previous
    }
}

/// The rule's choice for this observation alone.
fn propose(lidar: &Lidar, camera: &Camera, preset: &Preset, scratch: &mut Perception) -> Action {
    let settings = &preset.expert;
    perceive(lidar, camera, preset, scratch);
    let radius = preset.agent.radius;
    let half_step = preset.agent.turn_step_deg / 2.0;
    let steer = |bearing: f32| {
        if bearing > half_step {
            Action::Right
        } else if bearing < -half_step {
            Action::Left
        } else {
            Action::Forward
        }
    };

    let steps = (settings.candidate_span_deg / settings.candidate_step_deg).round() as i32;
    if let Some(goal) = scratch.goal {
        // Points at or behind the goal's face are the goal and the wall it stands on: touching
        // the goal first wins, so only what lies before it can block.
        let tight = radius + settings.goal_margin;
        let clear = free_length(&scratch.obstacles, unit(goal.bearing_deg), tight, goal.distance);
        // Close to the goal the margin's slack would let a wall beside it through: there the
        // bare body must reach the goal's face before touching anything else.
        let touch = free_length(&scratch.obstacles, unit(goal.bearing_deg), radius + 0.02, goal.distance);
        if clear >= (goal.distance - tight - 0.3).max(0.0) && touch >= goal.distance - radius - 0.1 {
            // Far away, a small bearing error still brings the body onto the goal: go straight
            // on while the goal would pass within half a radius of the body's centre and the
            // way straight ahead is as clear as the way to the goal (else a wall beside the
            // goal could be touched first).
            let miss = (goal.distance + radius) * goal.bearing_deg.to_radians().sin().abs();
            let on_course = goal.bearing_deg.abs() <= half_step
                || (miss <= 0.5 * radius
                    && free_length(&scratch.obstacles, Vec2::X, tight, goal.distance) >= clear - 0.05);
            return if on_course { Action::Forward } else { steer(goal.bearing_deg) };
        }
        // Blocked: go around, along the open direction nearest the goal's bearing.
        let need = (goal.distance - tight).clamp(0.2, 2.0);
        let nearest = (-steps..=steps)
            .map(|k| k as f32 * settings.candidate_step_deg)
            .filter(|b| free_length(&scratch.obstacles, unit(*b), tight + 0.2, need) >= need)
            .min_by(|a, b| (a - goal.bearing_deg).abs().total_cmp(&(b - goal.bearing_deg).abs()));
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

/// The turn away from the followed wall.
fn turn_away(side: WallSide) -> Action {
    match side {
        WallSide::Right => Action::Left,
        WallSide::Left => Action::Right,
    }
}

/// Heads for the farthest open space, preferring branches on the followed side (see the module
/// doc, rule 3).
fn explore_farthest(
    scratch: &Perception,
    preset: &Preset,
    steps: i32,
    steer: impl Fn(f32) -> Action,
) -> Action {
    let settings = &preset.expert;
    let radius = preset.agent.radius;
    let inflated = radius + settings.explore_margin;
    let sign = side_sign(settings.side);
    // How far the inflated body could go along each candidate, from the followed side over.
    let reach: Vec<(f32, f32)> = (-steps..=steps)
        .rev()
        .map(|k| {
            let bearing = sign * k as f32 * settings.candidate_step_deg;
            (bearing, free_length(&scratch.obstacles, unit(bearing), inflated, settings.open_length))
        })
        .collect();
    let best = reach.iter().map(|r| r.1).fold(0.0f32, f32::max);
    if best < settings.dead_end_length {
        // Boxed in (a dead end or a tight spot): turn away from the followed wall, in place.
        return turn_away(settings.side);
    }
    // The direction nearest the followed side among those that reach (almost) as far as any.
    let threshold = settings.open_fraction * best;
    let bearing = reach.iter().find(|r| r.1 >= threshold).map_or(0.0, |r| r.0);
    // A branch well to the followed side is taken (the wall follower's rule). Short of that,
    // keep going while straight ahead reaches as far: long straight legs, no dithering.
    let toward_side = sign * bearing;
    if toward_side < settings.branch_angle_deg
        && free_length(&scratch.obstacles, Vec2::X, inflated, settings.open_length) >= threshold
    {
        return Action::Forward;
    }
    // One turn step off is noise in the sampled scan, not a reason to turn.
    if bearing.abs() <= settings.explore_deadband_deg {
        return Action::Forward;
    }
    steer(bearing)
}

/// A wall follower: keeps the followed wall beside it at about `radius + wall_margin`, wraps
/// around corners toward that side, turns away from walls ahead, and goes straight to find a
/// wall when none is near. Complete on caves without loops around islands.
fn explore_wall(
    scratch: &Perception,
    preset: &Preset,
    steps: i32,
    steer: impl Fn(f32) -> Action,
) -> Action {
    let settings = &preset.expert;
    let radius = preset.agent.radius;
    let inflated = radius + settings.wall_margin;
    let sign = side_sign(settings.side);
    let away = turn_away(settings.side);
    let look = settings.wall_lookahead;
    // Is there a wall on the followed side, near enough to follow?
    let near_wall = scratch
        .obstacles
        .iter()
        .any(|p| sign * p.y > 0.0 && p.length() <= inflated + settings.wall_search);
    if !near_wall {
        return if free_length(&scratch.obstacles, Vec2::X, inflated, look) >= look {
            Action::Forward
        } else {
            away
        };
    }
    // The direction nearest the followed side along which the body, kept `wall_margin` off the
    // walls, can go `wall_lookahead` cells.
    let bearing = (-steps..=steps)
        .rev()
        .map(|k| sign * k as f32 * settings.candidate_step_deg)
        .find(|b| free_length(&scratch.obstacles, unit(*b), inflated, look) >= look);
    match bearing {
        Some(b) if b.abs() <= settings.explore_deadband_deg => Action::Forward,
        Some(b) => steer(b),
        None => away,
    }
}

/// Writes the expert's action for every agent with [`Driver::Expert`] in a running episode.
#[allow(clippy::type_complexity)]
pub fn decide_expert(
    preset: Res<Preset>,
    mut agents: Query<(&InEnv, &Driver, &Lidar, &Camera, &mut Action), With<Agent>>,
    episodes: Query<&Episode>,
) {
    let preset = &*preset;
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter(|(in_env, driver, ..)| {
            **driver == Driver::Expert
                && episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running)
        })
        .map(|(_, _, lidar, camera, action)| (lidar, camera, action))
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
