//! The agent's kinematics: what one [`Action`] does to a [`Pose`].

use cavenav_core::{Action, AgentSettings, Pose};

/// The pose after applying `action` to `pose`:
/// - [`Action::Forward`] moves `s.forward_step` cells along `(cos h, sin h)`;
/// - [`Action::Left`] turns by `-s.turn_step_deg` (left is decreasing heading on the `y`-down
///   screen), [`Action::Right`] by `+s.turn_step_deg`, in place.
///
/// The heading is kept in `(-180, 180]` by adding or removing one full turn, so a heading that
/// is a whole number of degrees stays exact in `f32` (the paper's 5-degree lattice never drifts:
/// 72 left turns come back to the start heading bit for bit).
#[inline]
pub fn integrate(pose: &Pose, action: Action, s: &AgentSettings) -> Pose {
    match action {
        Action::Forward => {
            Pose { position: pose.position + pose.forward() * s.forward_step, heading_deg: pose.heading_deg }
        }
        Action::Left => Pose { position: pose.position, heading_deg: wrap_heading(pose.heading_deg - s.turn_step_deg) },
        Action::Right => {
            Pose { position: pose.position, heading_deg: wrap_heading(pose.heading_deg + s.turn_step_deg) }
        }
    }
}

/// `heading_deg` brought into `(-180, 180]` (by whole turns; exact for whole degrees). Not
/// finite stays not finite.
#[inline]
pub fn wrap_heading(heading_deg: f32) -> f32 {
    if heading_deg > -180.0 && heading_deg <= 180.0 {
        return heading_deg;
    }
    let wrapped = (heading_deg + 180.0).rem_euclid(360.0) - 180.0;
    if wrapped <= -180.0 {
        wrapped + 360.0
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn at(x: f32, y: f32, heading_deg: f32) -> Pose {
        Pose { position: Vec2::new(x, y), heading_deg }
    }

    #[test]
    fn forward_moves_along_the_heading() {
        let s = AgentSettings::default();
        let up = integrate(&at(10.0, 10.0, -90.0), Action::Forward, &s);
        assert!((up.position - Vec2::new(10.0, 9.9)).length() < 1e-6, "{up:?}");
        assert_eq!(up.heading_deg, -90.0);
        let right = integrate(&at(10.0, 10.0, 0.0), Action::Forward, &s);
        assert_eq!(right.position, Vec2::new(10.1, 10.0));
    }

    #[test]
    fn left_decreases_and_right_increases_heading_in_place() {
        let s = AgentSettings::default();
        let p = at(3.0, 4.0, 0.0);
        assert_eq!(integrate(&p, Action::Left, &s), at(3.0, 4.0, -5.0));
        assert_eq!(integrate(&p, Action::Right, &s), at(3.0, 4.0, 5.0));
    }

    #[test]
    fn heading_wraps_into_half_open_range() {
        let s = AgentSettings::default();
        assert_eq!(integrate(&at(0.0, 0.0, 180.0), Action::Right, &s).heading_deg, -175.0);
        assert_eq!(integrate(&at(0.0, 0.0, -175.0), Action::Left, &s).heading_deg, 180.0);
        assert_eq!(integrate(&at(0.0, 0.0, 175.0), Action::Right, &s).heading_deg, 180.0);
        assert_eq!(wrap_heading(-180.0), 180.0);
        assert_eq!(wrap_heading(540.0), 180.0);
        assert_eq!(wrap_heading(-725.0), -5.0);
        assert!(wrap_heading(f32::NAN).is_nan());
    }

    #[test]
    fn a_full_circle_of_turns_is_exact() {
        let s = AgentSettings::default();
        for action in [Action::Left, Action::Right] {
            let mut p = at(1.0, 1.0, -90.0);
            for _ in 0..72 {
                p = integrate(&p, action, &s);
                assert_eq!(p.heading_deg, p.heading_deg.round(), "drifted to {}", p.heading_deg);
                assert!(p.heading_deg > -180.0 && p.heading_deg <= 180.0);
            }
            assert_eq!(p, at(1.0, 1.0, -90.0));
        }
    }
}
