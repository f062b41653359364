"""CaveEnv: Gymnasium's checker, seeding, rewards, rendering and errors."""

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cavenav

MAPS = Path(__file__).resolve().parents[3] / "assets" / "maps"


def test_check_env_passes_without_a_warning():
    # Made through gymnasium.make so that it has a spec (the checker then tries every render
    # mode), checked unwrapped (a wrapped env is a warning of its own).
    env = gym.make("cavenav/Cave-v0", render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=False)


def test_make_returns_a_cave_env_with_the_documented_spaces():
    env = gym.make("cavenav/Cave-v0", suite="test2")
    assert isinstance(env.unwrapped, cavenav.CaveEnv)
    obs, info = env.reset(seed=0)
    assert obs["camera"].shape == (64, 64, 3) and obs["camera"].dtype == np.uint8
    assert obs["lidar"].shape == (20,) and obs["lidar"].dtype == np.float32
    assert env.action_space == gym.spaces.Discrete(3)
    assert info["outcome"] == "running" and info["steps"] == 0 and info["expert_action"] in (0, 1, 2)


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    frames = [obs["camera"].copy()]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        frames.append(obs["camera"].copy())
        if terminated or truncated:
            break
    return np.stack(frames)


def test_the_same_seed_gives_identical_observations_in_two_runs():
    actions = np.random.default_rng(3).integers(0, 3, 80)
    a = rollout(cavenav.CaveEnv(suite="random"), 7, actions)
    b = rollout(cavenav.CaveEnv(suite="random"), 7, actions)
    c = rollout(cavenav.CaveEnv(suite="random"), 8, actions)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[0], c[0]), "another seed gives another map"


def test_a_crash_ends_the_episode_with_the_configured_rewards():
    env = cavenav.CaveEnv(suite="test1", reward_crash=-5.0, reward_step=-0.01)
    env.reset(seed=0)
    total, terminated, steps = 0.0, False, 0
    while not terminated:
        _, reward, terminated, truncated, info = env.step(0)
        total += reward
        steps += 1
        assert not truncated
    assert info["outcome"] in ("crash", "goal") and info["steps"] == steps
    expected = -0.01 * steps + (-5.0 if info["outcome"] == "crash" else 1.0)
    assert total == pytest.approx(expected, abs=1e-4)
    with pytest.raises(RuntimeError, match="its episode has ended"):
        env.step(0)


def test_render_shows_the_camera_beside_the_map():
    env = cavenav.CaveEnv(render_mode="rgb_array", render_size=128)
    env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 128 and frame.shape[1] > frame.shape[0]


def test_reset_options_choose_the_suite_map_and_episode(tmp_path):
    env = cavenav.CaveEnv()
    _, a = env.reset(seed=5, options={"suite": "test3", "episode": 4})
    _, b = env.reset(seed=5, options={"suite": "test3", "episode": 4})
    assert a["episode"] == 4 and a["episode_seed"] == b["episode_seed"]
    _, c = env.reset()
    assert c["episode"] == 5, "a reset without a seed runs the next episode"
    path = tmp_path / "copy.txt"
    path.write_text((MAPS / "test2.txt").read_text())
    _, d = env.reset(seed=0, options={"map": str(path)})
    assert env.suite == str(path) and d["steps"] == 0


def test_bad_arguments_raise_with_the_clis_messages(tmp_path):
    with pytest.raises(ValueError, match=r"^no suite `nowhere`: choose from test1, test2, test3, random, caves, approach, pillars, drifts, loops, chambers, ramps, pinches, mixed, handdrawn or give"):
        cavenav.CaveEnv(suite="nowhere")
    bad = tmp_path / "bad.txt"
    bad.write_text("#####\n#S.?#\n#####\n")
    with pytest.raises(ValueError, match=r"bad.txt:2:4: unknown character '\?' \(a cell is one of '#' wall"):
        cavenav.CaveEnv(suite=str(bad))
    with pytest.raises(ValueError, match="no preset|preset"):
        cavenav.CaveEnv(preset="no-such-preset")
    with pytest.raises(ValueError, match="no teacher `oracle`: choose from expert, explorer"):
        cavenav.CaveEnv(teacher="oracle")
    env = cavenav.CaveEnv()
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action 3 is out of range: choose 0 \(forward\), 1 \(left\) or 2 \(right\)"):
        env.step(3)
    with pytest.raises(ValueError, match="integer"):
        env.step(np.array([0, 1]))
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"level": 3})


def test_a_sensor_plugins_feature_is_observed_by_its_name():
    env = cavenav.CaveEnv(plugins=["beacon"])
    assert env.observation_space["beacon"].shape == (4,)
    obs, _ = env.reset(seed=0)
    assert obs["beacon"].shape == (4,) and obs["beacon"].dtype == np.float32
    assert env.observation_space.contains(obs)
    envs = cavenav.VectorCaveEnv(num_envs=2, plugins=["beacon"])
    obs, _ = envs.reset(seed=0)
    assert obs["beacon"].shape == (2, 4) and envs.observation_space.contains(obs)
    with pytest.raises(ValueError, match="no sensor plugin `sonar`: choose from beacon, memory"):
        cavenav.CaveEnv(plugins=["sonar"])


def test_the_map_memory_is_observed_and_starts_afresh_each_episode():
    env = cavenav.CaveEnv(suite="test1", plugins=["memory"], expert_labels=False)
    assert env.observation_space["memory"].shape == (32, 32, 4)
    obs, info = env.reset(seed=1)
    assert obs["memory"].dtype == np.uint8 and env.observation_space.contains(obs)
    # Turn in place (the walls round about), then a few steps forward (visited cells).
    for action in [1] * 60 + [0] * 30:
        obs, _, terminated, truncated, _ = env.step(action)
    assert not (terminated or truncated)
    walls, visited = obs["memory"][..., 0], obs["memory"][..., 2]
    assert (walls > 0).sum() > 20 and (visited > 0).sum() >= 1
    first, _ = env.reset(seed=1)
    assert (first["memory"][..., 0] > 0).sum() < (walls > 0).sum()
