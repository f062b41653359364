//! Same seeds and settings give the same per-episode results, whatever the number of
//! environments side by side and the number of threads.

use cavenav_runs::prelude::*;

fn run(suite: &str, driver: &str, episodes: u64, envs: u32) -> Vec<EpisodeEnded> {
    let preset = Preset::paper();
    let suite = resolve_suite(suite, &preset).unwrap();
    EvalRun::new(RunSpec { preset, suite, seed: 7, episodes: (0..episodes).collect(), envs, driver: driver.into() })
        .unwrap()
        .run(|_| {})
        .unwrap()
        .into_iter()
        // Which environment entity ran an episode is bookkeeping, not a result.
        .map(|r| EpisodeEnded { env: None, ..r })
        .collect()
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(f)
}

#[test]
fn results_do_not_depend_on_envs_or_threads() {
    for (suite, driver) in [("random", "expert"), ("caves", "oracle")] {
        let one = in_pool(1, || run(suite, driver, 6, 1));
        let many = in_pool(2, || run(suite, driver, 6, 4));
        let again = in_pool(2, || run(suite, driver, 6, 4));
        assert_eq!(one.len(), 6);
        assert_eq!(one, many, "{suite}: 1 env / 1 thread vs 4 envs / 2 threads");
        assert_eq!(many, again, "{suite}: two identical runs differ");
        let indices: Vec<u64> = one.iter().map(|r| r.episode).collect();
        assert_eq!(indices, (0..6).collect::<Vec<_>>(), "results come sorted by episode");
    }
}

#[test]
fn different_seeds_give_different_episodes() {
    let preset = Preset::paper();
    let suite = resolve_suite("random", &preset).unwrap();
    let a = suite.episode_seed(1, 0);
    assert_ne!(a, suite.episode_seed(2, 0));
    assert_ne!(a, suite.episode_seed(1, 1));
    let other = resolve_suite("caves", &preset).unwrap();
    assert_ne!(a, other.episode_seed(1, 0), "suites get their own seed streams");
}
