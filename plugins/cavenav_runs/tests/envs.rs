//! Environments stepped from outside: the expert's labels drive the expert's own episodes.

use cavenav_core::Outcome;
use cavenav_runs::{evaluate, EnvOptions, EnvState, Envs, EpisodeChoice, EvalSpec, Silent};

/// Drives environment 0 with the expert's label until the episode ends.
fn drive_with_labels(envs: &mut Envs) -> EnvState {
    for _ in 0..10_000 {
        let state = envs.states()[0];
        if state.outcome.is_some() {
            return state;
        }
        envs.step(&[i64::from(state.expert_action.unwrap())], &[]).unwrap();
    }
    panic!("the episode did not end");
}

#[test]
fn the_experts_labels_replay_cavenav_eval_episode_by_episode() {
    let spec =
        EvalSpec { suites: vec!["test1".into(), "caves".into()], episodes: 3, envs: 2, seed: 11, ..Default::default() };
    let report = evaluate(&spec, &Silent).unwrap();
    let mut envs = Envs::new(1, "paper", EnvOptions::default()).unwrap();
    for suite_report in &report.suites {
        let name = &suite_report.summary.name;
        let suite = envs.suite(name).unwrap();
        for result in &suite_report.results {
            let choice = EpisodeChoice { suite: suite.clone(), seed: 11, episode: result.episode };
            envs.reset(&[(0, choice)]).unwrap();
            let end = drive_with_labels(&mut envs);
            let what = format!("{name} episode {}", result.episode);
            assert_eq!((end.outcome, end.steps), (Some(result.outcome), result.steps), "{what}");
            assert_eq!(end.terminated, result.outcome != Outcome::Timeout, "{what}");
        }
    }
}

#[test]
fn bad_actions_and_steps_after_the_end_are_errors() {
    let mut envs = Envs::new(2, "paper", EnvOptions::default()).unwrap();
    let err = envs.step(&[0, 0], &[]).unwrap_err().to_string();
    assert_eq!(err, "environment 0 has no episode yet: call reset() first");
    let suite = envs.suite("test1").unwrap();
    let choices: Vec<_> =
        (0..2).map(|i| (i, EpisodeChoice { suite: suite.clone(), seed: 0, episode: i as u64 })).collect();
    envs.reset(&choices).unwrap();
    assert_eq!(
        envs.step(&[0, 3], &[]).unwrap_err().to_string(),
        "action 3 is out of range: choose 0 (forward), 1 (left) or 2 (right)"
    );
    assert_eq!(envs.step(&[0], &[]).unwrap_err().to_string(), "expected 2 actions (one per environment), got 1");
    // Forward into the wall until the crash, then one more step is refused.
    let mut state = envs.states()[0];
    while state.outcome.is_none() {
        envs.step(&[0, 1], &[]).unwrap();
        state = envs.states()[0];
    }
    assert_eq!(state.reward, if state.outcome == Some(Outcome::Goal) { 1.0 } else { -1.0 });
    let err = envs.step(&[0, 1], &[]).unwrap_err().to_string();
    assert!(err.starts_with("environment 0: its episode has ended"), "{err}");
    assert!(envs.suite("nowhere").unwrap_err().to_string().starts_with("no suite `nowhere`"));
}

#[test]
fn without_expert_labels_the_states_have_none_and_the_observations_are_the_same() {
    let labelled = EnvOptions::default();
    let unlabelled = EnvOptions { labels: None, ..Default::default() };
    let run = |options: EnvOptions| {
        let mut envs = Envs::new(3, "paper", options).unwrap();
        let suite = envs.suite("random").unwrap();
        let choices: Vec<_> =
            (0..3).map(|i| (i, EpisodeChoice { suite: suite.clone(), seed: 5, episode: i as u64 })).collect();
        envs.reset(&choices).unwrap();
        let mut seen = vec![envs.observations()];
        let mut labels = Vec::new();
        for step in 0..40 {
            let resets: Vec<_> = (0..3)
                .filter(|&i| envs.states()[i].outcome.is_some())
                .map(|i| (i, EpisodeChoice { suite: suite.clone(), seed: 5, episode: 3 + step * 3 + i as u64 }))
                .collect();
            labels.extend(envs.states().iter().map(|s| s.expert_action));
            envs.step(&[0, 1, (step % 3) as i64], &resets).unwrap();
            seen.push(envs.observations());
        }
        (seen, labels)
    };
    let (with, labels) = run(labelled);
    let (without, none) = run(unlabelled);
    assert!(labels.iter().all(|l| matches!(l, Some(0..=2))), "{labels:?}");
    assert!(none.iter().all(Option::is_none));
    assert_eq!(with, without);
    // Images are copied per environment: environment 1's is not environment 0's.
    let frame = 64 * 64 * 3;
    assert_ne!(with[5].0[..frame], with[5].0[frame..2 * frame]);
}
