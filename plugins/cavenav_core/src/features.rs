//! Observation features: what an agent's sensors give a learner, described once and read the
//! same way by the recorder (datasets), the policy (inference) and any third-party sensor.
//!
//! A feature is a [`FeatureSpec`] (name, per-frame shape, element type, normaliser, kind) plus
//! an extractor: a function that borrows the feature's current value from an agent entity, as a
//! [`FeatureValue`]. Sensors write their readings into components during
//! [`crate::TickSystems::Sense`]; extractors only read those components.
//!
//! [`ObservationFeatures`] is the ordered list of an App's features; see it for adding one,
//! and [`crate::SensorAppExt`] for the whole sensor extension point (features and overlays).

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{Action, Camera, Lidar, Preset};

/// Element type of a feature.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    /// Unsigned byte (images).
    U8,
    /// 32-bit float, little-endian on disk.
    F32,
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::U8 => 1,
            Dtype::F32 => 4,
        }
    }

    /// Lowercase name, as in dataset metadata.
    pub fn name(self) -> &'static str {
        match self {
            Dtype::U8 => "u8",
            Dtype::F32 => "f32",
        }
    }
}

/// How a network should treat a feature.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureKind {
    /// A flat vector (dense layers).
    Vector,
    /// A `height x width x channels` image (convolutions).
    Image,
}

/// Description of one observation feature, per frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureSpec {
    /// Unique name: lowercase ASCII letters, digits, `_` and `.`, starting with a letter.
    pub name: String,
    /// Shape of one frame's value (an image is `[height, width, 3]`).
    pub shape: Vec<usize>,
    /// Element type.
    pub dtype: Dtype,
    /// The network sees `value / normaliser`.
    pub normaliser: f32,
    /// Vector or image.
    pub kind: FeatureKind,
}

impl FeatureSpec {
    /// A spec; check it with [`FeatureSpec::validate`] (registration does).
    pub fn new(name: &str, shape: Vec<usize>, dtype: Dtype, kind: FeatureKind, normaliser: f32) -> Self {
        Self { name: name.into(), shape, dtype, normaliser, kind }
    }

    /// Elements in one frame's value (the product of the shape).
    pub fn elements(&self) -> usize {
        self.shape.iter().product()
    }

    /// Bytes in one frame's value.
    pub fn frame_bytes(&self) -> usize {
        self.elements() * self.dtype.size()
    }

    /// Checks the name, shape and normaliser.
    pub fn validate(&self) -> Result<(), FeatureError> {
        let bad = |why: &'static str| Err(FeatureError::Invalid { feature: self.name.clone(), why });
        let mut chars = self.name.chars();
        if !chars.next().is_some_and(|c| c.is_ascii_lowercase())
            || !chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '.')
        {
            return bad("the name must be lowercase ASCII letters, digits, `_` or `.`, starting with a letter");
        }
        if self.shape.is_empty() || self.shape.contains(&0) {
            return bad("the shape must have at least one axis and no zero-length axis");
        }
        if self.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).is_none_or(|n| n > 1 << 30) {
            return bad("a frame must hold at most 2^30 elements");
        }
        if self.kind == FeatureKind::Image && self.shape.len() != 3 {
            return bad("an image has the shape [height, width, channels]");
        }
        if !(self.normaliser.is_finite() && self.normaliser > 0.0) {
            return bad("the normaliser must be positive and finite");
        }
        Ok(())
    }
}

/// One frame's value of a feature, borrowed from a component of the agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FeatureValue<'a> {
    /// Bytes.
    U8(&'a [u8]),
    /// Floats.
    F32(&'a [f32]),
}

impl FeatureValue<'_> {
    /// Element type of the value.
    pub fn dtype(&self) -> Dtype {
        match self {
            FeatureValue::U8(_) => Dtype::U8,
            FeatureValue::F32(_) => Dtype::F32,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            FeatureValue::U8(v) => v.len(),
            FeatureValue::F32(v) => v.len(),
        }
    }

    /// True when the value has no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Reads a feature of an agent: `None` when the agent lacks the component it comes from.
///
/// Any `Fn(EntityRef<'w>) -> Option<FeatureValue<'w>>` closure or function is one; the value
/// borrows from the entity, so reading a feature copies nothing.
pub type FeatureExtractor = Box<dyn for<'w> Fn(EntityRef<'w>) -> Option<FeatureValue<'w>> + Send + Sync>;

/// A feature could not be registered or read.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FeatureError {
    /// The spec is malformed.
    #[error("observation feature `{feature}` is invalid: {why}")]
    Invalid {
        /// The feature name.
        feature: String,
        /// What is wrong.
        why: &'static str,
    },
    /// Another feature has this name.
    #[error("observation feature `{feature}` is registered twice")]
    Duplicate {
        /// The feature name.
        feature: String,
    },
    /// The agent has no such reading (its component is missing).
    #[error("agent {entity} has no `{feature}` reading")]
    Missing {
        /// The feature name.
        feature: String,
        /// The agent entity, printed.
        entity: String,
    },
    /// The reading does not have the declared type or number of elements.
    #[error(
        "agent {entity}: `{feature}` reading is {found_len} x {found}, the spec declares {expected_len} x {expected}"
    )]
    WrongShape {
        /// The feature name.
        feature: String,
        /// The agent entity, printed.
        entity: String,
        /// Declared element type.
        expected: &'static str,
        /// Declared number of elements.
        expected_len: usize,
        /// Element type read.
        found: &'static str,
        /// Number of elements read.
        found_len: usize,
    },
}

/// The observation features of an App, in a fixed order (datasets and networks use this
/// order). It starts from [`builtin_features`] (`camera`, `lidar`); a sensor plugin in its own
/// crate adds one with [`ObservationFeatures::init`] and [`ObservationFeatures::register`]:
///
/// ```
/// use bevy_ecs::prelude::*;
/// use cavenav_core::{Dtype, FeatureKind, FeatureSpec, FeatureValue, ObservationFeatures, Preset};
///
/// /// A third-party sensor's reading: distance to the goal, in cells.
/// #[derive(Component)]
/// struct GoalDistance([f32; 1]);
///
/// let mut world = World::new();
/// world.insert_resource(Preset::paper());
/// let spec = FeatureSpec::new("goal_distance", vec![1], Dtype::F32, FeatureKind::Vector, 100.0);
/// ObservationFeatures::init(&mut world)
///     .register(spec, |agent| agent.get::<GoalDistance>().map(|d| FeatureValue::F32(&d.0)))
///     .unwrap();
/// let names: Vec<_> = world.resource::<ObservationFeatures>().specs().map(|s| s.name.clone()).collect();
/// assert_eq!(names, ["camera", "lidar", "goal_distance"]);
/// ```
#[derive(Resource, Default)]
pub struct ObservationFeatures {
    entries: Vec<(FeatureSpec, FeatureExtractor)>,
}

impl std::fmt::Debug for ObservationFeatures {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.specs()).finish()
    }
}

impl ObservationFeatures {
    /// No feature.
    pub fn empty() -> Self {
        Self::default()
    }

    /// The built-in features of `preset`: `camera`, then `lidar` (see [`builtin_features`]):
    /// a spec and an extractor each, like any sensor's. (They are not validated here: a preset
    /// that fails its own validation still lists them, and consumers report the bad shape.)
    pub fn builtin(preset: &Preset) -> Self {
        Self { entries: builtin_features(preset).into() }
    }

    /// The world's features, inserting the built-in ones of its [`Preset`] (the paper's when
    /// there is none) first if the resource is absent. The entry point for plugins that add or
    /// read features.
    pub fn init(world: &mut World) -> Mut<'_, ObservationFeatures> {
        resource_or_builtin(world, Self::builtin)
    }

    /// Appends a feature. Fails on a malformed spec or a name already taken.
    pub fn register(
        &mut self,
        spec: FeatureSpec,
        extractor: impl for<'w> Fn(EntityRef<'w>) -> Option<FeatureValue<'w>> + Send + Sync + 'static,
    ) -> Result<(), FeatureError> {
        spec.validate()?;
        if self.index_of(&spec.name).is_some() {
            return Err(FeatureError::Duplicate { feature: spec.name });
        }
        self.entries.push((spec, Box::new(extractor)));
        Ok(())
    }

    /// The specs, in order.
    pub fn specs(&self) -> impl ExactSizeIterator<Item = &FeatureSpec> + '_ {
        self.entries.iter().map(|(spec, _)| spec)
    }

    /// Number of features.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when there is no feature.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Position of the feature called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|(spec, _)| spec.name == name)
    }

    /// The spec of the feature called `name`.
    pub fn get(&self, name: &str) -> Option<&FeatureSpec> {
        self.entries.iter().find(|(spec, _)| spec.name == name).map(|(spec, _)| spec)
    }

    /// Reads feature `index` of `agent`, checking it against its spec.
    /// Returns `None` when `index` is out of range.
    pub fn extract<'w>(&self, index: usize, agent: EntityRef<'w>) -> Option<Result<FeatureValue<'w>, FeatureError>> {
        let (spec, extractor) = self.entries.get(index)?;
        let entity = || agent.id().to_string();
        let Some(value) = extractor(agent) else {
            return Some(Err(FeatureError::Missing { feature: spec.name.clone(), entity: entity() }));
        };
        if value.dtype() != spec.dtype || value.len() != spec.elements() {
            return Some(Err(FeatureError::WrongShape {
                feature: spec.name.clone(),
                entity: entity(),
                expected: spec.dtype.name(),
                expected_len: spec.elements(),
                found: value.dtype().name(),
                found_len: value.len(),
            }));
        }
        Some(Ok(value))
    }

    /// Reads every feature of `agent`, in order, into `values` (cleared first). Reuse one
    /// `values` for all agents of a tick: it borrows from the world, not from the agent.
    pub fn extract_all<'w>(
        &self,
        agent: EntityRef<'w>,
        values: &mut Vec<FeatureValue<'w>>,
    ) -> Result<(), FeatureError> {
        values.clear();
        for index in 0..self.entries.len() {
            if let Some(value) = self.extract(index, agent) {
                values.push(value?);
            }
        }
        Ok(())
    }
}

fn camera_value(agent: EntityRef<'_>) -> Option<FeatureValue<'_>> {
    agent.get::<Camera>().map(|camera| FeatureValue::U8(&camera.pixels))
}

fn lidar_value(agent: EntityRef<'_>) -> Option<FeatureValue<'_>> {
    agent.get::<Lidar>().map(|lidar| FeatureValue::F32(&lidar.ranges))
}

/// The world's `R`, inserting `builtin(preset)` first (the world's [`Preset`], the paper's when
/// there is none) if the resource is absent: how the sensor registries start.
pub(crate) fn resource_or_builtin<R: Resource<Mutability = bevy_ecs::component::Mutable>>(
    world: &mut World,
    builtin: impl FnOnce(&Preset) -> R,
) -> Mut<'_, R> {
    if !world.contains_resource::<R>() {
        let value = match world.get_resource::<Preset>() {
            Some(preset) => builtin(preset),
            None => builtin(&Preset::paper()),
        };
        world.insert_resource(value);
    }
    world.resource_mut::<R>()
}

/// The built-in features of `preset`, in order:
/// - `camera`: [`Camera::pixels`], `u8 [height, width, 3]`, normaliser 255, image;
/// - `lidar`: [`Lidar::ranges`] in cells, `f32 [rays]`, normaliser `preset.lidar.normaliser`, vector.
pub fn builtin_features(preset: &Preset) -> [(FeatureSpec, FeatureExtractor); 2] {
    let cam = &preset.camera;
    let camera = FeatureSpec::new(
        "camera",
        vec![cam.height as usize, cam.width as usize, 3],
        Dtype::U8,
        FeatureKind::Image,
        255.0,
    );
    let lidar = FeatureSpec::new(
        "lidar",
        vec![preset.lidar.rays as usize],
        Dtype::F32,
        FeatureKind::Vector,
        preset.lidar.normaliser,
    );
    [(camera, Box::new(camera_value)), (lidar, Box::new(lidar_value))]
}

/// The action an expert would take at this tick, on an agent that someone else drives
/// (DAgger: the policy drives, the expert labels). Written in [`crate::TickSystems::Decide`];
/// the recorder stores it beside the applied [`Action`].
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ExpertLabel(pub Action);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_specs_follow_the_preset() {
        let mut preset = Preset::paper();
        preset.camera.height = 32;
        preset.lidar.rays = 7;
        let features = ObservationFeatures::builtin(&preset);
        let specs: Vec<_> = features.specs().cloned().collect();
        assert_eq!(specs[0].name, "camera");
        assert_eq!(specs[0].shape, [32, 64, 3]);
        assert_eq!((specs[0].dtype, specs[0].kind, specs[0].normaliser), (Dtype::U8, FeatureKind::Image, 255.0));
        assert_eq!(specs[1].name, "lidar");
        assert_eq!(specs[1].shape, [7]);
        assert_eq!((specs[1].dtype, specs[1].normaliser), (Dtype::F32, 13.3));
        for spec in &specs {
            spec.validate().unwrap();
        }
    }

    #[test]
    fn extraction_reads_components_and_checks_shapes() {
        let mut world = World::new();
        let features = ObservationFeatures::builtin(&Preset::paper());
        let good = world
            .spawn((
                Camera { width: 64, height: 64, pixels: vec![7; 64 * 64 * 3] },
                Lidar { ranges: vec![1.5; 20], hit_goal: vec![false; 20] },
            ))
            .id();
        let short = world.spawn(Lidar { ranges: vec![1.0; 3], hit_goal: vec![] }).id();

        let camera = features.extract(0, world.entity(good)).unwrap().unwrap();
        assert_eq!(camera, FeatureValue::U8(&[7; 64 * 64 * 3]));
        let lidar = features.extract(1, world.entity(good)).unwrap().unwrap();
        assert_eq!(lidar, FeatureValue::F32(&[1.5; 20]));

        let missing = features.extract(0, world.entity(short)).unwrap().unwrap_err();
        assert!(matches!(missing, FeatureError::Missing { ref feature, .. } if feature == "camera"), "{missing}");
        let wrong = features.extract(1, world.entity(short)).unwrap().unwrap_err();
        assert!(wrong.to_string().contains("3 x f32") && wrong.to_string().contains("20 x f32"), "{wrong}");
        assert!(features.extract(2, world.entity(good)).is_none());

        let mut values = vec![FeatureValue::U8(&[])];
        features.extract_all(world.entity(good), &mut values).unwrap();
        assert_eq!(values.len(), 2, "cleared, then one value per feature");
        assert!(features.extract_all(world.entity(short), &mut values).is_err());
    }

    #[test]
    fn registration_refuses_duplicates_and_bad_specs() {
        let mut features = ObservationFeatures::builtin(&Preset::paper());
        let lidar = features.get("lidar").unwrap().clone();
        let err = features.register(lidar, |_| None).unwrap_err();
        assert_eq!(err, FeatureError::Duplicate { feature: "lidar".into() });
        for (name, shape, normaliser) in [
            ("Bad Name", vec![1], 1.0),
            ("ok", vec![], 1.0),
            ("ok", vec![2, 0], 1.0),
            ("ok", vec![2], 0.0),
            ("ok", vec![2], f32::NAN),
        ] {
            let spec = FeatureSpec::new(name, shape, Dtype::F32, FeatureKind::Vector, normaliser);
            assert!(matches!(features.register(spec, |_| None), Err(FeatureError::Invalid { .. })));
        }
        let image = FeatureSpec::new("depth", vec![64, 64], Dtype::F32, FeatureKind::Image, 1.0);
        assert!(features.register(image, |_| None).is_err());
        assert_eq!(features.len(), 2);
    }

    #[test]
    fn specs_serialise_with_lowercase_names() {
        let spec = FeatureSpec::new("lidar", vec![20], Dtype::F32, FeatureKind::Vector, 13.3);
        let text = toml::to_string(&spec).unwrap();
        assert!(text.contains("dtype = \"f32\"") && text.contains("kind = \"vector\""), "{text}");
        assert_eq!(toml::from_str::<FeatureSpec>(&text).unwrap(), spec);
    }
}
