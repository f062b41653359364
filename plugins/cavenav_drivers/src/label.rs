//! The expert as a labeller: its action on every state, whoever drives (DAgger).

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, Episode, EpisodeStatus, ExpertLabel, InEnv, Lidar, Preset, SimTick, TickSystems,
};
use rayon::prelude::*;

use crate::{expert_action, Perception};

/// Gives every agent an [`ExpertLabel`] and keeps it up to date: each tick, the action the
/// scripted expert would take in the agent's state, whoever drives it. With a recorder whose
/// dataset has expert labels, this turns a policy's rollouts into DAgger data.
///
/// Systems, in [`SimTick`], in [`LabelSystems`] (inside [`TickSystems::Label`]):
/// - [`label_expert`]: after the sensors, before any driver, so the expert reads this tick's
///   LiDAR and camera and the action applied last tick, exactly as it does when it drives.
///
/// An observer inserts `ExpertLabel` on every entity that gets an [`Agent`].
pub struct ExpertLabelsPlugin;

/// The system set of [`ExpertLabelsPlugin`], inside [`TickSystems::Label`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LabelSystems;

impl Plugin for ExpertLabelsPlugin {
    fn build(&self, app: &mut App) {
        app.add_observer(|add: On<Add<Agent>>, mut commands: Commands| {
            commands.entity(add.entity).insert(ExpertLabel::default());
        });
        app.configure_sets(SimTick, LabelSystems.in_set(TickSystems::Label));
        app.add_systems(SimTick, label_expert.in_set(LabelSystems));
    }
}

/// Writes the expert's action into the [`ExpertLabel`] of every agent in a running episode.
#[allow(clippy::type_complexity)]
pub fn label_expert(
    preset: Res<Preset>,
    mut agents: Query<(&InEnv, &Lidar, &Camera, &Action, &mut ExpertLabel), With<Agent>>,
    episodes: Query<&Episode>,
) {
    let preset = &*preset;
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter(|(in_env, ..)| episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running))
        .map(|(_, lidar, camera, action, label)| (lidar, camera, *action, label))
        .collect();
    work.par_iter_mut().for_each_init(Perception::default, |scratch, (lidar, camera, previous, label)| {
        let next = ExpertLabel(expert_action(lidar, camera, preset, *previous, scratch));
        if **label != next {
            **label = next;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{CorePlugin, Environment};

    /// A scan with a wall close on the left and open space elsewhere, so that the expert's
    /// choice is not always the same, and a grey camera image.
    fn sensors(preset: &Preset, left_wall: f32) -> (Lidar, Camera) {
        let rays = preset.lidar.rays as usize;
        let ranges = (0..rays).map(|i| if i < rays / 3 { left_wall } else { preset.lidar.max_range }).collect();
        let (w, h) = (preset.camera.width, preset.camera.height);
        let camera = Camera { width: w, height: h, pixels: vec![90; (w * h * 3) as usize] };
        (Lidar { ranges, hit_goal: vec![false; rays] }, camera)
    }

    #[test]
    fn labels_are_the_experts_action_and_leave_the_driver_alone() {
        let preset = Preset::paper();
        let mut app = App::new();
        app.add_plugins((CorePlugin, ExpertLabelsPlugin));
        let episode = Episode { status: EpisodeStatus::Running, max_steps: 10, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, episode)).id();
        let cases = [(0.6, Action::Forward), (0.6, Action::Right), (3.0, Action::Left), (12.0, Action::Right)];
        let agents: Vec<Entity> = cases
            .iter()
            .map(|&(wall, previous)| {
                let (lidar, camera) = sensors(&preset, wall);
                app.world_mut().spawn((Agent, InEnv(env), previous, lidar, camera)).id()
            })
            .collect();
        app.world_mut().run_schedule(SimTick);
        let mut scratch = Perception::default();
        for (&agent, &(wall, previous)) in agents.iter().zip(&cases) {
            let world = app.world();
            let (lidar, camera) = sensors(&preset, wall);
            let expected = expert_action(&lidar, &camera, &preset, previous, &mut scratch);
            assert_eq!(world.get::<ExpertLabel>(agent), Some(&ExpertLabel(expected)), "wall {wall}");
            assert_eq!(world.get::<Action>(agent), Some(&previous), "the applied action is not touched");
        }
    }

    #[test]
    fn idle_episodes_keep_their_label() {
        let preset = Preset::paper();
        let mut app = App::new();
        app.add_plugins((CorePlugin, ExpertLabelsPlugin));
        let episode = Episode { status: EpisodeStatus::Ended, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, episode)).id();
        let (lidar, camera) = sensors(&preset, 0.6);
        let agent = app.world_mut().spawn((Agent, InEnv(env), Action::Forward, lidar, camera)).id();
        app.world_mut().get_mut::<ExpertLabel>(agent).unwrap().0 = Action::Left;
        app.world_mut().run_schedule(SimTick);
        assert_eq!(app.world().get::<ExpertLabel>(agent), Some(&ExpertLabel(Action::Left)));
    }
}
