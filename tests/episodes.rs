//! A headless App driven tick by tick: episodes start, sense, move, end and restart.

use bevy_ecs::prelude::*;
use cavenav_runs::prelude::*;

use cavenav_world::{MapSource, Suite};
use glam::{UVec2, Vec2};

/// A 20 x 9 room with the start at the left, heading right, and the goal 10 cells ahead.
fn corridor() -> CaveMap {
    let mut map = CaveMap::filled(20, 9, Cell::Free);
    for x in 0..20 {
        map.set(x, 0, Cell::Wall);
        map.set(x, 8, Cell::Wall);
    }
    for y in 0..9 {
        map.set(0, y, Cell::Wall);
        map.set(19, y, Cell::Wall);
    }
    map.set_goal(UVec2::new(14, 4));
    map.start = Vec2::new(3.5, 4.5);
    map.start_heading_deg = 0.0;
    map
}

fn spec(driver: &str, episodes: u64) -> RunSpec {
    RunSpec {
        preset: Preset::paper(),
        suite: Suite { name: "corridor".into(), seed_name: None, source: MapSource::Fixed(corridor()), max_steps: 500 },
        seed: 0,
        episodes: (0..episodes).collect(),
        envs: 1,
        driver: driver.into(),
    }
}

fn agent(run: &mut EvalRun) -> (Pose, Lidar, Camera) {
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<(&Pose, &Lidar, &Camera), With<Agent>>();
    let (p, l, c) = q.single(world).unwrap();
    (*p, l.clone(), c.clone())
}

#[test]
fn an_episode_senses_moves_and_reaches_the_goal() {
    let mut run = EvalRun::new(spec("oracle", 1)).unwrap();
    // The oracle reads no sensor: this test does, and says so (else nothing is sensed).
    run.app_mut().world_mut().resource_mut::<cavenav_sensors::SensorConsumers>().every_agent =
        cavenav_sensors::SensorReadback::BOTH;
    // Before the first tick the agent stands at the map's start.
    let (pose, ..) = agent(&mut run);
    assert_eq!(pose.position, Vec2::new(3.5, 4.5));

    // Tick 1: the sensors read the start pose; the goal is straight ahead, so the camera's
    // centre column is red and the oracle drives forward by one step.
    run.tick().unwrap();
    let (pose, lidar, camera) = agent(&mut run);
    assert_eq!(lidar.ranges.len(), 20);
    let [r, g, b] = camera.pixel(32, 32);
    assert!(r > 0 && g == 0 && b == 0, "goal ahead must be red, got {:?}", [r, g, b]);
    assert!((pose.position.x - 3.6).abs() < 1e-5, "moved forward 0.1 cell: {pose:?}");

    // The goal's near face is at x = 14, the body touches it when its centre reaches x = 13:
    // 9.5 cells from the start, 95 forward steps.
    while !run.is_done() {
        run.tick().unwrap();
    }
    let results = run.into_results();
    assert_eq!(results[0].outcome, Outcome::Goal);
    assert!((94..=96).contains(&results[0].steps), "steps: {}", results[0].steps);
}

#[test]
fn driving_into_a_wall_is_a_crash_and_the_next_episode_starts() {
    let mut map = corridor();
    map.clear_goal();
    map.set_goal(UVec2::new(17, 6)); // far from the straight path up
    map.start_heading_deg = -90.0; // facing the top wall, 3.5 cells away
    let mut spec = spec("expert", 2);
    spec.suite.source = MapSource::Fixed(map);
    let mut run = EvalRun::new(spec).unwrap();
    // Force "forward" every tick by replacing the driver's choice after Decide.
    run.app_mut().add_systems(
        SimTick,
        (|mut q: Query<&mut Action>| q.iter_mut().for_each(|mut a| *a = Action::Forward))
            .after(TickSystems::Decide)
            .before(TickSystems::Physics),
    );
    let mut ticks = 0;
    while run.finished() == 0 {
        run.tick().unwrap();
        ticks += 1;
        assert!(ticks < 100, "no crash after 100 ticks");
    }
    // The wall's face is at y = 1; the body (radius 1) touches it once its centre is within
    // one cell: from y = 4.5 that is 25 steps.
    assert!((24..=26).contains(&ticks), "crashed after {ticks} ticks");
    // The next episode has started at the start pose again.
    let (pose, ..) = agent(&mut run);
    assert_eq!(pose.position, Vec2::new(3.5, 4.5));
    assert_eq!(run.into_results()[0].outcome, Outcome::Crash);
}

#[test]
fn an_unknown_driver_and_an_episode_that_cannot_start_are_errors() {
    let err = EvalRun::new(spec("nobody", 1)).err().expect("an unknown driver is refused").to_string();
    assert!(err.contains("nobody") && err.contains("expert") && err.contains("oracle"), "{err}");
    // A winding map too small for the generator: the first episode cannot start, and the run says
    // which and why instead of waiting for it.
    let mut preset = Preset::paper();
    preset.world.width = 16;
    preset.world.height = 16;
    let suite = resolve_suite("random", &preset).unwrap();
    let spec = RunSpec { preset, suite, seed: 0, episodes: vec![0, 1], envs: 2, driver: "expert".into() };
    let err = match EvalRun::new(spec) {
        Ok(run) => run.run(|_| {}).unwrap_err(),
        Err(e) => e,
    };
    let err = err.to_string();
    assert!(err.contains("suite `random`") && err.contains("cannot start"), "{err}");
}

#[test]
fn a_map_file_gives_the_same_episodes_wherever_it_is() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("maps")).unwrap();
    let text = cavenav_world::to_text(&corridor_without_goal());
    let (a, b) = (dir.path().join("maps/a.txt"), dir.path().join("copy-of-a.txt"));
    std::fs::write(&a, &text).unwrap();
    std::fs::write(&b, &text).unwrap();
    let spelled = format!("{}/maps/../maps/a.txt", dir.path().display());
    let run = |path: &str| {
        let spec = EvalSpec { suites: vec![path.into()], episodes: 4, envs: 2, ..EvalSpec::default() };
        evaluate(&spec, &Silent).unwrap()
    };
    let reports: Vec<EvalReport> =
        [a.display().to_string(), spelled, b.display().to_string()].iter().map(|p| run(p)).collect();
    let results = |r: &EvalReport| serde_json::to_string(&r.suites[0].results).unwrap();
    assert_eq!(results(&reports[0]), results(&reports[1]), "the same file, spelled two ways");
    assert_eq!(results(&reports[0]), results(&reports[2]), "a copy elsewhere");
    assert_eq!(reports[0].to_json(), reports[1].to_json(), "the report names the file and its hash only");
    let name = &reports[0].suites[0].summary.name;
    assert!(name.starts_with("a.txt#") && name.len() == "a.txt#".len() + 16, "{name}");
}

/// The corridor of these tests without its goal (each episode draws one).
fn corridor_without_goal() -> CaveMap {
    let mut map = corridor();
    let goal = map.goal().unwrap();
    map.set(goal.x, goal.y, Cell::Free);
    map
}

#[test]
fn maps_that_no_episode_can_use_are_refused_before_any_episode() {
    let dir = tempfile::tempdir().unwrap();
    let refuse = |name: &str, map: &CaveMap, needle: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, cavenav_world::to_text(map)).unwrap();
        let spec = EvalSpec { suites: vec![path.display().to_string()], episodes: 1, ..EvalSpec::default() };
        let err = evaluate(&spec, &Silent).unwrap_err().to_string();
        assert!(err.contains(name) && err.to_lowercase().contains(needle), "{name}: {err}");
    };
    // The body's disk (radius 1) around a start half a cell from the left wall.
    let mut touching = corridor();
    touching.start = Vec2::new(1.5, 4.5);
    refuse("touching.txt", &touching, "wall");
    // The goal behind a wall across the whole room.
    let mut sealed = corridor();
    for y in 1..8 {
        sealed.set(10, y, Cell::Wall);
    }
    refuse("sealed.txt", &sealed, "reach");
}
