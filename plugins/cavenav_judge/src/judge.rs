//! Judging a tick: goal reached, crash, timeout.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Contacts, Episode, EpisodeEnded, EpisodeStatus, InEnv, Outcome, Preset, SimTick, TickSystems,
};

/// Every episode that ended since the runner last drained it, in the order they ended.
#[derive(Resource, Default, Debug)]
pub struct EpisodeLog {
    /// Ended episodes, oldest first.
    pub ended: Vec<EpisodeEnded>,
}

/// Ends episodes: success on a goal contact (it wins over a wall touched in the same tick), a
/// crash on a wall contact, a timeout at the step limit.
///
/// Systems, in [`SimTick`]:
/// - `judge_episodes` in [`TickSystems::Judge`]: counts the step, the distance and the recent
///   actions of every running episode, and ends it with an [`EpisodeEnded`] message (also
///   appended to [`EpisodeLog`]) when it is over.
pub struct JudgePlugin;

impl Plugin for JudgePlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<EpisodeLog>();
        app.add_systems(SimTick, judge_episodes.in_set(TickSystems::Judge));
    }
}

/// True when the last `window` actions alternate left and right (the paper's stuck pattern).
pub fn is_oscillating(recent: &[Action], window: usize) -> bool {
    if window < 2 || recent.len() < window {
        return false;
    }
    let tail = &recent[recent.len() - window..];
    tail.iter().all(|a| *a != Action::Forward) && tail.windows(2).all(|w| w[0] != w[1])
}

/// See [`JudgePlugin`].
pub fn judge_episodes(
    preset: Res<Preset>,
    agents: Query<(&InEnv, &Contacts, &Action), With<Agent>>,
    mut episodes: Query<&mut Episode>,
    mut ended: MessageWriter<EpisodeEnded>,
    mut log: ResMut<EpisodeLog>,
) {
    let window = preset.episode.oscillation_window as usize;
    let forward_step = preset.agent.forward_step;
    for (in_env, contacts, action) in &agents {
        let Ok(mut episode) = episodes.get_mut(in_env.0) else { continue };
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        episode.steps += 1;
        if *action == Action::Forward {
            episode.distance += forward_step;
        }
        if episode.recent_actions.len() >= window {
            episode.recent_actions.remove(0);
        }
        episode.recent_actions.push(*action);
        let outcome = if contacts.goal {
            Outcome::Goal
        } else if contacts.wall {
            Outcome::Crash
        } else if episode.steps >= episode.max_steps {
            Outcome::Timeout
        } else {
            continue;
        };
        episode.status = EpisodeStatus::Ended;
        let message = EpisodeEnded {
            env: Some(in_env.0),
            episode: episode.index,
            seed: episode.seed,
            outcome,
            steps: episode.steps,
            distance: episode.distance,
            oscillating: is_oscillating(&episode.recent_actions, window),
        };
        log.ended.push(message.clone());
        ended.write(message);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Action::*;

    #[test]
    fn oscillation_needs_a_full_alternating_window() {
        assert!(is_oscillating(&[Forward, Left, Right, Left, Right], 4));
        assert!(!is_oscillating(&[Left, Right, Left], 4));
        assert!(!is_oscillating(&[Left, Right, Right, Left], 4));
        assert!(!is_oscillating(&[Left, Forward, Left, Right], 4));
    }
}
