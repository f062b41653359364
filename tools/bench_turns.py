#!/usr/bin/env python3
"""Agent-steps per second of two cavenav binaries, measured in turns, and their ratio.

Usage: python3 tools/bench_turns.py OLD NEW [--rounds 5] [--envs 1,64,1024] [--threads 1,2]
       [--driver expert] [--agent-steps 400000]

Runs `OLD bench` and `NEW bench` one after the other, round after round, with the same
arguments (`--json` to a temporary file), so that a shared machine's load slows both alike,
and prints for each thread count and environment count the median agent-steps/s of each,
the ratio NEW / OLD, and NEW's microseconds of one core per agent-step. Thread counts are
set with `--threads`. A binary that does not know `--driver DRIVER` (an old one, for
`external`) is skipped with a note and its column left empty.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def bench(binary, envs, threads, driver, agent_steps):
    """One `bench` run: {envs: (agent_steps_per_s, us_per_agent_step_core)}, or None."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "bench.json")
        cmd = [binary, "--threads", str(threads), "bench", "--envs", envs, "--driver", driver, "--agent-steps", str(agent_steps), "--json", out]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"note: {binary} bench failed ({done.stderr.strip().splitlines()[-1:]}); skipped", file=sys.stderr)
            return None
        with open(out) as f:
            report = json.load(f)
    return {r["envs"]: (r["agent_steps_per_s"], r.get("us_per_agent_step_core")) for r in report["runs"]}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", help="the binary from before (e.g. a build of main)")
    parser.add_argument("new", help="the binary to compare")
    parser.add_argument("--rounds", type=int, default=5, help="turns of each binary (median is quoted)")
    parser.add_argument("--envs", default="1,64,1024", help="environment counts, comma-separated")
    parser.add_argument("--threads", default="1,2", help="worker thread counts, comma-separated")
    parser.add_argument("--driver", default="expert", help="expert, oracle or external")
    parser.add_argument("--agent-steps", type=int, default=400_000, help="agent-steps timed per count")
    args = parser.parse_args()
    for binary in (args.old, args.new):
        if not (os.path.isfile(binary) and os.access(binary, os.X_OK)):
            parser.error(f"{binary}: no such executable (build one with cargo build --release)")
    counts = [int(n) for n in args.envs.split(",")]
    print(f"driver {args.driver}, {args.rounds} rounds in turns, medians; machine: {os.cpu_count()} cores")
    print("| threads | envs | old agent-steps/s | new agent-steps/s | new / old | new us/step/core |")
    print("|--------:|-----:|------------------:|------------------:|----------:|-----------------:|")
    for threads in [int(t) for t in args.threads.split(",")]:
        runs = {"old": [], "new": []}
        for _ in range(args.rounds):
            for name in ("old", "new"):
                got = bench(getattr(args, name), args.envs, threads, args.driver, args.agent_steps)
                if got is not None:
                    runs[name].append(got)
        for n in counts:
            med = {k: statistics.median(r[n][0] for r in v) if v else None for k, v in runs.items()}
            us = statistics.median(r[n][1] for r in runs["new"]) if runs["new"] and runs["new"][0][n][1] else None
            old, new = med["old"], med["new"]
            ratio = f"{new / old:.2f}x" if old and new else "-"
            fmt = lambda v, spec: format(v, spec) if v else "-"
            print(f"| {threads:>7} | {n:>4} | {fmt(old, ',.0f'):>17} | {fmt(new, ',.0f'):>17} | {ratio:>9} | {fmt(us, '.2f'):>16} |")


if __name__ == "__main__":
    main()
