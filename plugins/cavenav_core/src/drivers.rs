//! Drivers as plugins: each registers a name, a marker component its system queries for, and
//! which built-in sensors it reads. Core knows no driver by name.

use bevy_app::App;
use bevy_ecs::prelude::*;
use bevy_ecs::world::EntityWorldMut;

/// Which of an agent's built-in sensors someone reads after `TickSystems::Sense`: a consumer (a
/// driver, the recorder, a frame dump) declares it, so that a backend that computes the
/// readings elsewhere (the GPU) copies back only these. The CPU backend writes every sensor of
/// every running agent regardless.
///
/// As a component it is a declaration of its own on one agent, added to what the agent's
/// driver and the App's other consumers read.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct SensorReadback {
    /// The `Lidar` is read.
    pub lidar: bool,
    /// The `Camera` is read.
    pub camera: bool,
}

impl SensorReadback {
    /// Nothing is read.
    pub const NONE: Self = Self { lidar: false, camera: false };
    /// Only the LiDAR.
    pub const LIDAR: Self = Self { lidar: true, camera: false };
    /// Only the camera.
    pub const CAMERA: Self = Self { lidar: false, camera: true };
    /// Both sensors.
    pub const BOTH: Self = Self { lidar: true, camera: true };

    /// True when some sensor is read.
    pub fn any(self) -> bool {
        self.lidar || self.camera
    }
}

impl SensorReadback {
    /// What the observation features read: the built-in `camera` and `lidar` features read
    /// those components; a feature of another name may read either (its extractor is opaque),
    /// so it counts as both.
    pub fn of_features(features: &crate::ObservationFeatures) -> Self {
        features.specs().fold(Self::NONE, |read, spec| {
            read | match spec.name.as_str() {
                "camera" => Self::CAMERA,
                "lidar" => Self::LIDAR,
                _ => Self::BOTH,
            }
        })
    }
}

impl std::ops::BitOr for SensorReadback {
    type Output = Self;

    fn bitor(self, other: Self) -> Self {
        Self { lidar: self.lidar || other.lidar, camera: self.camera || other.camera }
    }
}

/// Who chooses an agent's `Action`: the name of a registered driver (`expert`, `oracle`,
/// `policy`, ...). Reports and datasets record it; the driver's own system finds its agents
/// by its marker component, which [`set_driver`] inserts with this.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Driver(&'static str);

impl Driver {
    /// The driver's name.
    pub fn name(self) -> &'static str {
        self.0
    }
}

/// A registered driver.
#[derive(Clone, Copy, Debug)]
pub struct DriverEntry {
    /// Its name, as in reports, datasets and on the command line.
    pub name: &'static str,
    /// Which built-in sensors it reads of the agents it drives.
    pub reads: SensorReadback,
    mark: fn(&mut EntityWorldMut),
    unmark: fn(&mut EntityWorldMut),
}

/// The drivers an App knows, in registration order.
#[derive(Resource, Clone, Debug, Default)]
pub struct Drivers {
    entries: Vec<DriverEntry>,
}

impl Drivers {
    /// The driver called `name`.
    pub fn get(&self, name: &str) -> Option<&DriverEntry> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// What the driver called `name` reads; an unknown driver is taken to read both sensors.
    pub fn reads(&self, name: &str) -> SensorReadback {
        self.get(name).map_or(SensorReadback::BOTH, |e| e.reads)
    }

    /// Every driver's name, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.entries.iter().map(|e| e.name).collect()
    }
}

/// A driver name that no plugin of the App registered.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no driver `{name}` in this App: {}", if known.is_empty() { "none is registered (add a driver plugin)".to_string() } else { format!("choose from {}", known.join(", ")) })]
pub struct UnknownDriver {
    /// The name asked for.
    pub name: String,
    /// The drivers registered.
    pub known: Vec<&'static str>,
}

/// Registering drivers on an App.
pub trait DriverAppExt {
    /// Registers driver `name`: [`set_driver`] gives its agents the marker component `M`
    /// (which its system queries with `With<M>`) and a [`Driver`] naming it; `reads` says which
    /// built-in sensors it reads of them. Registering a name again replaces its entry.
    fn add_driver<M: Component + Default>(&mut self, name: &'static str, reads: SensorReadback) -> &mut Self;
}

impl DriverAppExt for App {
    fn add_driver<M: Component + Default>(&mut self, name: &'static str, reads: SensorReadback) -> &mut Self {
        let entry = DriverEntry {
            name,
            reads,
            mark: |agent| {
                agent.insert(M::default());
            },
            unmark: |agent| {
                agent.remove::<M>();
            },
        };
        let mut drivers = self.world_mut().get_resource_or_init::<Drivers>();
        match drivers.entries.iter_mut().find(|e| e.name == name) {
            Some(old) => *old = entry,
            None => drivers.entries.push(entry),
        }
        self
    }
}

/// Makes `agent` driven by the driver called `name`: the previous driver's marker out, this
/// one's marker and [`Driver`] in.
pub fn set_driver(world: &mut World, agent: Entity, name: &str) -> Result<(), UnknownDriver> {
    let drivers = world.get_resource::<Drivers>().cloned().unwrap_or_default();
    let entry = *drivers.get(name).ok_or_else(|| UnknownDriver { name: name.to_string(), known: drivers.names() })?;
    let Ok(mut agent) = world.get_entity_mut(agent) else {
        return Ok(());
    };
    if let Some(old) = agent.get::<Driver>().and_then(|d| drivers.get(d.name())) {
        (old.unmark)(&mut agent);
    }
    (entry.mark)(&mut agent);
    agent.insert(Driver(entry.name));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Component, Default)]
    struct Walker;
    #[derive(Component, Default)]
    struct Sleeper;

    #[test]
    fn a_driver_swaps_markers_and_unknown_names_are_refused() {
        let mut app = App::new();
        app.add_driver::<Walker>("walker", SensorReadback::LIDAR);
        app.add_driver::<Sleeper>("sleeper", SensorReadback::NONE);
        let world = app.world_mut();
        let agent = world.spawn_empty().id();
        set_driver(world, agent, "walker").unwrap();
        assert!(world.get::<Walker>(agent).is_some());
        assert_eq!(world.get::<Driver>(agent).map(|d| d.name()), Some("walker"));
        set_driver(world, agent, "sleeper").unwrap();
        assert!(world.get::<Walker>(agent).is_none() && world.get::<Sleeper>(agent).is_some());
        let err = set_driver(world, agent, "flyer").unwrap_err();
        assert_eq!(err.to_string(), "no driver `flyer` in this App: choose from walker, sleeper");
        let drivers = world.resource::<Drivers>();
        assert_eq!((drivers.reads("walker"), drivers.reads("flyer")), (SensorReadback::LIDAR, SensorReadback::BOTH));
    }
}
