#!/usr/bin/env python3
"""DAgger in plain Python: the expert's action in `info` labels the states a learner visits.

The learner is a nearest-neighbour policy (numpy only, so this runs anywhere) over a small
feature vector: the LiDAR scan, where the red goal shows in the camera image (8 column
strips) and the last action. round 0 drives with the expert (behaviour cloning data), each later round drives
with the learner, labels every visited state with info["expert_action"], aggregates, and
re-fits. Success rates on held-out episodes are printed per round.

With --teacher explorer the labels are the exploring expert's, which plans on the agent's own
map memory (its round 0 drives with the exploring expert).

Usage: python3 examples/python/dagger.py [--rounds 3] [--episodes 8] [--suite test2]
       [--teacher expert|explorer]
"""

import argparse

import numpy as np

import cavenav


def features(obs, last_action):
    """LiDAR ranges, the goal's share of 8 column strips of the camera, the last action."""
    rgb = obs["camera"].astype(np.int16)
    red = (rgb[..., 0] > 150) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)
    goal = red.reshape(64, 8, 8).mean(axis=(0, 2))
    return np.concatenate([obs["lidar"], 2.0 * goal, 0.3 * np.eye(3)[last_action]]).astype(np.float32)


class Nearest:
    """Acts as the expert did in the nearest recorded state."""

    def __init__(self):
        self.states, self.labels = np.zeros((0, 31), np.float32), np.zeros(0, np.int64)

    def add(self, states, labels):
        self.states = np.concatenate([self.states, states])
        self.labels = np.concatenate([self.labels, labels])

    def act(self, state):
        return int(self.labels[np.argmin(((self.states - state) ** 2).sum(1))])


def rollout(env, seed, episode, policy):
    """One episode: the visited states, the expert's labels there, and the outcome."""
    obs, info = env.reset(seed=seed, options={"episode": episode})
    states, labels, last = [], [], 0
    while True:
        state = features(obs, last)
        states.append(state)
        labels.append(info["expert_action"])
        last = info["expert_action"] if policy is None else policy.act(state)
        obs, _, terminated, truncated, info = env.step(last)
        if terminated or truncated:
            return np.array(states), np.array(labels), info["outcome"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=8, help="episodes collected per round")
    parser.add_argument("--suite", default="test2")
    parser.add_argument("--teacher", default="expert", choices=["expert", "explorer"], help="who labels")
    args = parser.parse_args()
    env = cavenav.CaveEnv(suite=args.suite, teacher=args.teacher)
    learner = Nearest()
    for round_ in range(args.rounds + 1):
        driver = None if round_ == 0 else learner
        for e in range(args.episodes):
            states, labels, _ = rollout(env, seed=1, episode=round_ * args.episodes + e, policy=driver)
            learner.add(states, labels)
        held_out = [rollout(env, seed=2, episode=e, policy=learner)[2] for e in range(5)]
        rate = held_out.count("goal") / len(held_out)
        print(f"round {round_}: {len(learner.labels)} labelled states, held-out success {rate:.0%}")


if __name__ == "__main__":
    main()
