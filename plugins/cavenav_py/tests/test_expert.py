"""Driving CaveEnv with the teacher's action from info replays `cavenav eval --driver expert`
(or `--driver explorer` with the exploring expert as the teacher)."""

import pytest

import cavenav

SEED = 3
EPISODES = 4


@pytest.mark.parametrize(
    "suite,teacher", [("test1", "expert"), ("random", "expert"), ("caves", "expert"), ("test1", "explorer")]
)
def test_teacher_labels_give_evals_outcomes_and_steps_episode_by_episode(suite, teacher):
    report = cavenav.eval(driver=teacher, suites=[suite], episodes=EPISODES, seed=SEED, envs=2)
    results = report["suites"][0]["results"]
    assert [r["episode"] for r in results] == list(range(EPISODES))
    env = cavenav.CaveEnv(suite=suite, teacher=teacher)
    for expected in results:
        _, info = env.reset(seed=SEED, options={"episode": expected["episode"]})
        assert info["episode_seed"] == expected["seed"]
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(info["expert_action"])
            done = terminated or truncated
        assert (info["outcome"], info["steps"]) == (expected["outcome"], expected["steps"]), expected
