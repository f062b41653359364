#!/usr/bin/env python3
"""Inspect a cavenav dataset: episodes, tensor shapes, label histogram, and consistency checks.

Usage: python3 tools/read_dataset.py DIR [--quiet]

Reads the dataset through cavenav.Dataset (DIR/meta/info.json, DIR/meta/episodes.jsonl, a last
line cut short by a crash ignored, as cavenav does) and every DIR/data/chunk-*.safetensors the
index names (memory-mapped). Checks that
each chunk holds every declared tensor with shape [length, ...] and the declared dtype, that
labels are 0..2, frame_index increases and episode_index matches. Exits 1 on any problem.
Needs: the cavenav package (pip install ./plugins/cavenav_py)
"""

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

import cavenav
from cavenav.dataset import SCHEMA_VERSION, read_safetensors

DTYPES = {"u8": np.uint8, "f32": np.float32}


def check_chunk(tensors: dict, record: dict, info: dict) -> list:
    """Problems of one chunk, as strings."""
    problems = []
    length = record["length"]
    expected = {spec["name"]: (DTYPES[spec["dtype"]], (length, *spec["shape"])) for spec in info["observations"]}
    for label in info["labels"]:
        expected[label] = (np.uint8, (length,))
    expected["frame_index"] = (np.int64, (length,))
    expected["episode_index"] = (np.int64, (length,))
    for name, (dtype, shape) in expected.items():
        tensor = tensors.get(name)
        if tensor is None:
            problems.append(f"no `{name}` tensor")
        elif tensor.dtype != dtype or tensor.shape != shape:
            problems.append(f"`{name}` is {tensor.dtype} {tensor.shape}, expected {np.dtype(dtype)} {shape}")
    if problems:
        return problems
    for label in info["labels"]:
        if tensors[label].size and tensors[label].max() >= len(info["action_names"]):
            problems.append(f"`{label}` holds a value outside 0..{len(info['action_names']) - 1}")
    frames = tensors["frame_index"]
    if frames.size and (frames[0] < 0 or np.any(np.diff(frames) <= 0)):
        problems.append("`frame_index` does not increase")
    if np.any(tensors["episode_index"] != record["episode_index"]):
        problems.append(f"`episode_index` is not {record['episode_index']} throughout")
    return problems


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", type=Path, help="dataset directory")
    parser.add_argument("--quiet", action="store_true", help="do not list every episode")
    args = parser.parse_args()

    try:
        dataset = cavenav.Dataset(args.dir)
    except (OSError, ValueError) as error:
        print(f"{args.dir}: {error} (this script reads schema version {SCHEMA_VERSION})")
        return 1
    info = dataset.info
    print(f"dataset {args.dir}: preset {info['preset']!r}, {info['fps']} fps, labels {info['labels']}")
    for spec in info["observations"]:
        print(f"  {spec['name']:<14} {spec['dtype']} {spec['shape']} {spec['kind']}, network sees value / {spec['normaliser']}")
    for name, settings in info["sensors"].items():
        print(f"  sensor {name}: {json.dumps(settings)}")

    episodes = dataset.episodes
    names = info["action_names"]
    histograms = {label: np.zeros(len(names), dtype=np.int64) for label in info["labels"]}
    outcomes = Counter()
    problems = []
    shapes = None
    if not args.quiet:
        print(f"\n{'episode':>7} {'plan':>5} {'seed':>20} {'length':>6}  outcome  driver  suite  chunk")
    for record in episodes:
        path = args.dir / record["chunk"]
        if not args.quiet:
            print(
                f"{record['episode_index']:>7} {record['plan_index']:>5} {record['seed']:>20} {record['length']:>6}"
                f"  {record['outcome']:<7}  {record['driver']:<6}  {record['suite']}  {record['chunk']}"
            )
        try:
            tensors = read_safetensors(path)
        except Exception as error:  # a missing or truncated file: report it and go on
            problems.append(f"{path}: cannot read: {error}")
            continue
        found = check_chunk(tensors, record, info)
        problems.extend(f"{path}: {p}" for p in found)
        if found:
            continue
        shapes = shapes or {name: (str(t.dtype), t.shape) for name, t in sorted(tensors.items())}
        outcomes[record["outcome"]] += 1
        for label, histogram in histograms.items():
            histogram += np.bincount(tensors[label], minlength=len(names))

    total = sum(r["length"] for r in episodes)
    print(f"\n{len(episodes)} episodes, {total} frames; outcomes {dict(sorted(outcomes.items()))}")
    if shapes:
        print("tensors of the first readable chunk:")
        for name, (dtype, shape) in shapes.items():
            print(f"  {name:<14} {dtype:<8} {shape}")
    for label, histogram in histograms.items():
        counted = max(int(histogram.sum()), 1)
        parts = ", ".join(f"{n} {c} ({100 * c / counted:.1f}%)" for n, c in zip(names, histogram))
        print(f"{label} histogram: {parts}")
    if problems:
        print(f"\n{len(problems)} problem(s):")
        for problem in problems:
            print(f"  {problem}")
        return 1
    print("all chunks match the index and info.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
