//! Exploration noise for demonstrations: the expert drives, but now and then a short burst of
//! random actions pushes the agent off its path, and the expert's label shows how to recover
//! (DART, Laskey et al. 2017). A scripted expert never makes mistakes of its own, so without
//! this its demonstrations never show the states a learner drifts into. A burst never drives
//! the agent onto a wall: a random forward step that the expert's contact guard refuses is not
//! applied (a crash would end the demonstration, and the learner would never see it recover).

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    derive_seed, Action, Agent, Camera, Episode, EpisodeStatus, InEnv, Lidar, Preset, SeedStream, SimTick,
    TickSystems,
};

use crate::{forward_is_clear, Perception};

/// How often and how long the applied action is replaced by a random one.
///
/// Time is cut into windows of `window` ticks per episode. Each window is perturbed with
/// probability `rate`; a perturbed window starts with a burst of 1 to `window` ticks (uniform) of
/// one random action (forward, left or right, uniform). So about `rate / 2` of the ticks are
/// random. Everything is drawn from the episode's seed and the window's index: the same episode
/// gets the same noise whatever runs beside it.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct DemoNoise {
    /// Share of windows that start with a burst, in [0, 1].
    pub rate: f32,
    /// Window length in ticks (at least 1).
    pub window: u32,
}

impl DemoNoise {
    /// The random action that replaces the driver's at `step` of the episode with `seed`, if
    /// that tick is in a burst.
    pub fn action(&self, seed: u64, step: u32) -> Option<Action> {
        let window = self.window.max(1);
        let draw = derive_seed(seed, SeedStream::Driver, u64::from(step / window));
        let unit = (draw >> 40) as f32 / (1u64 << 24) as f32;
        if unit >= self.rate {
            return None;
        }
        let burst = 1 + ((draw >> 8) & 0xffff) as u32 % window;
        (step % window < burst).then(|| Action::ALL[(draw & 0xff) as usize % Action::ALL.len()])
    }
}

/// Adds [`DemoNoise`] (this plugin's value) and [`perturb_actions`] in
/// [`TickSystems::Perturb`], after every driver and before the recorder: the recorded `action`
/// is the one applied. Pair it with [`crate::ExpertLabelsPlugin`] so the data say what the
/// expert would have done.
pub struct DemoNoisePlugin(pub DemoNoise);

impl Plugin for DemoNoisePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.0);
        app.add_systems(SimTick, perturb_actions.in_set(TickSystems::Perturb));
    }
}

/// Replaces the action of every agent in a running episode whose tick is in a noise burst,
/// unless the random action is a forward step onto a wall.
pub fn perturb_actions(
    noise: Res<DemoNoise>,
    preset: Res<Preset>,
    mut agents: Query<(&InEnv, &Lidar, &Camera, &mut Action), With<Agent>>,
    episodes: Query<&Episode>,
    mut scratch: Local<Perception>,
) {
    for (in_env, lidar, camera, mut action) in &mut agents {
        let Ok(episode) = episodes.get(in_env.0) else { continue };
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        let Some(random) = noise.action(episode.seed, episode.steps) else { continue };
        if *action == random
            || (random == Action::Forward && !forward_is_clear(lidar, camera, &preset, &mut scratch))
        {
            continue;
        }
        *action = random;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bursts_cover_about_half_the_rate_and_repeat_exactly() {
        let noise = DemoNoise { rate: 0.2, window: 10 };
        let ticks = 200_000;
        let noisy: Vec<Option<Action>> = (0..ticks).map(|t| noise.action(42, t)).collect();
        let share = noisy.iter().filter(|a| a.is_some()).count() as f64 / f64::from(ticks);
        assert!((share - 0.11).abs() < 0.01, "share {share}");
        assert_eq!(noisy, (0..ticks).map(|t| noise.action(42, t)).collect::<Vec<_>>());
        assert_ne!(noisy, (0..ticks).map(|t| noise.action(43, t)).collect::<Vec<_>>());
        // A burst is one action, at the start of its window.
        for w in noisy.chunks(10) {
            let burst: Vec<_> = w.iter().take_while(|a| a.is_some()).collect();
            assert!(w[burst.len()..].iter().all(Option::is_none));
            assert!(burst.windows(2).all(|p| p[0] == p[1]));
        }
        for a in Action::ALL {
            assert!(noisy.contains(&Some(a)), "{a:?} never drawn");
        }
    }

    #[test]
    fn a_burst_never_steps_onto_a_wall() {
        let preset = Preset::paper();
        let noise = DemoNoise { rate: 1.0, window: 1 };
        // An episode whose first tick is a forward burst.
        let seed = (0..).find(|&s| noise.action(s, 0) == Some(Action::Forward)).unwrap();
        let mut app = App::new();
        app.add_plugins((cavenav_core::CorePlugin, DemoNoisePlugin(noise)));
        let episode = Episode { status: EpisodeStatus::Running, seed, max_steps: 10, ..Default::default() };
        let env = app.world_mut().spawn((cavenav_core::Environment { slot: 0 }, episode)).id();
        let (w, h) = (preset.camera.width, preset.camera.height);
        let rays = preset.lidar.rays as usize;
        let agent = |wall_ahead: f32| {
            let ranges = (0..rays).map(|i| if i == rays / 2 || i + 1 == rays / 2 { wall_ahead } else { 12.4 });
            let lidar = Lidar { ranges: ranges.collect(), hit_goal: vec![false; rays] };
            let camera = Camera { width: w, height: h, pixels: vec![0; (w * h * 3) as usize] };
            (Agent, InEnv(env), Action::Left, lidar, camera)
        };
        let (open, blocked) = (app.world_mut().spawn(agent(12.4)).id(), app.world_mut().spawn(agent(1.05)).id());
        app.world_mut().run_schedule(SimTick);
        assert_eq!(app.world().get::<Action>(open), Some(&Action::Forward));
        // The wall 1.05 ahead would be touched by the step: the driver's turn stands.
        assert_eq!(app.world().get::<Action>(blocked), Some(&Action::Left));
    }

    #[test]
    fn zero_rate_is_no_noise() {
        let noise = DemoNoise { rate: 0.0, window: 10 };
        assert!((0..10_000).all(|t| noise.action(1, t).is_none()));
    }
}
