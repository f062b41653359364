//! Conversions between cavenav's [`Pose`] and rapier's rigid-body position.
//!
//! Both live in the same frame: map cells as rapier length units, the screen's `y`-down axes
//! used as they are (rapier has no preferred handedness without gravity). A heading of `h`
//! degrees is a rotation by `h` (converted to radians), so the body's local `+x` axis is the
//! agent's forward `(cos h, sin h)`.
//!
//! Rapier keeps a rotation as a unit complex number, which cannot hold a heading in degrees
//! exactly; [`pose_from_rapier`] therefore keeps the heading it is given when rapier's rotation
//! agrees with it, so headings on the 5-degree lattice stay exact through a round trip.

use cavenav_core::Pose;
use rapier2d::math::{Pose as RapierPose, Rotation, Vector};

/// Largest difference, in degrees, between rapier's rotation and a hinted heading for which
/// [`pose_from_rapier`] keeps the hint. Far above `f32` round-off of a sin/cos pair, far below
/// any turn step.
pub const HEADING_TOLERANCE_DEG: f32 = 1e-3;

/// Rapier's position for `pose`: translation in cells, rotation by the heading.
#[inline]
pub fn pose_to_rapier(pose: &Pose) -> RapierPose {
    RapierPose::from_parts(Vector::new(pose.position.x, pose.position.y), Rotation::new(pose.heading_deg.to_radians()))
}

/// The heading, in degrees in `(-180, 180]`, of a rapier rotation.
#[inline]
pub fn heading_from_rotation(rotation: &Rotation) -> f32 {
    let heading = rotation.angle().to_degrees();
    if heading <= -180.0 {
        heading + 360.0
    } else {
        heading
    }
}

/// The [`Pose`] of a rapier position. The heading is `hint_deg` when rapier's rotation agrees
/// with it within [`HEADING_TOLERANCE_DEG`] (the usual case: the hint is the heading rapier was
/// given), otherwise the heading read from the rotation.
#[inline]
pub fn pose_from_rapier(position: &RapierPose, hint_deg: f32) -> Pose {
    let read = heading_from_rotation(&position.rotation);
    let diff = (read - hint_deg).rem_euclid(360.0);
    let agrees = diff.min(360.0 - diff) <= HEADING_TOLERANCE_DEG;
    Pose {
        position: glam::Vec2::new(position.translation.x, position.translation.y),
        heading_deg: if agrees { hint_deg } else { read },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    fn pose(x: f32, y: f32, heading_deg: f32) -> Pose {
        Pose { position: Vec2::new(x, y), heading_deg }
    }

    #[test]
    fn body_x_axis_is_the_agent_forward() {
        for heading in [-90.0, 0.0, 35.0, 180.0, -175.0] {
            let p = pose(3.5, 7.25, heading);
            let rapier = pose_to_rapier(&p);
            let ahead = rapier.transform_point(Vector::new(1.0, 0.0));
            let expected = p.position + p.forward();
            assert!((ahead - expected).length() < 1e-5, "heading {heading}: {ahead:?} vs {expected:?}");
        }
    }

    #[test]
    fn round_trip_is_exact_with_the_hint() {
        for k in -35..=36 {
            let p = pose(12.3, 4.5, k as f32 * 5.0);
            let back = pose_from_rapier(&pose_to_rapier(&p), p.heading_deg);
            assert_eq!(back, p, "heading {}", p.heading_deg);
        }
    }

    #[test]
    fn wrong_hint_is_ignored() {
        let rapier = pose_to_rapier(&pose(1.0, 2.0, 90.0));
        let back = pose_from_rapier(&rapier, 0.0);
        assert!((back.heading_deg - 90.0).abs() < 1e-4, "{back:?}");
        assert_eq!(back.position, Vec2::new(1.0, 2.0));
    }

    #[test]
    fn hint_on_the_other_side_of_the_seam_still_agrees() {
        // 180 and -180 are the same heading: the hint wins whichever way it is written.
        let rapier = pose_to_rapier(&pose(0.0, 0.0, 180.0));
        assert_eq!(pose_from_rapier(&rapier, 180.0).heading_deg, 180.0);
        assert_eq!(pose_from_rapier(&rapier, -180.0).heading_deg, -180.0);
    }

    #[test]
    fn heading_read_back_is_in_half_open_range() {
        let h = heading_from_rotation(&Rotation::new(std::f32::consts::PI));
        assert!(h > -180.0 && h <= 180.0, "{h}");
        let h = heading_from_rotation(&Rotation::new(-std::f32::consts::PI));
        assert!(h > -180.0 && h <= 180.0, "{h}");
    }
}
