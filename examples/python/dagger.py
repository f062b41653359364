#!/usr/bin/env python3
"""DAgger in plain Python: the expert's action in `info` labels the states a learner visits.

The learner is a nearest-neighbour policy over LiDAR scans (numpy only), so this runs
anywhere: round 0 drives with the expert (behaviour cloning data), each later round drives
with the learner, labels every visited state with info["expert_action"], aggregates, and
re-fits. Success rates on held-out episodes are printed per round.

Usage: python3 examples/python/dagger.py [--rounds 3] [--episodes 8] [--suite test2]
"""

import argparse

import numpy as np

import cavenav


class NearestScan:
    """Acts as the expert did in the nearest recorded LiDAR scan."""

    def __init__(self):
        self.scans, self.labels = np.zeros((0, 20), np.float32), np.zeros(0, np.int64)

    def add(self, scans, labels):
        self.scans = np.concatenate([self.scans, scans])
        self.labels = np.concatenate([self.labels, labels])

    def act(self, lidar):
        return int(self.labels[np.argmin(((self.scans - lidar) ** 2).sum(1))])


def rollout(env, seed, episode, policy):
    """One episode: the visited scans, the expert's labels there, and the outcome."""
    obs, info = env.reset(seed=seed, options={"episode": episode})
    scans, labels = [], []
    while True:
        scans.append(obs["lidar"])
        labels.append(info["expert_action"])
        action = info["expert_action"] if policy is None else policy.act(obs["lidar"])
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return np.array(scans), np.array(labels), info["outcome"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=8, help="episodes collected per round")
    parser.add_argument("--suite", default="test2")
    args = parser.parse_args()
    env = cavenav.CaveEnv(suite=args.suite)
    learner = NearestScan()
    for round_ in range(args.rounds + 1):
        driver = None if round_ == 0 else learner
        for e in range(args.episodes):
            scans, labels, _ = rollout(env, seed=1, episode=round_ * args.episodes + e, policy=driver)
            learner.add(scans, labels)
        held_out = [rollout(env, seed=2, episode=e, policy=learner)[2] for e in range(5)]
        rate = held_out.count("goal") / len(held_out)
        print(f"round {round_}: {len(learner.labels)} labelled states, held-out success {rate:.0%}")


if __name__ == "__main__":
    main()
