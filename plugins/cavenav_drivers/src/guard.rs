//! The contact guard as a reflex under any driver: a forward step onto a wall the agent sees
//! becomes a turn away from it.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, Episode, EpisodeStatus, InEnv, Lidar, Preset, SensorReadback, SimTick, TickSystems,
};
use rayon::prelude::*;

use crate::{contact_guard, Perception};

/// Marks the agents whose actions the contact guard checks. The guard reads both sensors of
/// them, which it declares ([`SensorReadback::BOTH`], required with it), whoever drives.
#[derive(Component, Clone, Copy, Debug, Default)]
#[require(SensorReadback = SensorReadback::BOTH)]
pub struct ContactGuard;

/// The system set of [`ContactGuardPlugin`]: after [`TickSystems::Decide`], before
/// [`TickSystems::Perturb`], so it sees every driver's action and noise still overrides it.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct GuardSystems;

/// The scripted expert's contact test as a reflex under another driver (a network).
///
/// Systems, in [`SimTick`], in [`GuardSystems`]:
/// - [`guard_contacts`]: for every agent with a [`ContactGuard`] in a running episode, a
///   forward step that would bring the body, 0.1 cells wider on each side, onto a wall the
///   agent's LiDAR and camera show becomes the turn away from it (`contact_guard`).
///
/// Give agents the component yourself, or make it required by a driver's marker
/// (`app.register_required_components::<PolicyDriven, ContactGuard>()`).
pub struct ContactGuardPlugin;

impl Plugin for ContactGuardPlugin {
    fn build(&self, app: &mut App) {
        app.configure_sets(SimTick, GuardSystems.after(TickSystems::Decide).before(TickSystems::Perturb));
        app.add_systems(SimTick, guard_contacts.in_set(GuardSystems));
    }
}

/// See [`ContactGuardPlugin`].
#[allow(clippy::type_complexity)]
pub fn guard_contacts(
    preset: Res<Preset>,
    mut agents: Query<(&InEnv, &Lidar, &Camera, &mut Action), (With<Agent>, With<ContactGuard>)>,
    episodes: Query<&Episode>,
) {
    let preset = &*preset;
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter(|(in_env, _, _, action)| {
            **action == Action::Forward && episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running)
        })
        .map(|(_, lidar, camera, action)| (lidar, camera, action))
        .collect();
    work.par_iter_mut().for_each_init(Perception::default, |scratch, (lidar, camera, action)| {
        let next = contact_guard(**action, lidar, camera, preset, scratch);
        if **action != next {
            **action = next;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{CorePlugin, Environment};

    /// A wall 0.05 cells beyond the body straight ahead, nothing else within 3 cells; a black
    /// (empty) image.
    fn wall_ahead(preset: &Preset) -> (Lidar, Camera) {
        let rays = preset.lidar.rays as usize;
        let ranges = (0..rays).map(|i| if i == rays / 2 || i + 1 == rays / 2 { 1.05 } else { 6.0 }).collect();
        let (w, h) = (preset.camera.width, preset.camera.height);
        (
            Lidar { ranges, hit_goal: vec![false; rays] },
            Camera { width: w, height: h, pixels: vec![0; (w * h * 3) as usize] },
        )
    }

    #[test]
    fn only_guarded_agents_turn_away_from_a_wall_ahead() {
        let preset = Preset::paper();
        let mut app = App::new();
        app.insert_resource(preset.clone());
        app.add_plugins((CorePlugin, ContactGuardPlugin));
        let episode = Episode { status: EpisodeStatus::Running, max_steps: 10, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, episode)).id();
        let (lidar, camera) = wall_ahead(&preset);
        let agent = |guarded: bool, action: Action, app: &mut App| {
            let mut e = app.world_mut().spawn((Agent, InEnv(env), lidar.clone(), camera.clone(), action));
            if guarded {
                e.insert(ContactGuard);
            }
            e.id()
        };
        let (guarded, free, turning) = (
            agent(true, Action::Forward, &mut app),
            agent(false, Action::Forward, &mut app),
            agent(true, Action::Left, &mut app),
        );
        app.world_mut().run_schedule(SimTick);
        let action = |e| *app.world().get::<Action>(e).unwrap();
        assert_ne!(action(guarded), Action::Forward, "the step into the wall becomes a turn");
        assert_eq!(action(free), Action::Forward, "an unguarded agent is left alone");
        assert_eq!(action(turning), Action::Left, "a turn is never changed");
    }
}
