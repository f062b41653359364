//! Times `Envs` (stepped from outside with the expert's labels) against `EvalRun` ticks with
//! the expert driving, at the same environment count: the cost of stepping from outside, and
//! of copying the observations out (into kept buffers, and into new arrays as Python gets them).
//!
//! `cargo run --release -p cavenav_runs --example envs_timing -- 256 [random]`: with `random`,
//! the environments get random actions and no expert labels (compare `cavenav bench --driver
//! external`). Runs on a worker of rayon's pool, as the CLI does.

use cavenav_runs::suites::resolve_suite;
use cavenav_runs::{EnvOptions, EnvState, Envs, EpisodeChoice, EvalRun, RunSpec};
use std::time::Instant;

fn main() -> cavenav_runs::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new().build().map_err(|e| cavenav_runs::Error::Invalid(e.to_string()))?;
    pool.install(run)
}

fn run() -> cavenav_runs::Result<()> {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(256);
    let random = std::env::args().nth(2).is_some_and(|a| a == "random");
    let ticks = 40;
    let preset = cavenav_core::Preset::paper();
    let suite = resolve_suite("random", &preset)?;
    let spec = RunSpec {
        preset: preset.clone(),
        suite: suite.clone(),
        seed: 0,
        episodes: (0..n as u64).collect(),
        envs: n as u32,
        driver: "expert".into(),
    };
    let mut run = EvalRun::new(spec)?;
    for _ in 0..4 {
        run.tick()?;
    }
    let start = Instant::now();
    for _ in 0..ticks {
        run.tick()?;
    }
    let tick = start.elapsed().as_secs_f64() / ticks as f64;

    let mut envs = Envs::new(
        n as u32,
        "paper",
        EnvOptions { labels: (!random).then_some(cavenav_runs::Teacher::Expert), ..Default::default() },
    )?;
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let suite = envs.suite("random")?;
    let choices: Vec<_> =
        (0..n).map(|i| (i, EpisodeChoice { suite: suite.clone(), seed: 0, episode: i as u64 })).collect();
    envs.reset(&choices)?;
    let mut camera = vec![0u8; n * 64 * 64 * 3];
    let mut lidar = vec![0f32; n * 20];
    let mut labels = |envs: &Envs| {
        let draw = |rng: &mut u64| {
            *rng = rng.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((*rng >> 33) % 3) as i64
        };
        envs.states()
            .iter()
            .map(|s: &EnvState| s.expert_action.map_or_else(|| draw(&mut rng), i64::from))
            .collect::<Vec<_>>()
    };
    // Environments whose episode ended start their next one (next-step autoreset).
    let mut next = n as u64;
    let mut ended = |envs: &Envs| {
        let slots: Vec<usize> = (0..n).filter(|&i| envs.states()[i].outcome.is_some()).collect();
        slots
            .into_iter()
            .map(|i| {
                next += 1;
                (i, EpisodeChoice { suite: suite.clone(), seed: 0, episode: next })
            })
            .collect::<Vec<_>>()
    };
    for _ in 0..4 {
        let resets = ended(&envs);
        envs.step(&labels(&envs), &resets)?;
    }
    let (mut stepping, mut observing, mut fresh) = (0.0, 0.0, 0.0);
    for _ in 0..ticks {
        let actions = labels(&envs);
        let resets = ended(&envs);
        let t = Instant::now();
        envs.step(&actions, &resets)?;
        stepping += t.elapsed().as_secs_f64();
        let t = Instant::now();
        envs.observe(&mut camera, &mut lidar)?;
        observing += t.elapsed().as_secs_f64();
        let t = Instant::now();
        std::hint::black_box(envs.observations());
        fresh += t.elapsed().as_secs_f64();
    }
    let ms = |total: f64| total / ticks as f64 * 1e3;
    println!(
        "N {n}: EvalRun tick {:.2} ms; Envs step {:.2} ms + observe {:.2} ms (into new arrays {:.2} ms)",
        tick * 1e3,
        ms(stepping),
        ms(observing),
        ms(fresh)
    );
    Ok(())
}
