//! Exploration noise for demonstrations: the expert drives, but now and then a short burst of
//! random actions pushes the agent off its path, and the expert's label shows how to recover
//! (DART, Laskey et al. 2017). A scripted expert never makes mistakes of its own, so without
//! this its demonstrations never show the states a learner drifts into.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{derive_seed, Action, Agent, Episode, EpisodeStatus, InEnv, SeedStream, SimTick, TickSystems};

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

/// Adds [`DemoNoise`] (this plugin's value) and [`perturb_actions`] in [`NoiseSystems`]
/// (inside [`TickSystems::Perturb`]), after every driver and before the recorder: the recorded
/// `action` is the one applied. Pair it with [`crate::ExpertLabelsPlugin`] so the data say
/// what the expert would have done.
pub struct DemoNoisePlugin(pub DemoNoise);

/// The system set of [`DemoNoisePlugin`], inside [`TickSystems::Perturb`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct NoiseSystems;

impl Plugin for DemoNoisePlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.0);
        app.configure_sets(SimTick, NoiseSystems.in_set(TickSystems::Perturb));
        app.add_systems(SimTick, perturb_actions.in_set(NoiseSystems));
    }
}

/// Replaces the action of every agent in a running episode whose tick is in a noise burst.
pub fn perturb_actions(
    noise: Res<DemoNoise>,
    mut agents: Query<(&InEnv, &mut Action), With<Agent>>,
    episodes: Query<&Episode>,
) {
    for (in_env, mut action) in &mut agents {
        let Ok(episode) = episodes.get(in_env.0) else { continue };
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        if let Some(random) = noise.action(episode.seed, episode.steps)
            && *action != random
        {
            *action = random;
        }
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
    fn zero_rate_is_no_noise() {
        let noise = DemoNoise { rate: 0.0, window: 10 };
        assert!((0..10_000).all(|t| noise.action(1, t).is_none()));
    }
}
