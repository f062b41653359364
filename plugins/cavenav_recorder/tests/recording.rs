//! The recorder in a headless App: core + episodes + judge + recorder, with small test systems
//! standing in for the sensors, the driver and the physics.
//!
//! Every value is a function of the episode seed and the tick, so each frame read back can be
//! checked against what the App saw, and episodes end (crash) at seed-dependent lengths, so
//! with several environments they end out of plan order.

use std::fs;
use std::path::{Path, PathBuf};

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, CaveMap, Cell, Contacts, CorePlugin, DriverAppExt, Episode, EpisodeStatus, ExpertLabel,
    InEnv, Lidar, ObservationFeatures, Outcome, Preset, SensorReadback, SimTick, TickSystems,
};
use cavenav_judge::{EpisodeLog, JudgePlugin};
use cavenav_recorder::{Dataset, DatasetInfo, DatasetWriter, Recorder, RecorderPlugin, RecorderSummary, Recording};
use cavenav_world::{spawn_environments, start_next_episodes, EpisodePlan, EpisodesPlugin, MapSource, Suite};
use glam::{UVec2, Vec2};

const RAYS: usize = 5;
const WIDTH: usize = 8;
const HEIGHT: usize = 6;

/// The paper's preset with a small camera and LiDAR, so chunks stay tiny.
fn preset() -> Preset {
    let mut preset = Preset::paper();
    preset.name = "small".into();
    preset.camera.width = WIDTH as u32;
    preset.camera.height = HEIGHT as u32;
    preset.camera.background_rows = 3;
    preset.lidar.rays = RAYS as u32;
    preset
}

fn info(expert_labels: bool) -> DatasetInfo {
    let preset = preset();
    let info = DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset));
    if expert_labels {
        info.with_expert_labels()
    } else {
        info
    }
}

/// Frames of the episode with this seed: the tick of its crash, plus one.
fn episode_length(seed: u64) -> u32 {
    3 + (seed % 13) as u32
}

/// The LiDAR reading at tick `t` of the episode with `seed` (exact in f32).
fn lidar_at(seed: u64, t: u32) -> Vec<f32> {
    (0..RAYS).map(|i| (seed % 1000) as f32 + t as f32 * 0.25 + i as f32).collect()
}

/// The camera image at tick `t` of the episode with `seed`.
fn camera_at(seed: u64, t: u32) -> Vec<u8> {
    (0..WIDTH * HEIGHT * 3).map(|i| (seed as u8).wrapping_mul(7).wrapping_add(t as u8).wrapping_add(i as u8)).collect()
}

/// Marks the agents the test driver drives (registered under the expert's name).
#[derive(Component, Default)]
struct FakeDriven;

/// What the test driver does seeing this LiDAR reading.
fn decide(lidar: &[f32]) -> Action {
    Action::ALL[(lidar[0] * 4.0) as usize % 3]
}

/// Sense: write the readings of the running episode.
fn fake_sensors(episodes: Query<&Episode>, mut agents: Query<(&InEnv, &mut Lidar, &mut Camera)>) {
    for (in_env, mut lidar, mut camera) in &mut agents {
        let Ok(episode) = episodes.get(in_env.0) else { continue };
        lidar.ranges = lidar_at(episode.seed, episode.steps);
        *camera = Camera { width: WIDTH as u32, height: HEIGHT as u32, pixels: camera_at(episode.seed, episode.steps) };
    }
}

/// Decide: act on the LiDAR just sensed; label with the next action when an expert labels.
fn fake_driver(mut agents: Query<(&Lidar, &mut Action, Option<&mut ExpertLabel>)>) {
    for (lidar, mut action, expert) in &mut agents {
        if lidar.ranges.is_empty() {
            continue;
        }
        *action = decide(&lidar.ranges);
        if let Some(mut expert) = expert {
            expert.0 = Action::ALL[(action.label() as usize + 1) % 3];
        }
    }
}

/// Physics: crash on the episode's last tick.
fn fake_crash(episodes: Query<&Episode>, mut agents: Query<(&InEnv, &mut Contacts)>) {
    for (in_env, mut contacts) in &mut agents {
        let Ok(episode) = episodes.get(in_env.0) else { continue };
        if episode.status == EpisodeStatus::Running && episode.steps + 1 >= episode_length(episode.seed) {
            contacts.wall = true;
        }
    }
}

fn room() -> CaveMap {
    let mut map = CaveMap::filled(16, 16, Cell::Free);
    map.set_goal(UVec2::new(12, 12));
    map.start = Vec2::new(3.5, 3.5);
    map
}

/// How a test run is set up.
struct Run {
    envs: u32,
    episodes: u64,
    master_seed: u64,
    all_agents: bool,
    expert_labels: bool,
}

impl Default for Run {
    fn default() -> Self {
        Self { envs: 1, episodes: 6, master_seed: 7, all_agents: true, expert_labels: false }
    }
}

/// An App recording into `dir`; environments spawned and their first episodes started.
fn test_app(run: &Run, writer: DatasetWriter) -> App {
    let mut app = App::new();
    app.insert_resource(preset());
    let plugin = RecorderPlugin::new(writer).unwrap();
    let plugin = if run.all_agents { plugin.recording_all_agents() } else { plugin };
    app.add_plugins((CorePlugin, EpisodesPlugin, JudgePlugin, plugin));
    app.add_systems(SimTick, fake_sensors.in_set(TickSystems::Sense));
    app.add_systems(SimTick, fake_driver.in_set(TickSystems::Decide));
    app.add_driver::<FakeDriven>("expert", SensorReadback::BOTH);
    app.add_systems(SimTick, fake_crash.in_set(TickSystems::Physics));
    app.finish();
    app.cleanup();
    let suite = Suite { name: "room".into(), seed_name: None, source: MapSource::Fixed(room()), max_steps: 100 };
    app.insert_resource(EpisodePlan::new(suite, run.master_seed, (0..run.episodes).collect()));
    spawn_environments(app.world_mut(), run.envs, "expert").unwrap();
    app.world_mut().run_system_cached(start_next_episodes).unwrap();
    app
}

/// Ticks until the plan is done; returns the plan indices in the order episodes ended.
fn run_to_end(app: &mut App, episodes: u64) -> Vec<u64> {
    let mut ended = Vec::new();
    for _ in 0..10_000 {
        app.world_mut().run_schedule(SimTick);
        ended.extend(app.world_mut().resource_mut::<EpisodeLog>().ended.drain(..).map(|e| e.episode));
        if ended.len() as u64 >= episodes {
            return ended;
        }
    }
    panic!("the plan did not finish: {ended:?}");
}

fn finish(app: &mut App) -> RecorderSummary {
    app.world_mut().resource_mut::<Recorder>().finish().unwrap()
}

/// Records `run` into `dir` and returns the order episodes ended in and the summary.
fn record(dir: &Path, run: &Run) -> (Vec<u64>, RecorderSummary) {
    let writer = DatasetWriter::create_or_append(dir, &info(run.expert_labels)).unwrap();
    let mut app = test_app(run, writer);
    if run.expert_labels {
        let agents: Vec<Entity> = app.world_mut().query_filtered::<Entity, With<Agent>>().iter(app.world()).collect();
        for agent in agents {
            app.world_mut().entity_mut(agent).insert(ExpertLabel(Action::Forward));
        }
    }
    let order = run_to_end(&mut app, run.episodes);
    (order, finish(&mut app))
}

/// Every file of the dataset, by relative path, sorted.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["meta", "data"] {
        let mut entries: Vec<_> = fs::read_dir(dir.join(sub)).unwrap().map(|e| e.unwrap().path()).collect();
        entries.sort();
        for path in entries {
            out.push((path.strip_prefix(dir).unwrap().to_path_buf(), fs::read(&path).unwrap()));
        }
    }
    out
}

#[test]
fn recorded_frames_are_what_the_driver_saw_and_did() {
    let dir = tempfile::tempdir().unwrap();
    let run = Run { envs: 2, ..Run::default() };
    let (_, summary) = record(dir.path(), &run);
    assert_eq!(summary.episodes_written, 6);
    assert_eq!((summary.episodes_dropped, summary.episodes_pending, summary.episodes_in_flight), (0, 0, 0));

    let dataset = Dataset::open(dir.path()).unwrap();
    assert_eq!(dataset.info(), &info(false));
    assert_eq!(dataset.info().fps, 20.0);
    assert_eq!(dataset.len(), 6);
    for (i, record) in dataset.episodes().iter().enumerate() {
        // Written in plan order, each with its own seed and length.
        assert_eq!((record.episode_index, record.plan_index), (i as u64, i as u64));
        assert_eq!(record.length, u64::from(episode_length(record.seed)), "episode {i}");
        assert_eq!((record.outcome, record.driver.as_str()), (Outcome::Crash, "expert"));
        assert_eq!(record.suite.as_deref(), Some("room"));

        let frames = dataset.load_episode(i).unwrap();
        assert_eq!(frames.len() as u64, record.length);
        for t in 0..frames.len() {
            let tick = t as u32;
            assert_eq!(frames.frame_index()[t], i64::from(tick));
            assert_eq!(frames.f32_frame("lidar", t).unwrap(), lidar_at(record.seed, tick));
            assert_eq!(frames.u8_frame("camera", t).unwrap(), camera_at(record.seed, tick));
            // The label is the action decided from this very frame's observation.
            assert_eq!(frames.actions()[t], decide(&lidar_at(record.seed, tick)), "episode {i} tick {t}");
        }
        assert!(frames.expert_actions().is_none());
    }
    let labels: Vec<Action> = dataset.samples().unwrap().map(|s| s.unwrap().target()).collect();
    assert_eq!(labels.len() as u64, dataset.total_frames());
}

#[test]
fn the_same_seeds_give_the_same_bytes_whatever_the_number_of_envs() {
    let one = tempfile::tempdir().unwrap();
    let again = tempfile::tempdir().unwrap();
    let three = tempfile::tempdir().unwrap();
    let (order_one, _) = record(one.path(), &Run { envs: 1, episodes: 9, ..Run::default() });
    record(again.path(), &Run { envs: 1, episodes: 9, ..Run::default() });
    let (order_three, _) = record(three.path(), &Run { envs: 3, episodes: 9, ..Run::default() });
    assert_eq!(order_one, (0..9).collect::<Vec<_>>());
    assert_ne!(order_three, order_one, "with 3 envs episodes end out of plan order (the test needs it)");

    let reference = files(one.path());
    assert_eq!(reference.len(), 2 + 9, "info, index and nine chunks");
    assert!(files(again.path()) == reference, "two identical runs differ");
    for ((path, bytes), (other_path, other_bytes)) in reference.iter().zip(files(three.path())) {
        assert_eq!(path, &other_path);
        assert!(bytes == &other_bytes, "{} differs between 1 and 3 envs", path.display());
    }
}

#[test]
fn a_second_run_appends_to_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    record(dir.path(), &Run { episodes: 3, ..Run::default() });
    let (_, summary) = record(dir.path(), &Run { envs: 2, episodes: 2, master_seed: 99, ..Run::default() });
    assert_eq!(summary.episodes_written, 2);

    let dataset = Dataset::open(dir.path()).unwrap();
    let indices: Vec<(u64, u64)> = dataset.episodes().iter().map(|r| (r.episode_index, r.plan_index)).collect();
    assert_eq!(indices, [(0, 0), (1, 1), (2, 2), (3, 0), (4, 1)]);
    assert_ne!(dataset.episodes()[3].seed, dataset.episodes()[0].seed, "the second run has its own seeds");
    for i in 0..dataset.len() {
        dataset.load_episode(i).unwrap();
    }
}

#[test]
fn expert_labels_are_recorded_beside_the_applied_action() {
    let dir = tempfile::tempdir().unwrap();
    let (_, summary) = record(dir.path(), &Run { envs: 2, episodes: 3, expert_labels: true, ..Run::default() });
    assert_eq!(summary.episodes_written, 3);
    let dataset = Dataset::open(dir.path()).unwrap();
    assert!(dataset.info().has_expert_labels());
    for i in 0..dataset.len() {
        let frames = dataset.load_episode(i).unwrap();
        let expert = frames.expert_actions().unwrap();
        for (t, action) in frames.actions().iter().enumerate() {
            assert_eq!(expert[t], Action::ALL[(action.label() as usize + 1) % 3]);
            assert_eq!(frames.target(t), Some(expert[t]), "DAgger learns the expert's label");
        }
    }
}

#[test]
fn an_agent_without_the_expert_label_the_dataset_needs_is_not_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let writer = DatasetWriter::create_or_append(dir.path(), &info(true)).unwrap();
    let run = Run { episodes: 2, ..Run::default() };
    let mut app = test_app(&run, writer); // no ExpertLabel on the agent
    run_to_end(&mut app, run.episodes);
    let summary = finish(&mut app);
    assert_eq!((summary.episodes_written, summary.episodes_dropped), (0, 2));
    assert!(Dataset::open(dir.path()).unwrap().is_empty());
}

#[test]
fn only_marked_agents_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let writer = DatasetWriter::create_or_append(dir.path(), &info(false)).unwrap();
    let run = Run { envs: 2, episodes: 8, all_agents: false, ..Run::default() };
    let mut app = test_app(&run, writer);
    // Mark the agent of the environment in slot 0 only.
    let world = app.world_mut();
    let envs: Vec<(Entity, u32)> =
        world.query::<(Entity, &cavenav_core::Environment)>().iter(world).map(|(e, env)| (e, env.slot)).collect();
    let slot0 = envs.iter().find(|(_, slot)| *slot == 0).unwrap().0;
    let agent = world
        .query_filtered::<(Entity, &InEnv), With<Agent>>()
        .iter(world)
        .find(|(_, in_env)| in_env.0 == slot0)
        .unwrap()
        .0;
    world.entity_mut(agent).insert(Recording);

    let mut ran_in_slot0 = Vec::new();
    for _ in 0..10_000 {
        app.world_mut().run_schedule(SimTick);
        let ended: Vec<_> = app.world_mut().resource_mut::<EpisodeLog>().ended.drain(..).collect();
        ran_in_slot0.extend(ended.iter().filter(|e| e.env == Some(slot0)).map(|e| e.episode));
        if app.world().resource::<EpisodePlan>().exhausted()
            && app.world_mut().query::<&Episode>().iter(app.world()).all(|e| e.status != EpisodeStatus::Running)
        {
            break;
        }
    }
    finish(&mut app);
    let dataset = Dataset::open(dir.path()).unwrap();
    let recorded: Vec<u64> = dataset.episodes().iter().map(|r| r.plan_index).collect();
    assert!(!recorded.is_empty() && recorded.len() < 8, "{recorded:?}");
    assert_eq!(recorded, ran_in_slot0);
}

#[test]
fn features_that_differ_from_the_dataset_stop_the_recorder() {
    let dir = tempfile::tempdir().unwrap();
    let mut other = preset();
    other.lidar.normaliser = 12.4;
    let info = DatasetInfo::from_features(&other, &ObservationFeatures::builtin(&other));
    let writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
    let mut app = test_app(&Run::default(), writer);
    app.world_mut().run_schedule(SimTick);
    let error = app.world().resource::<Recorder>().error().unwrap();
    assert!(error.contains("observation features"), "{error}");
    let err = app.world_mut().resource_mut::<Recorder>().finish().unwrap_err();
    assert!(err.to_string().contains("not the dataset's"), "{err}");
}

#[test]
fn dropping_the_app_writes_the_ended_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let writer = DatasetWriter::create_or_append(dir.path(), &info(false)).unwrap();
    let run = Run { envs: 2, episodes: 4, ..Run::default() };
    let mut app = test_app(&run, writer);
    run_to_end(&mut app, run.episodes);
    drop(app);
    assert_eq!(Dataset::open(dir.path()).unwrap().len(), 4);
}

/// Set in the child process of the crash test: the directory it records into, then aborts.
const CRASH_CHILD: &str = "CAVENAV_RECORDER_CRASH_CHILD";

/// The crash test's child: records with 4 environments until an episode has ended while an
/// earlier one still runs, waits until the writer thread has written every ended episode,
/// writes their plan indices to `dir/ended.txt`, and aborts (no `finish`, no destructors).
fn crash_child(dir: &Path) -> ! {
    let run = Run { envs: 4, episodes: 16, ..Run::default() };
    let writer = DatasetWriter::create_or_append(dir.join("ds"), &info(false)).unwrap();
    let mut app = test_app(&run, writer);
    let mut ended: Vec<u64> = Vec::new();
    for _ in 0..10_000 {
        app.world_mut().run_schedule(SimTick);
        ended.extend(app.world_mut().resource_mut::<EpisodeLog>().ended.drain(..).map(|e| e.episode));
        let running: Vec<u64> = app
            .world_mut()
            .query::<&Episode>()
            .iter(app.world())
            .filter(|e| e.status == EpisodeStatus::Running)
            .map(|e| e.index)
            .collect();
        let overtaken = running.iter().any(|r| ended.iter().any(|e| e > r));
        if ended.len() >= 5 && overtaken {
            break;
        }
    }
    for _ in 0..1000 {
        if app.world().resource::<Recorder>().summary().episodes_pending == 0 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let text: String = ended.iter().map(|e| format!("{e}\n")).collect();
    fs::write(dir.join("ended.txt"), text).unwrap();
    std::process::abort();
}

#[test]
fn a_crashed_recording_keeps_every_ended_episode_and_reads_and_appends() {
    if let Some(dir) = std::env::var_os(CRASH_CHILD) {
        crash_child(Path::new(&dir));
    }
    let dir = tempfile::tempdir().unwrap();
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "a_crashed_recording_keeps_every_ended_episode_and_reads_and_appends", "--test-threads=1"])
        .env(CRASH_CHILD, dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success(), "the child aborts");
    let mut ended: Vec<u64> =
        fs::read_to_string(dir.path().join("ended.txt")).unwrap().lines().map(|l| l.parse().unwrap()).collect();
    ended.sort_unstable();
    let max = *ended.last().unwrap();
    assert!((0..max).any(|i| !ended.contains(&i)), "an episode before the last ended one was still running: {ended:?}");

    // Every ended episode is there, under its plan position, and reads back (checksums too).
    let ds = dir.path().join("ds");
    let dataset = Dataset::open(&ds).unwrap();
    let indices: Vec<u64> = dataset.episodes().iter().map(|r| r.episode_index).collect();
    let plan: Vec<u64> = dataset.episodes().iter().map(|r| r.plan_index).collect();
    assert_eq!((&indices, &plan), (&ended, &ended), "nothing ended is lost, nothing else is there");
    for (i, record) in dataset.episodes().iter().enumerate() {
        let frames = dataset.load_episode(i).unwrap();
        assert_eq!(frames.f32_frame("lidar", 0).unwrap(), lidar_at(record.seed, 0));
    }

    // A second recording goes on after the highest index and leaves the index in order.
    let (_, summary) = record(&ds, &Run { envs: 2, episodes: 2, master_seed: 99, ..Run::default() });
    assert_eq!(summary.episodes_written, 2);
    let dataset = Dataset::open(&ds).unwrap();
    assert_eq!(dataset.len(), ended.len() + 2);
    let tail: Vec<u64> = dataset.episodes()[ended.len()..].iter().map(|r| r.episode_index).collect();
    assert_eq!(tail, [max + 1, max + 2]);
    let text = fs::read_to_string(ds.join("meta/episodes.jsonl")).unwrap();
    let in_file: Vec<u64> = text
        .lines()
        .map(|l| serde_json::from_str::<cavenav_recorder::EpisodeRecord>(l).unwrap().episode_index)
        .collect();
    assert!(in_file.windows(2).all(|w| w[0] < w[1]), "{in_file:?}");
    assert!(fs::read_dir(ds.join("data")).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().starts_with('.')));
}
