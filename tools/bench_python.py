#!/usr/bin/env python3
"""Steps per second of cavenav's Python environments beside the Rust simulator's own, in one run.

Usage: python3 tools/bench_python.py [--seconds S] [--counts 1,16,256,1024] [--suite random]

Measures, with random actions drawn up front: CaveEnv (one env, one Python call per step) and
VectorCaveEnv at each count (one call per step of all N), each beside `cavenav bench --driver
external` (the library's bench, the same code as the CLI's, called in-process: uniformly random
actions handed in before each tick, sensors on the CPU). VectorCaveEnv is also timed driven by
info["expert_action"], beside `cavenav bench --driver expert`, the episodes the expert drives:
random actions crash within a few hundred steps, so far more episodes start (a map made, a
physics world built) than when the expert drives. The Python environments also label every
state with the expert's action (for info) unless built with expert_labels=False, which
random actions are timed with beside the external bench (it labels nothing); the labelled
figure is printed too.
Every figure is agent-steps per second of wall time on this machine. Needs: the cavenav
package (pip install ./plugins/cavenav_py).
"""

import argparse
import os
import platform
import time

import numpy as np

import cavenav


def time_single(suite, seconds):
    env = cavenav.CaveEnv(suite=suite, expert_labels=False)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, 1_000_000).tolist()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions[steps % 900_000 : steps % 900_000 + 1000]:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        steps += 1000
    return steps / (time.perf_counter() - start)


def time_vector(n, suite, seconds, labels=False):
    envs = cavenav.VectorCaveEnv(num_envs=n, suite=suite, expert_labels=labels)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, (64, n))
    for a in actions[:4]:
        envs.step(a)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        envs.step(actions[calls % 64])
        calls += 1
    return calls * n / (time.perf_counter() - start)


def time_vector_expert(n, suite, seconds):
    """VectorCaveEnv driven by info["expert_action"]: the episodes `cavenav bench` runs, so
    the difference to it is the binding's own cost."""
    envs = cavenav.VectorCaveEnv(num_envs=n, suite=suite)
    _, info = envs.reset(seed=0)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, _, _, info = envs.step(info["expert_action"])
        calls += 1
    return calls * n / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--counts", default="1,16,256,1024", help="vector env counts")
    parser.add_argument("--suite", default="random")
    parser.add_argument("--repeats", type=int, default=2, help="best of this many, alternating Rust and Python")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; suite {args.suite}")
    rust_steps = max(20_000, int(20_000 * args.seconds))

    def rust(n, driver="external"):
        report = cavenav.bench(envs=[n], agent_steps=max(rust_steps, 40 * n), suite=args.suite, driver=driver)
        return report["runs"][0]["agent_steps_per_s"]

    def best(f):
        return max(f() for _ in range(args.repeats))

    # Each Python figure is measured right after its Rust figure, so that a machine shared
    # with other work slows both alike.
    rust_one = best(lambda: rust(1))
    single = best(lambda: time_single(args.suite, args.seconds))
    print(f"CaveEnv (1 env, a Python call per step): {single:>10,.0f} steps/s; bench --driver external, 1 env: {rust_one:,.0f}")
    print("random actions: VectorCaveEnv without and with expert labels; the expert acting: info['expert_action']")
    print(
        f"{'N':>6} {'bench external':>14} {'VectorCaveEnv':>14} {'ratio':>6} {'(labelled)':>11}"
        f" {'bench expert':>13} {'(expert acts)':>14} {'ratio':>6}"
    )
    for n in counts:
        r = best(lambda: rust(n))
        vec = best(lambda: time_vector(n, args.suite, args.seconds))
        labelled = best(lambda: time_vector(n, args.suite, args.seconds, labels=True))
        r_expert = best(lambda: rust(n, "expert"))
        expert = best(lambda: time_vector_expert(n, args.suite, args.seconds))
        print(
            f"{n:>6} {r:>14,.0f} {vec:>14,.0f} {vec / r:>6.0%} {labelled:>11,.0f}"
            f" {r_expert:>13,.0f} {expert:>14,.0f} {expert / r_expert:>6.0%}"
        )


if __name__ == "__main__":
    main()
