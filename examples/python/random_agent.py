#!/usr/bin/env python3
"""A random agent on cavenav's test2 map: ten episodes, their outcomes and the success rate.

Usage: python3 examples/python/random_agent.py  (needs: pip install ./plugins/cavenav_py)
"""

import gymnasium as gym

import cavenav  # noqa: F401  (registers cavenav/Cave-v0)

env = gym.make("cavenav/Cave-v0", suite="test2")
obs, info = env.reset(seed=0)
outcomes = []
while len(outcomes) < 10:
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    if terminated or truncated:
        outcomes.append(info["outcome"])
        print(f"episode {info['episode']}: {info['outcome']} after {info['steps']} steps")
        obs, info = env.reset()
print(f"success rate {outcomes.count('goal') / len(outcomes):.0%}")
