#!/usr/bin/env python3
"""cavenav's policy network against PyTorch's, in turns: `bench_policy` and `bench_torch.py`
alternate, round after round, for each model config, and the medians and ratios are printed.

Usage: python3 tools/bench_policy_turns.py [--rounds 3] [--steps 20] [--threads 2]
           [--configs paper,fast] [--torch-python PYTHON] [--bench BIN] [--json FILE]

Build cavenav's side first:
    cargo build --release -p cavenav_policy --example bench_policy
and give a Python that has torch (`--torch-python /tmp/torchvenv/bin/python`, see tools/README.md).

Both sides get the same thread count (RAYON_NUM_THREADS for cavenav, torch.set_num_threads for
PyTorch), the same network, batch sizes and input ranges. Per round and config it runs cavenav
then PyTorch, so a change in the host's load hits both; the ratio is taken within each round
(cavenav's samples/s over PyTorch's; above 1: cavenav is faster) and its median and range over
the rounds are printed for the batch-32 training step and batch-1 and batch-64 inference.

Exits 2 when the bench binary or torch is missing (saying how to get them), 1 when a run fails or
the --json folder is missing or not writable (checked before any run).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench_torch import json_writable, positive_int, write_json  # noqa: E402 (torch itself is imported only by its runs)

ROOT = os.path.dirname(HERE)
DEFAULT_BENCH = os.path.join(ROOT, "target", "release", "examples", "bench_policy")
# (what, section of both JSON files, batch)
MEASURES = (("train step, batch 32", "train", 32), ("inference, batch 1", "inference", 1),
            ("inference, batch 64", "inference", 64))


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=positive_int, default=3, help="turns of each pair (default 3)")
    parser.add_argument("--steps", type=positive_int, default=20, help="timed calls per measurement (default 20)")
    parser.add_argument("--threads", type=positive_int, default=2, help="threads of both sides (default 2)")
    parser.add_argument("--configs", default="paper,fast", help="model configs, comma-separated (default paper,fast)")
    parser.add_argument("--torch-python", default=sys.executable, metavar="PYTHON",
                        help="a Python with torch installed (default: this one)")
    parser.add_argument("--bench", default=DEFAULT_BENCH, metavar="BIN",
                        help="cavenav's bench_policy example (default: target/release/examples/bench_policy)")
    parser.add_argument("--json", metavar="FILE", help="also write every round's figures and the ratios")
    args = parser.parse_args(argv)
    args.configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    unknown = [c for c in args.configs if c not in ("paper", "fast")]
    if unknown or not args.configs:
        parser.error(f"--configs: expected paper and/or fast, found {args.configs}")
    return args


def run_json(command, env, what):
    """Runs `command`, which writes its JSON to the path it was given last; returns the JSON."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "out.json")
        done = subprocess.run([*command, path], env=env, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            print(f"error: {what} failed (exit {done.returncode}): {' '.join(command)}\n{done.stderr.strip()}",
                  file=sys.stderr)
            sys.exit(2 if done.returncode == 2 else 1)
        with open(path, encoding="utf-8") as f:
            return json.load(f)


def figure(results, section, batch):
    """samples/s and median ms of the measurement at `batch` in `section`."""
    for row in results[section]:
        if row["batch"] == batch:
            return row["samples_per_s"], row["median_ms"]
    raise KeyError(f"no {section} figure at batch {batch}")


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if not os.path.isfile(args.bench):
        print(f"error: no bench binary at {args.bench}; build it with\n"
              "    cargo build --release -p cavenav_policy --example bench_policy", file=sys.stderr)
        return 2
    if args.json and not json_writable(args.json):
        return 1
    env = dict(os.environ, RAYON_NUM_THREADS=str(args.threads), OMP_NUM_THREADS=str(args.threads))
    torch_script = os.path.join(HERE, "bench_torch.py")
    rounds = {c: [] for c in args.configs}
    for r in range(1, args.rounds + 1):
        for config in args.configs:
            print(f"round {r}/{args.rounds}, `{config}`: cavenav, then PyTorch", flush=True)
            ours = run_json([args.bench, "--config", config, "--steps", str(args.steps), "--json"], env,
                            "bench_policy")
            theirs = run_json([args.torch_python, torch_script, "--config", config, "--threads", str(args.threads),
                               "--steps", str(args.steps), "--json"], env, "bench_torch.py")
            rounds[config].append({"cavenav": ours, "torch": theirs})
    summary = {}
    for config, runs in rounds.items():
        torch_version = runs[0]["torch"]["torch_version"]
        print(f"\n`{config}` network, {args.threads} threads, {args.rounds} rounds in turns "
              f"(PyTorch {torch_version}); medians over the rounds")
        print(f"{'what':<22}{'cavenav ms':>12}{'PyTorch ms':>12}{'cavenav/s':>11}{'PyTorch/s':>11}"
              f"{'ratio':>8}  {'range':>11}")
        summary[config] = {}
        for what, section, batch in MEASURES:
            ours = [figure(run["cavenav"], section, batch) for run in runs]
            theirs = [figure(run["torch"], section, batch) for run in runs]
            ratios = [a[0] / b[0] for a, b in zip(ours, theirs)]
            med = statistics.median
            print(f"{what:<22}{med(o[1] for o in ours):>12.2f}{med(t[1] for t in theirs):>12.2f}"
                  f"{med(o[0] for o in ours):>11.1f}{med(t[0] for t in theirs):>11.1f}"
                  f"{med(ratios):>7.2f}x  {min(ratios):.2f}-{max(ratios):.2f}x")
            summary[config][what] = {"ratios": ratios, "cavenav_samples_per_s": [o[0] for o in ours],
                                     "torch_samples_per_s": [t[0] for t in theirs]}
    if args.json:
        return write_json(args.json, {"threads": args.threads, "rounds": rounds, "summary": summary})
    return 0


if __name__ == "__main__":
    sys.exit(main())
