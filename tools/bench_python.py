#!/usr/bin/env python3
"""Steps per second of cavenav's Python environments beside the Rust simulator's own, in one run.

Usage: python3 tools/bench_python.py [--seconds S] [--counts 1,16,256,1024] [--suite random]

Measures, with random actions drawn up front: CaveEnv (one env, one Python call per step),
VectorCaveEnv at each count (one call per step of all N), and `cavenav bench` (the library's
bench, the same code as the CLI's, called in-process: the expert drives, sensors on the CPU).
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
    env = cavenav.CaveEnv(suite=suite)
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


def time_vector(n, suite, seconds):
    envs = cavenav.VectorCaveEnv(num_envs=n, suite=suite)
    envs.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, (64, n))
    for a in actions[:4]:
        envs.step(a)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        envs.step(actions[calls % 64])
        calls += 1
    return calls * n / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--counts", default="1,16,256,1024", help="vector env counts")
    parser.add_argument("--suite", default="random")
    args = parser.parse_args()
    counts = [int(c) for c in args.counts.split(",")]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; suite {args.suite}")
    rust_steps = max(20_000, int(20_000 * args.seconds))
    report = cavenav.bench(envs=counts, agent_steps=rust_steps, suite=args.suite)
    rust = {run["envs"]: run["agent_steps_per_s"] for run in report["runs"]}
    single = time_single(args.suite, args.seconds)
    print(f"CaveEnv (1 env, a Python call per step): {single:>12,.0f} steps/s  (cavenav bench, 1 env: {rust[counts[0]]:,.0f})")
    print(f"{'N':>6} {'VectorCaveEnv':>15} {'cavenav bench':>15} {'ratio':>7}")
    for n in counts:
        vec = time_vector(n, args.suite, args.seconds)
        print(f"{n:>6} {vec:>15,.0f} {rust[n]:>15,.0f} {vec / rust[n]:>7.0%}")


if __name__ == "__main__":
    main()
