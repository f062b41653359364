"""VectorCaveEnv: batched steps, next-step autoreset, seeding, errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import cavenav


def test_make_vec_returns_the_native_vector_env():
    envs = gym.make_vec("cavenav/Cave-v0", num_envs=3, vectorization_mode="vector_entry_point", suite="test1")
    assert isinstance(envs.unwrapped, cavenav.VectorCaveEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=0)
    assert obs["camera"].shape == (3, 64, 64, 3) and obs["lidar"].shape == (3, 20)
    assert envs.observation_space.contains(obs)
    assert list(info["episode"]) == [0, 1, 2]
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (3,) and terminated.dtype == bool and info["steps"].tolist() == [1, 1, 1]


def test_next_step_autoreset_starts_the_next_episode_of_each_env():
    envs = cavenav.VectorCaveEnv(num_envs=2, suite="test1")
    envs.reset(seed=4)
    forward = np.zeros(2, dtype=np.int64)
    for _ in range(2000):
        _, _, terminated, truncated, info = envs.step(forward)
        if (terminated | truncated)[0]:
            break
    ended = terminated | truncated
    assert ended[0] and info["_outcome"][0] and info["outcome"][0] in ("crash", "goal", "timeout")
    obs, reward, terminated, truncated, info = envs.step(forward)
    # Env 0 ignored its action and started episode 0 + N = 2, reward 0, flags down.
    assert info["episode"][0] == 2 and info["steps"][0] == 0
    assert reward[0] == 0.0 and not terminated[0] and not truncated[0]


def test_vector_envs_are_the_single_envs_episodes_and_seeds_repeat():
    actions = np.random.default_rng(0).integers(0, 3, (60, 3))
    def run(seed):
        envs = cavenav.VectorCaveEnv(num_envs=3, suite="random")
        obs, _ = envs.reset(seed=seed)
        out = [obs["lidar"].copy()]
        for a in actions:
            obs, *_ = envs.step(a)
            out.append(obs["lidar"].copy())
        return np.stack(out)
    a, b = run(9), run(9)
    assert np.array_equal(a, b)
    # Env 1 of the vector runs episode 1, exactly as a CaveEnv reset to episode 1.
    env = cavenav.CaveEnv(suite="random")
    obs, _ = env.reset(seed=9, options={"episode": 1})
    single = [obs["lidar"].copy()]
    for action in actions[:, 1]:
        obs, _, term, trunc, _ = env.step(int(action))
        single.append(obs["lidar"].copy())
        if term or trunc:
            break
    n = len(single)
    assert np.array_equal(np.stack(single), a[:n, 1])


def test_a_list_of_seeds_and_a_reset_mask():
    envs = cavenav.VectorCaveEnv(num_envs=2, suite="random")
    _, info = envs.reset(seed=[5, 6])
    assert info["episode"].tolist() == [0, 0] and info["episode_seed"][0] != info["episode_seed"][1]
    envs.step(np.array([0, 0]))
    _, info = envs.reset(options={"reset_mask": np.array([False, True])})
    assert info["steps"].tolist() == [1, 0] and info["episode"].tolist() == [0, 1]


def test_bad_actions_raise():
    envs = cavenav.VectorCaveEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.array([0, 0]))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected an array of 2 actions \(one per environment\), got shape \(3,\)"):
        envs.step(np.array([0, 0, 0]))
    with pytest.raises(ValueError, match="action -1 is out of range"):
        envs.step(np.array([0, -1]))
    with pytest.raises(ValueError, match="integers"):
        envs.step(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="no suite `nowhere`"):
        envs.reset(options={"suite": "nowhere"})


def test_without_expert_labels_info_has_no_label_and_observations_are_the_same():
    actions = np.random.default_rng(3).integers(0, 3, (40, 3))
    def run(labels):
        envs = cavenav.VectorCaveEnv(num_envs=3, suite="random", expert_labels=labels)
        obs, info = envs.reset(seed=2)
        out, infos = [obs["camera"]], [info]
        for a in actions:
            obs, _, _, _, info = envs.step(a)
            out.append(obs["camera"])
            infos.append(info)
        return np.stack(out), infos
    with_labels, infos = run(True)
    without, bare = run(False)
    assert np.array_equal(with_labels, without)
    assert all("expert_action" in i and "_expert_action" in i for i in infos)
    assert all("expert_action" not in i and "_expert_action" not in i for i in bare)
    env = cavenav.CaveEnv(suite="test1", expert_labels=False)
    _, info = env.reset(seed=0)
    assert "expert_action" not in info and "expert_action" not in env.step(0)[4]
