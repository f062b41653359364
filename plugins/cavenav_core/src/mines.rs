//! Settings of the mine map families (beyond the paper): room-and-pillar panels, drifts with
//! dead-end branches, loops round pillar blocks, chambers joined by narrow passages, ramps with
//! switchbacks, drifts with pinch points, and a mix of them all; and of the hand-drawn suite.
//!
//! Every family has its own map size, step limit and the expert's way of exploring, so that a
//! family is a suite on its own. Lengths are in cells, angles in degrees.

use serde::{Deserialize, Serialize};

use crate::{Explore, SettingsError, MAX_CARVE_CELLS, MAX_EPISODE_STEPS, MAX_WORLD_SIDE};

/// Most features of one kind a family draws (branches, loops, chambers, pinches): each costs a
/// few passes over its cells, and tries to place it are bounded by a multiple of this.
pub const MAX_FEATURES: u32 = 64;

/// Room-and-pillar panels: square pillars of rock left standing in a grid between the rooms
/// (entries) and crosscuts, some pillars taken out (robbed), some crosscuts closed by rubble.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PillarsSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Side of a pillar, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub pillar: u32,
    /// Each side of each pillar gives up to this many cells (less than `pillar / 2`).
    pub pillar_jitter: u32,
    /// Width of the rooms and crosscuts between pillars (3..=[`MAX_CARVE_CELLS`]).
    pub entry_width: u32,
    /// Share of pillars taken out, leaving a wider opening, in [0, 1].
    pub robbed: f32,
    /// Share of the crosscuts between two pillars closed by rubble, in [0, 1]; a crosscut is only
    /// closed when every room stays reachable.
    pub blocked: f32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for PillarsSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            pillar: 8,
            pillar_jitter: 1,
            entry_width: 5,
            robbed: 0.1,
            blocked: 0.15,
            max_steps: 6000,
            expert_explore: Explore::Farthest,
        }
    }
}

/// A main drift with side branches at varied angles, each ending in a dead end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriftsSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Width of every drift, in cells (3..=[`MAX_CARVE_CELLS`]).
    pub drift_width: f32,
    /// Length of a segment of the main drift (1..=[`MAX_WORLD_SIDE`]).
    pub segment: u32,
    /// The main drift turns by up to this much between segments, degrees in [0, 90].
    pub bend_deg: f32,
    /// Side branches wanted (at most [`MAX_FEATURES`]); fewer when they do not fit.
    pub branches: u32,
    /// Shortest branch, in cells.
    pub branch_min: u32,
    /// Longest branch, in cells (at least `branch_min`, at most [`MAX_WORLD_SIDE`]).
    pub branch_max: u32,
    /// A branch leaves its drift at an angle in [`branch_angle_min_deg`, `branch_angle_max_deg`]
    /// to the way on, degrees in (0, 180).
    ///
    /// [`branch_angle_min_deg`]: DriftsSettings::branch_angle_min_deg
    /// [`branch_angle_max_deg`]: DriftsSettings::branch_angle_max_deg
    pub branch_angle_min_deg: f32,
    /// See [`DriftsSettings::branch_angle_min_deg`].
    pub branch_angle_max_deg: f32,
    /// Share of branches that bend once more (a dog-leg) before their dead end, in [0, 1].
    pub dog_leg: f32,
    /// Rock kept between drifts that do not meet, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub rock: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for DriftsSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            drift_width: 6.0,
            segment: 14,
            bend_deg: 35.0,
            branches: 6,
            branch_min: 8,
            branch_max: 20,
            branch_angle_min_deg: 30.0,
            branch_angle_max_deg: 150.0,
            dog_leg: 0.3,
            rock: 3,
            max_steps: 6000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// Drifts that run round pillar blocks (rings), the rings joined by drifts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopsSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Width of every drift, in cells (3..=[`MAX_CARVE_CELLS`]).
    pub drift_width: f32,
    /// Rings wanted (1..=[`MAX_FEATURES`]); fewer when they do not fit.
    pub loops: u32,
    /// Smallest radius of the pillar block a ring goes round, in cells (1..).
    pub block_min: u32,
    /// Largest radius of a pillar block (at least `block_min`, at most [`MAX_WORLD_SIDE`]).
    pub block_max: u32,
    /// Dead-end spurs off the rings (at most [`MAX_FEATURES`]).
    pub spurs: u32,
    /// Rock kept between drifts that do not meet, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub rock: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for LoopsSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            drift_width: 6.0,
            loops: 3,
            block_min: 4,
            block_max: 10,
            spurs: 2,
            rock: 3,
            max_steps: 6000,
            expert_explore: Explore::Farthest,
        }
    }
}

/// Chambers (round or oblong) joined by narrow passages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChambersSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Chambers wanted (2..=[`MAX_FEATURES`]); fewer when they do not fit.
    pub chambers: u32,
    /// Smallest chamber radius, in cells (2..).
    pub chamber_min: u32,
    /// Largest chamber radius (at least `chamber_min`, at most [`MAX_WORLD_SIDE`]).
    pub chamber_max: u32,
    /// Width of the passages, in cells (3..=[`MAX_CARVE_CELLS`]; 5 keeps a diagonal passage
    /// open to the body's 2-cell width).
    pub passage_width: f32,
    /// Chance of each extra passage beyond the tree that joins all chambers (a loop), in [0, 1].
    pub extra: f32,
    /// Rock kept between a passage and a chamber it does not join, in cells
    /// (1..=[`MAX_CARVE_CELLS`]).
    pub rock: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for ChambersSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            chambers: 7,
            chamber_min: 4,
            chamber_max: 8,
            passage_width: 5.0,
            extra: 0.2,
            rock: 3,
            max_steps: 6000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// A ramp: straight legs across the map, each turning back on the last in a sharp V (a
/// switchback).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RampsSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Width of the ramp, in cells (3..=[`MAX_CARVE_CELLS`]).
    pub drift_width: f32,
    /// Shortest leg, in cells (1..).
    pub leg_min: u32,
    /// Longest leg (at least `leg_min`, at most [`MAX_WORLD_SIDE`]).
    pub leg_max: u32,
    /// Each switchback turns the way on by an angle in [`turn_min_deg`, `turn_max_deg`]
    /// (90..=170 degrees; 180 would be a U-turn with no room to make it).
    ///
    /// [`turn_min_deg`]: RampsSettings::turn_min_deg
    /// [`turn_max_deg`]: RampsSettings::turn_max_deg
    pub turn_min_deg: f32,
    /// See [`RampsSettings::turn_min_deg`].
    pub turn_max_deg: f32,
    /// Rock kept between legs that do not meet, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub rock: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for RampsSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            drift_width: 6.0,
            leg_min: 20,
            leg_max: 45,
            turn_min_deg: 120.0,
            turn_max_deg: 150.0,
            rock: 3,
            max_steps: 6000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// A winding drift of straight, axis-aligned legs with pinch points: short stretches where the
/// rock closes in to `pinch_width` cells, one more than the body's width of 2 cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PinchesSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Width of the drift, in cells (an odd number, `pinch_width + 2..=`[`MAX_CARVE_CELLS`]).
    pub drift_width: u32,
    /// Shortest leg, in cells (1..).
    pub leg_min: u32,
    /// Longest leg (at least `leg_min`, at most [`MAX_WORLD_SIDE`]).
    pub leg_max: u32,
    /// Pinch points wanted (1..=[`MAX_FEATURES`]); fewer when the legs are too few.
    pub pinches: u32,
    /// Free width at a pinch, in cells (1..`drift_width`; 3 is the body's 2 cells plus one).
    pub pinch_width: u32,
    /// Length of a pinch along the drift, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub pinch_length: u32,
    /// Rock kept between legs that do not meet, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub rock: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for PinchesSettings {
    fn default() -> Self {
        Self {
            width: 80,
            height: 60,
            drift_width: 7,
            leg_min: 12,
            leg_max: 30,
            pinches: 3,
            pinch_width: 3,
            pinch_length: 3,
            rock: 3,
            max_steps: 6000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// One map of several parts, each a family above drawn in its own box (with that family's
/// settings), the parts joined by drifts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MixedSettings {
    /// Map columns (16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Map rows (16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
    /// Boxes across (1..=8); each holds one part.
    pub parts_across: u32,
    /// Boxes down (1..=8).
    pub parts_down: u32,
    /// Width of the drifts that join the parts, in cells (3..=[`MAX_CARVE_CELLS`]).
    pub drift_width: f32,
    /// Extra joins between neighbouring parts beyond the tree that joins them all (loops at the
    /// largest scale; at most [`MAX_FEATURES`]).
    pub extra_joins: u32,
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on this family (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for MixedSettings {
    fn default() -> Self {
        Self {
            width: 120,
            height: 90,
            parts_across: 3,
            parts_down: 2,
            drift_width: 6.0,
            extra_joins: 1,
            max_steps: 12000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// The hand-drawn maps of `assets/maps/handdrawn/` (the `handdrawn` suite).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HanddrawnSettings {
    /// Step limit of an episode (1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores on these maps (overrides `expert.explore`).
    pub expert_explore: Explore,
}

impl Default for HanddrawnSettings {
    fn default() -> Self {
        Self { max_steps: 12000, expert_explore: Explore::WallFollow }
    }
}

/// The mine sections of a preset, to check them together.
pub(crate) struct MineSections<'a> {
    pub pillars: &'a PillarsSettings,
    pub drifts: &'a DriftsSettings,
    pub loops: &'a LoopsSettings,
    pub chambers: &'a ChambersSettings,
    pub ramps: &'a RampsSettings,
    pub pinches: &'a PinchesSettings,
    pub mixed: &'a MixedSettings,
    pub handdrawn: &'a HanddrawnSettings,
}

/// A value out of its range: the dotted key, the value and the rule.
type Bad = (&'static str, String, &'static str);

fn side(key: &'static str, v: u32) -> Result<(), Bad> {
    if (16..=MAX_WORLD_SIDE).contains(&v) {
        Ok(())
    } else {
        Err((key, v.to_string(), "must be 16..=4096"))
    }
}

fn steps(key: &'static str, v: u32) -> Result<(), Bad> {
    if (1..=MAX_EPISODE_STEPS).contains(&v) {
        Ok(())
    } else {
        Err((key, v.to_string(), "must be 1..=100000"))
    }
}

fn within(key: &'static str, v: u32, lo: u32, hi: u32, why: &'static str) -> Result<(), Bad> {
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err((key, v.to_string(), why))
    }
}

fn width(key: &'static str, v: f32) -> Result<(), Bad> {
    if (3.0..=MAX_CARVE_CELLS as f32).contains(&v) {
        Ok(())
    } else {
        Err((key, v.to_string(), "must be in [3, 32] cells"))
    }
}

fn share(key: &'static str, v: f32) -> Result<(), Bad> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err((key, v.to_string(), "must be in [0, 1]"))
    }
}

fn range(key: &'static str, lo: u32, hi: u32, min: u32) -> Result<(), Bad> {
    if lo >= min && lo <= hi && hi <= MAX_WORLD_SIDE {
        Ok(())
    } else {
        Err((key, format!("{lo}..{hi}"), "must be a range min <= max within 1..=4096 (see the preset's comment)"))
    }
}

const ROCK: &str = "must be 1..=32 cells";

impl MineSections<'_> {
    /// Checks every value against its range (every count and size bounded), naming the key.
    pub(crate) fn validate(&self, path: &str) -> Result<(), SettingsError> {
        self.check().map_err(|(key, value, why)| SettingsError::Invalid { path: path.into(), key, value, why })
    }

    fn check(&self) -> Result<(), Bad> {
        let p = self.pillars;
        side("pillars.width", p.width)?;
        side("pillars.height", p.height)?;
        within("pillars.pillar", p.pillar, 1, MAX_CARVE_CELLS, "must be 1..=32 cells")?;
        if p.pillar_jitter > 0 && u64::from(p.pillar_jitter) * 2 >= u64::from(p.pillar) {
            return Err(("pillars.pillar_jitter", p.pillar_jitter.to_string(), "must be less than pillar / 2"));
        }
        within("pillars.entry_width", p.entry_width, 3, MAX_CARVE_CELLS, "must be 3..=32 cells")?;
        share("pillars.robbed", p.robbed)?;
        share("pillars.blocked", p.blocked)?;
        steps("pillars.max_steps", p.max_steps)?;

        let d = self.drifts;
        side("drifts.width", d.width)?;
        side("drifts.height", d.height)?;
        width("drifts.drift_width", d.drift_width)?;
        within("drifts.segment", d.segment, 1, MAX_WORLD_SIDE, "must be 1..=4096 cells")?;
        if !(0.0..=90.0).contains(&d.bend_deg) {
            return Err(("drifts.bend_deg", d.bend_deg.to_string(), "must be in [0, 90] degrees"));
        }
        within("drifts.branches", d.branches, 0, MAX_FEATURES, "must be 0..=64")?;
        range("drifts.branch_min", d.branch_min, d.branch_max, 1)?;
        let (lo, hi) = (d.branch_angle_min_deg, d.branch_angle_max_deg);
        if !(lo > 0.0 && lo <= hi && hi < 180.0) {
            return Err(("drifts.branch_angle_min_deg", format!("{lo}..{hi}"), "must be 0 < min <= max < 180"));
        }
        share("drifts.dog_leg", d.dog_leg)?;
        within("drifts.rock", d.rock, 1, MAX_CARVE_CELLS, ROCK)?;
        steps("drifts.max_steps", d.max_steps)?;

        let l = self.loops;
        side("loops.width", l.width)?;
        side("loops.height", l.height)?;
        width("loops.drift_width", l.drift_width)?;
        within("loops.loops", l.loops, 1, MAX_FEATURES, "must be 1..=64")?;
        range("loops.block_min", l.block_min, l.block_max, 1)?;
        within("loops.spurs", l.spurs, 0, MAX_FEATURES, "must be 0..=64")?;
        within("loops.rock", l.rock, 1, MAX_CARVE_CELLS, ROCK)?;
        steps("loops.max_steps", l.max_steps)?;

        let c = self.chambers;
        side("chambers.width", c.width)?;
        side("chambers.height", c.height)?;
        within("chambers.chambers", c.chambers, 2, MAX_FEATURES, "must be 2..=64")?;
        range("chambers.chamber_min", c.chamber_min, c.chamber_max, 2)?;
        width("chambers.passage_width", c.passage_width)?;
        share("chambers.extra", c.extra)?;
        within("chambers.rock", c.rock, 1, MAX_CARVE_CELLS, ROCK)?;
        steps("chambers.max_steps", c.max_steps)?;

        let r = self.ramps;
        side("ramps.width", r.width)?;
        side("ramps.height", r.height)?;
        width("ramps.drift_width", r.drift_width)?;
        range("ramps.leg_min", r.leg_min, r.leg_max, 1)?;
        let (lo, hi) = (r.turn_min_deg, r.turn_max_deg);
        if !(lo >= 90.0 && lo <= hi && hi <= 170.0) {
            return Err(("ramps.turn_min_deg", format!("{lo}..{hi}"), "must be 90 <= min <= max <= 170"));
        }
        within("ramps.rock", r.rock, 1, MAX_CARVE_CELLS, ROCK)?;
        steps("ramps.max_steps", r.max_steps)?;

        let n = self.pinches;
        side("pinches.width", n.width)?;
        side("pinches.height", n.height)?;
        within("pinches.pinch_width", n.pinch_width, 1, MAX_CARVE_CELLS - 2, "must be 1..=30 cells")?;
        let odd = n.drift_width % 2 == 1 && n.drift_width >= n.pinch_width + 2;
        if !odd || n.drift_width > MAX_CARVE_CELLS {
            return Err(("pinches.drift_width", n.drift_width.to_string(), "must be odd, pinch_width + 2..=32"));
        }
        range("pinches.leg_min", n.leg_min, n.leg_max, 1)?;
        within("pinches.pinches", n.pinches, 1, MAX_FEATURES, "must be 1..=64")?;
        within("pinches.pinch_length", n.pinch_length, 1, MAX_CARVE_CELLS, "must be 1..=32 cells")?;
        within("pinches.rock", n.rock, 1, MAX_CARVE_CELLS, ROCK)?;
        steps("pinches.max_steps", n.max_steps)?;

        let m = self.mixed;
        side("mixed.width", m.width)?;
        side("mixed.height", m.height)?;
        within("mixed.parts_across", m.parts_across, 1, 8, "must be 1..=8")?;
        within("mixed.parts_down", m.parts_down, 1, 8, "must be 1..=8")?;
        width("mixed.drift_width", m.drift_width)?;
        within("mixed.extra_joins", m.extra_joins, 0, MAX_FEATURES, "must be 0..=64")?;
        steps("mixed.max_steps", m.max_steps)?;

        steps("handdrawn.max_steps", self.handdrawn.max_steps)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::Preset;

    #[test]
    fn mine_sections_are_bounded_and_named() {
        for (toml, key) in [
            ("[pillars]\npillar = 1000\n", "pillars.pillar"),
            ("[pillars]\npillar_jitter = 4000000000\n", "pillars.pillar_jitter"),
            ("[drifts]\nbranches = 65\n", "drifts.branches"),
            ("[drifts]\nbranch_min = 30\n", "drifts.branch_min"),
            ("[drifts]\nbranch_angle_max_deg = 180.0\n", "drifts.branch_angle_min_deg"),
            ("[loops]\nloops = 0\n", "loops.loops"),
            ("[chambers]\npassage_width = 2.0\n", "chambers.passage_width"),
            ("[ramps]\nturn_max_deg = 179.0\n", "ramps.turn_min_deg"),
            ("[pinches]\ndrift_width = 8\n", "pinches.drift_width"),
            ("[pinches]\npinch_width = 6\n", "pinches.drift_width"),
            ("[mixed]\nwidth = 5000\n", "mixed.width"),
            ("[mixed]\nparts_across = 9\n", "mixed.parts_across"),
            ("[handdrawn]\nmax_steps = 0\n", "handdrawn.max_steps"),
        ] {
            let err = Preset::from_toml(toml, "mine.toml").unwrap_err().to_string();
            assert!(err.contains("mine.toml") && err.contains(key), "{toml}: {err}");
        }
        let err = Preset::from_toml("[ramps]\nbogus = 1\n", "mine.toml").unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
        Preset::from_toml("[pinches]\ndrift_width = 5\npinch_width = 3\n[mixed]\nwidth = 200\n", "ok.toml").unwrap();
    }
}
