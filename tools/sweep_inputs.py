#!/usr/bin/env python3
"""Hostile-input sweep of the cavenav binary (issue 25, "Must show"), standard library only.

Generates bad inputs of every kind the CLI reads (text and PNG maps, presets, model configs,
checkpoints, datasets, teleop traces, reports, flag values), runs the binary on each with a
time limit, and classifies every run:

  ok        exit 0
  clean     non-zero exit, and stderr names the file (its path as given, or its file name) or
            the flag involved (`--flag`, or its words: "lr must be ..." for `--lr`; results.json
            says which, in `named`)
  unclear   non-zero exit, stderr names neither
  panic     stderr holds `panicked at`, or exit 101
  abort     killed by a signal (SIGABRT: a failed allocation, ...), or exit 134
  hang      still running at the time limit (killed)
  accepted  exit 0 on an input that must be refused (a NaN weight, a flipped checkpoint byte,
            two starts in a map, ...): "accepted but wrong"
  data-loss a command refused its flags but deleted a file it did not create (pipeline)
  mismatch  the same map file through two spellings of its path gave different results

Every case runs in a folder of its own under OUT/runs; inputs go to OUT/inputs, the bases they
are made from (a small dataset, a checkpoint, a trace, reports, all made with the binary
itself) to OUT/base. The summary table (kind x class) is printed, and OUT/results.json lists
every case: the command, the exit status, the class, the stderr's head. Exit status 1 when
any case is panic, abort, hang, unclear, accepted, data-loss or mismatch; 0 otherwise.

Each run is small (one or two episodes of at most 300 steps, a tiny network), so that the
whole sweep (1,449 runs) took under 5 minutes on a loaded 2-core machine (the FIFO map and
`bench --agent-steps 10^10` take the full time limit each). Each run gets an address
space limit (--mem-gb) so that an allocation sized from bad input fails (an abort) instead of
swapping the machine, and a file size limit of 4 GiB.

Usage: python3 tools/sweep_inputs.py [--bin PATH] [--out DIR] [--kinds K,...] [--limit N]
"""

import argparse
import fcntl
import json
import math
import os
import random
import re
import resource
import shlex
import shutil
import signal
import struct
import subprocess
import sys
import time
import tomllib
import tempfile
import zlib
from pathlib import Path

KINDS = ("textmap", "pngmap", "preset", "modelconfig", "checkpoint", "dataset", "trace", "report", "flag", "paths")
CLASSES = ("ok", "clean", "unclear", "panic", "abort", "hang", "accepted", "data-loss", "mismatch")
FAILING = ("unclear", "panic", "abort", "hang", "accepted", "data-loss", "mismatch")
REPO = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------------------------
# Cases and running them


class Case:
    """One run of the binary: `args` (without the binary), the strings one of which a clean
    error names (`names`: file paths, flag names), and what is known of the right outcome
    (`expect_error`: True = must be refused, False = must succeed, None = either, "warn" =
    refused, or exit 0 with a warning that names the file)."""

    def __init__(self, kind, name, args, names=(), expect_error=None, note="", check=None, followup=None,
                 lock=None, timeout=None, prepare=None):
        self.kind, self.name, self.args = kind, name, [str(a) for a in args]
        self.names = [str(n) for n in names]
        self.expect_error, self.note = expect_error, note
        self.check, self.followup, self.lock, self.timeout, self.prepare = check, followup, lock, timeout, prepare


def names_for(path):
    """A file is named by its path as given or by its file name."""
    p = str(path)
    return [p, os.path.basename(p.rstrip("/"))] if os.path.basename(p.rstrip("/")) else [p]


def safe(name):
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in name)[:120]


def limits(mem_gb):
    def apply():
        if mem_gb > 0:
            cap = int(mem_gb * (1 << 30))
            resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
        resource.setrlimit(resource.RLIMIT_FSIZE, (4 << 30, 4 << 30))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    return apply


def head(path, first=3000, last=1000):
    try:
        data = Path(path).read_bytes()
    except OSError:
        return ""
    text = data.decode("utf-8", "replace")
    if len(text) > first + last + 20:
        text = text[:first] + f"\n[... {len(text) - first - last} characters ...]\n" + text[-last:]
    return text


def naming(case, stderr):
    """How stderr names what was wrong: "path" (a file's path as given, or its file name),
    "flag" (`--flag`), "flag in words" (`class weights must be ...` for `--class-weights`),
    or "" (neither)."""
    for n in case.names:
        if not n:
            continue
        if n.startswith("-") and n in stderr:
            return "flag"
        if not n.startswith("-") and n in stderr:
            return "path"
    for n in case.names:
        words = n.lstrip("-").replace("-", " ")
        if n.startswith("--") and len(words) >= 2 and re.search(rf"(?<![\w-]){re.escape(words)}(?![\w-])", stderr, re.I):
            return "flag in words"
    return ""


def classify(case, rc, hung, stderr):
    if hung:
        return "hang"
    if "panicked at" in stderr or rc == 101:
        return "panic"
    if rc < 0 or rc == 134:
        return "abort"
    named = naming(case, stderr)
    if rc == 0:
        if case.expect_error == "warn":
            # Going on without the damaged part is fine when a warning names it.
            return "ok" if named else "accepted"
        return "accepted" if case.expect_error else "ok"
    return "clean" if named else "unclear"


class Runner:
    def __init__(self, args):
        self.bin = str(Path(args.bin).resolve()) if os.sep in args.bin else args.bin
        self.out = Path(args.out).resolve()
        self.timeout = args.timeout
        self.mem_gb = args.mem_gb
        self.results = []
        self.env = dict(os.environ, LC_ALL="C", NO_COLOR="1")
        for k in ("RUST_LOG", "RUST_BACKTRACE", "RAYON_NUM_THREADS"):
            self.env.pop(k, None)

    def run(self, case, quiet=False):
        wd = self.out / "runs" / safe(case.kind) / safe(case.name)
        n = 1
        while wd.exists():
            n += 1
            wd = wd.with_name(safe(case.name) + f"~{n}")
        wd.mkdir(parents=True)
        if case.prepare:
            case.prepare(wd)
        cmd = [self.bin] + case.args
        lock_file = None
        if case.lock:
            lock_file = open(case.lock, "rb")
            fcntl.flock(lock_file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        limit = case.timeout or self.timeout
        started = time.monotonic()
        with open(wd / "stdout", "wb") as so, open(wd / "stderr", "wb") as se:
            proc = subprocess.Popen(cmd, cwd=wd, stdin=subprocess.DEVNULL, stdout=so, stderr=se, env=self.env,
                                    start_new_session=True, preexec_fn=limits(self.mem_gb))
            hung = False
            try:
                rc = proc.wait(limit)
            except subprocess.TimeoutExpired:
                hung = True
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                rc = proc.wait()
        seconds = time.monotonic() - started
        if lock_file:
            lock_file.close()
        stderr = head(wd / "stderr")
        klass = classify(case, rc, hung, stderr)
        detail = ""
        if case.check:
            verdict = case.check(wd, rc, klass)
            if verdict:
                klass, detail = verdict
        result = {
            "kind": case.kind,
            "name": case.name,
            "command": shlex.join(cmd),
            "cwd": str(wd),
            "exit": rc,
            "signal": signal.Signals(-rc).name if rc < 0 and -rc in signal.Signals._value2member_map_ else None,
            "class": klass,
            "seconds": round(seconds, 2),
            "expect_error": case.expect_error,
            "names": case.names,
            "named": naming(case, stderr) if rc != 0 or case.expect_error == "warn" else "",
            "note": (case.note + ("; " if case.note and detail else "") + detail),
            "stderr_head": stderr[:1500],
            "stdout_head": head(wd / "stdout", 600, 200),
        }
        self.results.append(result)
        if not quiet:
            mark = "!!" if klass in FAILING else "  "
            print(f"{mark} {klass:9} {seconds:6.1f}s {case.kind:11} {case.name}", flush=True)
        if case.followup and not hung:
            for extra in case.followup(wd, rc) or []:
                self.run(extra, quiet)
        return result


# --------------------------------------------------------------------------------------------
# File helpers


def write(path, data):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def st_split(blob):
    (n,) = struct.unpack("<Q", blob[:8])
    return json.loads(blob[8:8 + n]), blob[8 + n:]


def st_join(header, data):
    hb = json.dumps(header, separators=(",", ":"), sort_keys=True).encode()
    hb += b" " * (-len(hb) % 8)
    return struct.pack("<Q", len(hb)) + hb + data


def st_checksum(meta, data):
    """The checkpoint checksum (see plugins/cavenav_policy/src/checkpoint.rs)."""
    entries = b"".join(k.encode() + b"\0" + v.encode() + b"\0" for k, v in sorted(meta.items()) if k != "checksum")
    return f"crc32:{zlib.crc32(entries, zlib.crc32(data)):08x}"


def crc_file_bytes(blob):
    return f"crc32:{zlib.crc32(blob):08x}"


def toml_value(v):
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


class Raw(str):
    """A TOML value written as is."""


def toml_dump(doc):
    lines = [f"{k} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Bases: small presets, a model config, and files made by the binary itself

SMALL_STEPS = 300


def small_preset_doc():
    doc = tomllib.loads((REPO / "assets/presets/paper.toml").read_text())
    doc["name"] = "sweep"
    doc["episode"]["max_steps"] = SMALL_STEPS
    doc["caves"]["max_steps"] = SMALL_STEPS
    return doc


TINY_CONFIG = {
    "name": "tiny",
    "conv_filters": [4],
    "conv_stride": 2,
    "lidar_widths": [8],
    "head_widths": [8],
}


class Bases:
    def __init__(self, runner):
        self.r = runner
        self.dir = runner.out / "base"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.small = write(self.dir / "small.toml", toml_dump(small_preset_doc()))
        maps = small_preset_doc()
        maps["episode"]["max_steps"] = 400
        self.mappreset = write(self.dir / "maps.toml", toml_dump(maps))
        self.tiny = write(self.dir / "tiny.toml", toml_dump(TINY_CONFIG))
        self.data = self.dir / "data"
        self.model = self.dir / "model.safetensors"
        self.trace = self.dir / "trace.jsonl"
        self.report = self.dir / "report.json"
        self.shards = [self.dir / "shard0.json", self.dir / "shard1.json"]
        self.ok = {}

    def make(self):
        b = str(self.small)
        steps = [
            ("data", ["collect", "--driver", "expert", "--suite", "random", "--episodes", 3, "--envs", 2, "--preset", b,
                      "--out", self.data]),
            ("model", ["train", "--data", self.data, "--model-config", self.tiny, "--epochs", 1, "--batch", 64,
                       "--out", self.model]),
            ("trace", ["teleop", "--headless", "--driver", "expert", "--episodes", 1, "--suite", "random", "--preset", b,
                       "--data", self.dir / "teleop-data", "--save-trace", self.trace,
                       "--model-out", self.dir / "teleop-model.safetensors"]),
            ("report", ["eval", "--suite", "random,approach", "--episodes", 4, "--envs", 2, "--preset", b,
                        "--json", self.report]),
            ("shard0", ["eval", "--suite", "random,approach", "--episodes", 4, "--envs", 2, "--preset", b,
                        "--shard", "0/2", "--json", self.shards[0]]),
            ("shard1", ["eval", "--suite", "random,approach", "--episodes", 4, "--envs", 2, "--preset", b,
                        "--shard", "1/2", "--json", self.shards[1]]),
        ]
        for name, args in steps:
            if name == "model" and not self.ok.get("data"):
                continue
            res = self.r.run(Case("setup", name, args, expect_error=False), quiet=False)
            made = {"data": self.data / "meta/episodes.jsonl", "model": self.model, "trace": self.trace,
                    "report": self.report, "shard0": self.shards[0], "shard1": self.shards[1]}[name]
            self.ok[name] = res["class"] == "ok" and made.exists()


# --------------------------------------------------------------------------------------------
# Text maps

HEADER = "; cavenav map v1\n"


def grid(w=24, h=16, s=(4, 8), g=(18, 8), walls=(), free=()):
    rows = [["#"] * w] + [["#"] + ["."] * (w - 2) + ["#"] for _ in range(h - 2)] + [["#"] * w]
    for x, y in walls:
        rows[y][x] = "#"
    for x, y in free:
        rows[y][x] = "."
    if s:
        rows[s[1]][s[0]] = "S"
    if g:
        rows[g[1]][g[0]] = "G"
    return rows


def text(rows):
    return "\n".join("".join(r) for r in rows) + "\n"


def room(**kw):
    return text(grid(**kw))


def text_maps(rng):
    """(name, file name, content or a callable making the path, expect_error)."""
    valid = HEADER + room()
    rows = valid.split("\n")
    m = []
    add = lambda name, content, expect, fname=None: m.append((name, fname or f"{name}.txt", content, expect))
    add("valid", valid, False)
    add("valid-no-goal", HEADER + room(g=None), False)
    add("valid-crlf", valid.replace("\n", "\r\n"), False)
    add("valid-bom", "\ufeff" + valid, False)
    add("valid-no-header", room(), False)
    add("valid-trailing-spaces", "\n".join(r + "  \t" for r in rows), False)
    add("valid-blank-lines-around", "\n\n" + valid + "\n\n\n", False)
    add("valid-meta-start", HEADER + "; start = 4.25 8.75\n" + room(), False)
    add("valid-meta-start-no-S", HEADER + "; start = 4.5 8.5\n" + room(s=None), False)
    add("valid-heading-upper-key", HEADER + "; HEADING = 45\n" + room(), False)
    add("heading-huge-finite", HEADER + "; heading = 1e30\n" + room(), None)
    add("empty", b"", True)
    add("whitespace-only", b"   \n\t\n  \n", True)
    add("comments-only", HEADER + "; hello\n", True)
    add("bom-only", "\ufeff", True)
    add("newlines-100k", "\n" * 100_000, True)
    for i in range(4):
        add(f"garbage-{i}", bytes(rng.randrange(256) for _ in range(2000)), True)
    add("nul-bytes", b"\0" * 1000, True)
    add("invalid-utf8", valid.encode().replace(b"#.", b"#\xff\xfe", 1), True)
    add("latin1-in-grid", valid.replace("#.", "#\u00e9", 1).encode("latin-1"), True)
    add("row-4097-wide", "S" + "." * 4096 + "\n", True)
    add("rows-4097", "S..\n" + "...\n" * 4096, True)
    add("line-1e6-chars", "." * 1_000_000 + "\n", True)
    add("no-start", room(s=None), True)
    add("two-starts", text([r if i != 4 else r[:2] + ["S"] + r[3:] for i, r in enumerate(grid())]), True)
    add("two-goals", text([r if i != 4 else r[:10] + ["G"] + r[11:] for i, r in enumerate(grid())]), True)
    add("start-touches-wall", room(s=(1, 8)), True)
    add("start-on-border", room(s=(0, 8)), True)
    boxed = [["#"] * 7 for _ in range(7)]
    for y in range(2, 5):
        for x in range(2, 5):
            boxed[y][x] = "."
    boxed[3][3] = "S"
    add("start-boxed-in", text(boxed), True)
    add("no-room-for-body", "####\n#S.#\n#..#\n####\n", True)
    add("goal-walled-off", room(walls=[(12, y) for y in range(16)]), True)
    add("goal-behind-gap-2", room(walls=[(12, y) for y in range(16) if y not in (8, 9)]), None)
    add("goal-behind-gap-4", room(walls=[(12, y) for y in range(16) if y not in (7, 8, 9, 10)]), None)
    add("goal-too-far", room(w=210, h=7, s=(3, 3), g=(205, 3)), True)
    gs = grid(s=None)
    gs[8][4] = "G"
    gs[8][18] = "."
    add("goal-at-start", HEADER + "; start = 4.5 8.5\n" + text(gs), None)
    add("goal-next-to-start", room(g=(5, 8)), None)
    add("ragged-long-row", valid.replace("#\n", "#.\n", 3), True)
    add("ragged-short-row", "\n".join(r[:-2] if i == 5 else r for i, r in enumerate(rows)), True)
    add("blank-line-in-grid", "\n".join("" if i == 6 else r for i, r in enumerate(rows)), True)
    add("tab-in-grid", valid.replace("#.", "#\t", 1), True)
    for label, ch in (("x", "x"), ("lower-s", "s"), ("lower-g", "g"), ("block", "\u2588"), ("nul", "\0"),
                      ("emoji", "\U0001f642"), ("at", "@"), ("vt", "\v"), ("ff", "\f")):
        add(f"char-{label}", valid.replace("#.", "#" + ch, 1), True)
    add("cr-only-line-ends", valid.replace("\n", "\r"), True)
    for label, value in (("nan", "nan"), ("inf", "inf"), ("-inf", "-inf"), ("1e39", "1e39"), ("word", "abc"),
                         ("empty", "")):
        add(f"heading-{label}", HEADER + f"; heading = {value}\n" + room(), True)
    add("heading-twice", HEADER + "; heading = 0\n; heading = 10\n" + room(), True)
    for label, value in (("outside", "100 100"), ("in-wall", "0.5 0.5"), ("one-number", "1"),
                         ("three-numbers", "4.5 8.5 1"), ("nan", "nan nan"), ("negative", "-1 -1"),
                         ("huge", "1e30 1e30"), ("inf", "inf 0"), ("other-cell", "10.5 8.5"), ("empty", "")):
        add(f"start-{label}", HEADER + f"; start = {value}\n" + room(), True)
    add("start-twice", HEADER + "; start = 4.5 8.5\n; start = 4.5 8.5\n" + room(), True)
    for label, v in (("v2", "v2"), ("v0", "v0"), ("v-huge", "v" + "9" * 30)):
        add(f"version-{label}", f"; cavenav map {v}\n" + room(), True)
    add("version-v1x-comment", "; cavenav map v1x\n" + room(), False)
    add("version-v2-after-grid", valid + "; cavenav map v2\n", True)
    add("comment-10MB", "; " + "x" * 10_000_000 + "\n" + valid, False)
    add("1x1-start", "S\n", True)
    add("one-row-S.G", "S.G\n", True)
    add("2x2", "S.\n.G\n", True)
    big = ["." * 4096] * 4096
    big[2048] = "." * 2000 + "S" + "." * 10 + "G" + "." * 2084
    add("big-4096-square", "\n".join(big) + "\n", None)
    add("over-64MiB", ("#" * 4095 + "\n") * 16500, True)
    add("directory", lambda p: p.mkdir(), True)
    add("missing", lambda p: None, True)
    add("fifo", lambda p: os.mkfifo(p), None)
    add("symlink-loop", lambda p: os.symlink(p.name, p), True)
    add("no-extension", valid, True, fname="mapfile")
    add("unknown-extension", valid, True, fname="unknown.bmp")
    return m


def make_input(path, content):
    path.parent.mkdir(parents=True, exist_ok=True)
    if callable(content):
        content(path)
    else:
        write(path, content)
    return path


# Maps that parse but cannot host an episode (refused by eval's map check, not by the parser).
EPISODE_LEVEL = {"start-touches-wall", "start-on-border", "start-boxed-in", "no-room-for-body", "goal-walled-off",
                 "goal-too-far", "1x1-start", "one-row-S.G", "2x2", "goal-behind-gap-2"}


def map_cases(ctx, kind, maps, runs_extra):
    cases = []
    for name, fname, content, expect in maps:
        path = make_input(ctx.inputs / kind / name / fname, content)
        names = names_for(path)
        note = "a FIFO: reading it blocks until a writer opens it" if name == "fifo" else ""
        cases.append(Case(kind, f"eval/{name}", ["eval", "--suite", path, "--episodes", 2, "--envs", 2, "--preset",
                                                 ctx.bases.mappreset], names, expect, note))
        to = "out.png" if name.endswith("png") else "out.txt"
        # `map --from` converts a file; whether the map can host an episode is eval's business.
        convert_expect = None if name in EPISODE_LEVEL else (True if expect else None)
        cases.append(Case(kind, f"map/{name}", ["map", "--from", path, "--out", to, "--preset", ctx.bases.mappreset],
                          names, convert_expect, note))
        if name in runs_extra:
            p = ctx.bases.mappreset
            cases.append(Case(kind, f"render/{name}", ["render", "--map", path, "--steps", 5, "--out", "frames",
                                                       "--preset", p], names, expect))
            cases.append(Case(kind, f"collect/{name}", ["collect", "--suite", path, "--episodes", 1, "--envs", 1,
                                                        "--preset", p, "--out", "data"], names, expect))
            cases.append(Case(kind, f"teleop/{name}", ["teleop", "--headless", "--driver", "expert", "--map", path,
                                                       "--episodes", 1, "--preset", p, "--data", "data"],
                              names, expect))
    return cases


def gen_textmap(ctx):
    rng = random.Random(ctx.seed)
    extra = {"valid", "valid-no-goal", "start-touches-wall", "goal-walled-off", "goal-at-start", "start-boxed-in"}
    return map_cases(ctx, "textmap", text_maps(rng), extra)


# --------------------------------------------------------------------------------------------
# PNG maps

RGB = {"#": (64, 64, 64), ".": (255, 255, 255), "G": (255, 0, 0), "S": (0, 200, 0)}


def png_chunk(kind, data, crc=None):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) if crc is None else crc)


def png_bytes(rows, colours=RGB, color_type=2, bit_depth=8, size=None, idat=None, interlace=0, plte=None,
              alpha=None, bad_crc=False, extra_raw=b""):
    h = len(rows)
    w = len(rows[0]) if h else 0
    raw = bytearray()
    for r in rows:
        raw.append(0)
        for ch in r:
            c = colours[ch]
            if color_type == 2 and bit_depth == 8:
                raw += bytes(c)
            elif color_type == 2 and bit_depth == 16:
                raw += b"".join(struct.pack(">H", v * 257) for v in c)
            elif color_type == 6:
                raw += bytes(c) + bytes([alpha if alpha is not None else 255])
            elif color_type == 0:
                raw.append(c[0])
            elif color_type == 3:
                raw.append(plte.index(c))
    raw += extra_raw
    sw, sh = size or (w, h)
    ihdr = struct.pack(">IIBBBBB", sw, sh, bit_depth, color_type, 0, 0, interlace)
    out = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr, 0 if bad_crc else None)
    if plte:
        out += png_chunk(b"PLTE", b"".join(bytes(c) for c in plte))
    out += png_chunk(b"IDAT", zlib.compress(bytes(raw), 9) if idat is None else idat)
    return out + png_chunk(b"IEND", b"")


def png_maps(rng):
    g = ["".join(r) for r in grid()]
    valid = png_bytes(g)
    m = []
    add = lambda name, content, expect, fname=None: m.append((name, fname or f"{name}.png", content, expect))
    add("valid", valid, False)
    add("black-walls", png_bytes(g, dict(RGB, **{"#": (0, 0, 0)})), False)
    add("near-colours", png_bytes(g, dict(RGB, **{".": (250, 245, 250), "#": (70, 60, 64)})), False)
    add("wrong-colour-blue", png_bytes([r if i != 3 else r[:5] + "B" + r[6:] for i, r in enumerate(g)],
                                       dict(RGB, B=(0, 0, 255))), True)
    add("colour-just-too-far", png_bytes(g, dict(RGB, **{".": (197, 197, 197)})), True)
    add("no-start", png_bytes(["".join(r) for r in grid(s=None)]), True)
    add("two-starts", png_bytes([r if i != 4 else r[:2] + "S" + r[3:] for i, r in enumerate(g)]), True)
    add("two-goals", png_bytes([r if i != 4 else r[:10] + "G" + r[11:] for i, r in enumerate(g)]), True)
    add("start-touches-wall", png_bytes(["".join(r) for r in grid(s=(1, 8))]), True)
    add("goal-walled-off", png_bytes(["".join(r) for r in grid(walls=[(12, y) for y in range(16)])]), True)
    add("rgba-alpha-0", png_bytes(g, color_type=6, alpha=0), False)
    add("gray8", png_bytes(g, {"#": (0, 0, 0), ".": (255, 255, 255), "G": (255, 255, 255), "S": (255, 255, 255)},
                           color_type=0), True)
    add("rgb16", png_bytes(g, bit_depth=16), False)
    pal = [RGB["#"], RGB["."], RGB["G"], RGB["S"]]
    add("palette", png_bytes(g, color_type=3, plte=pal), False)
    for cut in (8, 16, 33, len(valid) // 2, len(valid) - 12):
        add(f"truncated-{cut}", valid[:cut], True)
    add("bad-ihdr-crc", png_bytes(g, bad_crc=True), None)
    add("header-100000-square", png_bytes(g, size=(100_000, 100_000)), True)
    add("header-2^31-square", png_bytes(g, size=(2**31 - 1, 2**31 - 1)), True)
    add("header-4096-square-no-data", png_bytes(g, size=(4096, 4096)), True)
    add("header-0x0", png_bytes(g, size=(0, 0)), True)
    add("4097x1", png_bytes(["S" + "." * 4096]), True)
    add("idat-bomb-100MB", png_bytes(g, extra_raw=b"\0" * 100_000_000), None)
    add("interlace-flag-lie", png_bytes(g, interlace=1), True)
    add("bit-depth-7", png_bytes(g, bit_depth=7), True)
    add("garbage", bytes(rng.randrange(256) for _ in range(3000)), True)
    add("empty", b"", True)
    add("text-map-as-png", HEADER + room(), True)
    add("png-as-txt", valid, True, fname="png-as-txt.txt")
    return m


def gen_pngmap(ctx):
    rng = random.Random(ctx.seed + 1)
    return map_cases(ctx, "pngmap", png_maps(rng), {"valid", "start-touches-wall"})


# --------------------------------------------------------------------------------------------
# Presets


def gen_preset(ctx):
    base = small_preset_doc()
    cases = []
    d = ctx.inputs / "preset"

    def preset_case(name, content, expect, cmds=("eval",), note=""):
        path = make_input(d / f"{name}.toml", content)
        names = names_for(path)
        for cmd in cmds:
            if cmd == "eval":
                args = ["eval", "--suite", "random,caves", "--episodes", 1, "--envs", 1, "--preset", path]
            elif cmd == "collect":
                args = ["collect", "--suite", "random,caves", "--episodes", 1, "--envs", 1, "--preset", path,
                        "--out", "data"]
            elif cmd == "map":
                args = ["map", "--generator", "caves", "--preset", path, "--out", "m.txt"]
            else:
                args = ["teleop", "--headless", "--driver", "expert", "--suite", "caves", "--episodes", 1,
                        "--preset", path, "--data", "data"]
            cases.append(Case("preset", f"{cmd}/{name}", args, names, expect, note))

    for table, keys in base.items():
        if not isinstance(keys, dict):
            continue
        for key, value in keys.items():
            if isinstance(value, bool):
                muts = [("str", "x", True), ("int", 1, True)]
            elif isinstance(value, int):
                muts = [("-1", -1, None), ("0", 0, None), ("100000", 100_000, None), ("2^32", 2**32, True),
                        ("i64max", 2**63 - 1, True), ("float", 1.5, True), ("str", "x", True)]
            elif isinstance(value, float):
                muts = [("nan", math.nan, True), ("inf", math.inf, True), ("-inf", -math.inf, True),
                        ("-1", -1.0, None), ("0", 0.0, None), ("1e30", 1e30, None), ("1e-30", 1e-30, None),
                        ("str", "x", True)]
            else:
                muts = [("empty", "", None), ("bogus", "bogus", None), ("int", 7, True)]
            for label, v, expect in muts:
                doc = json.loads(json.dumps(base))
                doc[table][key] = v
                preset_case(f"{table}.{key}={label}", toml_dump(doc), expect)
        doc = json.loads(json.dumps(base))
        doc[table]["no_such_key"] = 1
        preset_case(f"{table}.unknown-key", toml_dump(doc), True)
    doc = json.loads(json.dumps(base))
    doc["name"] = "x" * 100_000
    preset_case("name-100k-chars", toml_dump(doc), None)
    doc = json.loads(json.dumps(base))
    doc["no_such_table"] = {"a": 1}
    preset_case("unknown-table", toml_dump(doc), True)
    doc = json.loads(json.dumps(base))
    doc["no_such_key"] = 1
    preset_case("unknown-top-key", toml_dump(doc), True)
    text_base = toml_dump(base)
    preset_case("duplicate-table", text_base + "\n[world]\nwidth = 80\n", True)
    preset_case("duplicate-key", text_base.replace("[world]\n", "[world]\nwidth = 80\n", 1), True)
    specials = [
        ("caves.smoothing=0", {"caves": {"smoothing": 0}}, ("eval", "collect", "map", "teleop")),
        ("world=16x16", {"world": {"width": 16, "height": 16}}, ("eval", "collect", "map", "teleop")),
        ("world=4096x4096", {"world": {"width": 4096, "height": 4096}}, ("eval",)),
        ("caves.fill=0", {"caves": {"fill": 0.0}}, ("eval", "map")),
        ("caves.fill=1", {"caves": {"fill": 1.0}}, ("eval", "collect", "map")),
        ("caves.min_region=huge", {"caves": {"min_region": 1_000_000}}, ("eval", "map")),
        ("winding.half_width=32", {"winding": {"half_width": 32}}, ("eval", "collect")),
        ("agent.radius=7.9", {"agent": {"radius": 7.9}}, ("eval", "collect")),
        ("agent.radius=0.01", {"agent": {"radius": 0.01}}, ("eval",)),
        ("camera=1024x1024", {"camera": {"width": 1024, "height": 1024}}, ("eval",)),
        ("lidar.rays=1024,fov=360", {"lidar": {"rays": 1024, "fov_deg": 360.0}}, ("eval",)),
        ("max_steps=100000", {"episode": {"max_steps": 100_000}, "caves": {"max_steps": 100_000}}, ("eval",)),
    ]
    for name, change, cmds in specials:
        doc = json.loads(json.dumps(base))
        for t, kv in change.items():
            doc[t].update(kv)
        preset_case(f"special-{name}", toml_dump(doc), None, cmds)
    preset_case("empty-file", "", False)
    preset_case("garbage", bytes(random.Random(ctx.seed + 2).randrange(256) for _ in range(2000)), True)
    preset_case("not-toml", "[world\nwidth = = 3\n", True)
    preset_case("over-1MiB", "#" * (1 << 20) + "\n" + text_base, True)
    preset_case("bom", "\ufeff" + text_base, None)
    preset_case("invalid-utf8", text_base.encode().replace(b"sweep", b"sw\xffep"), True)
    preset_case("directory", lambda p: p.mkdir(), True)
    preset_case("missing", lambda p: None, True)
    for name in ("paper", "bogus", ""):
        args = ["eval", "--suite", "random", "--episodes", 1, "--envs", 1, "--preset", name]
        cases.append(Case("preset", f"builtin/{name or 'empty'}", args, [f"`{name}`", name or "--preset", "--preset"],
                          name != "paper"))
    return cases


# --------------------------------------------------------------------------------------------
# Model configs


def gen_modelconfig(ctx):
    if not ctx.bases.ok.get("data"):
        return skipped(ctx, "modelconfig", "no base dataset")
    d = ctx.inputs / "modelconfig"
    cases = []

    def train_case(name, content, expect, ext="toml", config=None):
        path = make_input(d / f"{name}.{ext}", content) if config is None else config
        out = "model.safetensors"
        names = names_for(path) if config is None else [str(path), "--model-config"]
        cases.append(Case("modelconfig", name, ["train", "--data", ctx.bases.data, "--model-config", path,
                                                "--epochs", 1, "--batch", 64, "--out", out], names, expect,
                          followup=eval_written(ctx, "modelconfig", name, out)))

    def mutate(**kw):
        cfg = dict(TINY_CONFIG)
        cfg.update(kw)
        return toml_dump(cfg)

    train_case("tiny-valid", mutate(), False)
    for a in (0, 2, 4, 100):
        train_case(f"actions={a}", mutate(actions=a), True)
    for field in ("conv_filters", "lidar_widths", "head_widths"):
        for label, v in (("0", [0]), ("1e12", [10**12]), ("65537", [65537]), ("17-layers", [1] * 17)):
            train_case(f"{field}={label}", mutate(**{field: v}), True)
        train_case(f"{field}=empty", mutate(**{field: []}), None)
        train_case(f"{field}=neg", mutate(**{field: Raw("[-1]")}), True)
        train_case(f"{field}=float", mutate(**{field: Raw("[1.5]")}), True)
    train_case("head=65536x65536", mutate(head_widths=[65536, 65536]), True)
    for field, vals in (("image_height", (0, 63, 10**12)), ("image_width", (0, 65, 10**12)),
                        ("image_channels", (0, 4, 10**12)), ("lidar_rays", (0, 21, 10**12)),
                        ("conv_kernel", (0, 33, 10**12)), ("conv_stride", (0, 33, 10**12))):
        for v in vals:
            train_case(f"{field}={v}", mutate(**{field: v}), True)
    train_case("conv_padding=bogus", mutate(conv_padding="bogus"), True)
    train_case("conv_padding=valid", mutate(conv_padding="valid"), None)
    train_case("inputs=[]", mutate(inputs=[]), True)
    train_case("inputs=bogus", mutate(inputs=["bogus"]), True)
    train_case("inputs=camera-only", mutate(inputs=["camera"]), None)
    train_case("inputs=lidar-only", mutate(inputs=["lidar"]), None)
    train_case("inputs=swapped", mutate(inputs=["lidar", "camera"]), None)
    train_case("inputs=twice", mutate(inputs=["camera", "camera"]), True)
    train_case("inputs=17", mutate(inputs=[f"f{i}" for i in range(17)]), True)
    train_case("input_shapes=huge", mutate(inputs=["camera", "lidar", "x"],
                                           input_shapes={"x": {"kind": "vector", "shape": [10**12]}}), True)
    train_case("previous_action=str", mutate(previous_action="yes"), True)
    train_case("unknown-field", mutate(bogus=1), True)
    train_case("name=100k", mutate(name="n" * 100_000), None)
    train_case("empty-file", "", None)
    train_case("garbage", bytes(random.Random(ctx.seed + 3).randrange(256) for _ in range(1000)), True)
    train_case("json-valid", json.dumps(TINY_CONFIG), False, ext="json")
    train_case("json-trailing-garbage", json.dumps(TINY_CONFIG) + "}}", True, ext="json")
    train_case("json-actions=2", json.dumps(dict(TINY_CONFIG, actions=2)), True, ext="json")
    train_case("no-extension", mutate(), None, ext="cfg")
    train_case("missing", lambda p: None, True)
    train_case("directory", lambda p: p.mkdir(), True)
    for name in ("fast", "bogus"):
        train_case(f"builtin-{name}", None, name == "bogus", config=name)
    return cases


def eval_written(ctx, kind, name, out):
    """After a train that exits 0: the checkpoint it wrote must drive an eval (or be refused
    cleanly, naming it)."""

    def follow(wd, rc):
        ckpt = wd / out
        if rc != 0 or not ckpt.exists():
            return []
        return [Case(kind, f"{name}/eval-its-checkpoint",
                     ["eval", "--driver", "policy", "--model", ckpt, "--suite", "random", "--episodes", 1,
                      "--envs", 1, "--preset", ctx.bases.small], names_for(ckpt), None,
                     note="the checkpoint the train above wrote")]

    return follow


# --------------------------------------------------------------------------------------------
# Checkpoints


def gen_checkpoint(ctx):
    if not ctx.bases.ok.get("model"):
        return skipped(ctx, "checkpoint", "no base checkpoint")
    blob = ctx.bases.model.read_bytes()
    header, data = st_split(blob)
    meta = header.get("__metadata__", {})
    tensors = sorted((k for k in header if k != "__metadata__"), key=lambda k: header[k]["data_offsets"][0])
    biggest = max(tensors, key=lambda k: header[k]["data_offsets"][1] - header[k]["data_offsets"][0])
    hlen = struct.unpack("<Q", blob[:8])[0]
    d = ctx.inputs / "checkpoint"
    variants = []
    add = lambda name, content, expect: variants.append((name, content, expect))

    def with_data(new_data, fix_checksum, drop_checksum=False, new_meta=None, new_header=None):
        h = json.loads(json.dumps(header if new_header is None else new_header))
        m = dict(meta if new_meta is None else new_meta)
        if drop_checksum:
            m.pop("checksum", None)
        elif fix_checksum:
            m["checksum"] = st_checksum(m, new_data)
        h["__metadata__"] = m
        return st_join(h, new_data)

    def poke(offset, value_bytes):
        b = bytearray(data)
        b[offset:offset + len(value_bytes)] = value_bytes
        return bytes(b)

    s0, e0 = header[biggest]["data_offsets"]
    mid = (s0 + (e0 - s0) // 2) // 4 * 4
    add("valid", blob, False)
    add("valid-reserialized", with_data(data, True), False)
    add("empty", b"", True)
    add("garbage", bytes(random.Random(ctx.seed + 4).randrange(256) for _ in range(4096)), True)
    for label, cut in (("4", 4), ("8", 8), ("header-half", 8 + hlen // 2), ("header-end", 8 + hlen),
                       ("data-half", 8 + hlen + len(data) // 2), ("last-byte", len(blob) - 1)):
        add(f"truncated-{label}", blob[:cut], True)
    add("appended-byte", blob + b"\0", True)
    add("header-len-2^63", struct.pack("<Q", 2**63) + blob[8:], True)
    add("header-len-past-end", struct.pack("<Q", len(blob)) + blob[8:], True)
    add("header-garbage", blob[:8] + b"{" * hlen + data, True)
    add("header-byte-flipped", blob[:8 + hlen // 2] + bytes([blob[8 + hlen // 2] ^ 0x20]) + blob[8 + hlen // 2 + 1:], True)
    for label, off in (("first", s0), ("middle", mid), ("last", len(data) - 1)):
        add(f"data-flip-low-bit-{label}", st_join(header, poke(off, bytes([data[off] ^ 0x01]))), True)
    add("data-flip-exponent", st_join(header, poke(mid + 3, bytes([data[mid + 3] ^ 0x40]))), True)
    nan, inf = struct.pack("<f", math.nan), struct.pack("<f", math.inf)
    add("nan-weight-stale-checksum", st_join(header, poke(mid, nan)), True)
    add("nan-weight-checksum-recomputed", with_data(poke(mid, nan), True), True)
    add("nan-weight-no-checksum", with_data(poke(mid, nan), False, drop_checksum=True), True)
    add("inf-weight-checksum-recomputed", with_data(poke(mid, inf), True), True)
    add("-inf-bias-checksum-recomputed", with_data(poke(len(data) - 4, struct.pack("<f", -math.inf)), True), True)
    add("all-nan-checksum-recomputed", with_data(nan * (len(data) // 4), True), True)
    add("huge-weights-checksum-recomputed", with_data(struct.pack("<f", 3e38) * (len(data) // 4), True), None)
    add("no-checksum-valid", with_data(data, False, drop_checksum=True), False)
    add("checksum-malformed", with_data(data, False, new_meta=dict(meta, checksum="crc32:xyz")), True)
    add("checksum-other-algo", with_data(data, False, new_meta=dict(meta, checksum="md5:00")), True)
    add("unknown-metadata-key", with_data(data, True, new_meta=dict(meta, checksun="x")), True)
    add("provenance-key-added", with_data(data, True, new_meta=dict(meta, **{"provenance.x": "y"})), False)
    if "config" in meta:
        cfg = json.loads(meta["config"])
        for label, change in (("actions=2", {"actions": 2}), ("actions=100", {"actions": 100}),
                              ("head=1e12", {"head_widths": [10**12]}), ("image_height=0", {"image_height": 0}),
                              ("image=32", {"image_height": 32, "image_width": 32}),
                              ("lidar_rays=21", {"lidar_rays": 21})):
            add(f"config-{label}", with_data(data, True, new_meta=dict(meta, config=json.dumps(dict(cfg, **change)))),
                True)
        add("config-not-json", with_data(data, True, new_meta=dict(meta, config="{{{")), True)
    if "normalization" in meta:
        norm = json.loads(meta["normalization"])
        bad = {k: (0.0 if isinstance(v, (int, float)) else v) for k, v in norm.items()} if isinstance(norm, dict) else 0
        add("normalization-zero", with_data(data, True, new_meta=dict(meta, normalization=json.dumps(bad))), True)
        add("normalization-not-json", with_data(data, True, new_meta=dict(meta, normalization="x")), True)
    for key in ("format", "config", "normalization"):
        m2 = dict(meta)
        m2.pop(key, None)
        add(f"no-{key}", with_data(data, True, new_meta=m2), True)
    add("format-other", with_data(data, True, new_meta=dict(meta, format="cavenav-policy/999")), True)
    h2 = json.loads(json.dumps(header))
    h2.pop(tensors[0])
    add("tensor-missing", with_data(data, True, new_header=h2), True)
    h2 = json.loads(json.dumps(header))
    h2[biggest]["shape"] = [1] + h2[biggest]["shape"][1:]
    add("tensor-shape-wrong", with_data(data, True, new_header=h2), True)
    h2 = json.loads(json.dumps(header))
    h2[biggest]["dtype"] = "F16"
    add("tensor-dtype-f16", with_data(data, True, new_header=h2), True)
    h2 = json.loads(json.dumps(header))
    h2[biggest]["data_offsets"] = [s0, e0 + 10**12]
    add("tensor-offsets-past-end", with_data(data, True, new_header=h2), True)
    h2 = json.loads(json.dumps(header))
    h2["extra.weight"] = {"dtype": "F32", "shape": [1], "data_offsets": [len(data), len(data) + 4]}
    add("tensor-extra", with_data(data + b"\0" * 4, True, new_header=h2), True)
    cases = []
    heavy = {"data-flip-low-bit-middle", "nan-weight-checksum-recomputed", "nan-weight-no-checksum",
             "inf-weight-checksum-recomputed", "truncated-data-half", "config-actions=2"}
    for name, content, expect in variants:
        path = make_input(d / name / "model.safetensors", content)
        names = names_for(path)[:1] + [f"{name}/model.safetensors"]
        small = ctx.bases.small
        cases.append(Case("checkpoint", f"eval/{name}", ["eval", "--driver", "policy", "--model", path, "--suite",
                                                         "random", "--episodes", 1, "--envs", 1, "--preset", small],
                          names, expect))
        if name in heavy or name == "valid":
            cases += [
                Case("checkpoint", f"render/{name}", ["render", "--driver", "policy", "--model", path, "--suite",
                                                      "random", "--steps", 3, "--out", "frames", "--preset", small],
                     names, expect),
                Case("checkpoint", f"collect/{name}", ["collect", "--driver", "policy", "--model", path, "--suite",
                                                       "random", "--episodes", 1, "--envs", 1, "--preset", small,
                                                       "--out", "data"], names, expect),
                Case("checkpoint", f"teleop/{name}", ["teleop", "--headless", "--driver", "expert", "--model", path,
                                                      "--suite", "random", "--episodes", 1, "--preset", small,
                                                      "--data", "data"], names, expect),
                Case("checkpoint", f"train-init/{name}", ["train", "--data", ctx.bases.data, "--init", path,
                                                          "--epochs", 1, "--batch", 64, "--out", "m.safetensors"],
                     names, expect),
            ]
    for name, content in (("directory", lambda p: p.mkdir()), ("missing", lambda p: None)):
        path = make_input(d / name / "model.safetensors", content)
        cases.append(Case("checkpoint", f"eval/{name}", ["eval", "--driver", "policy", "--model", path, "--suite",
                                                         "random", "--episodes", 1, "--envs", 1, "--preset",
                                                         ctx.bases.small], names_for(path)[:1], True))
    return cases


# --------------------------------------------------------------------------------------------
# Datasets


def gen_dataset(ctx):
    if not ctx.bases.ok.get("data"):
        return skipped(ctx, "dataset", "no base dataset")
    src = ctx.bases.data
    index = (src / "meta/episodes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in index]
    info = json.loads((src / "meta/info.json").read_text())
    chunk0 = src / records[0]["chunk"]
    c0 = chunk0.read_bytes()
    d = ctx.inputs / "dataset"
    variants = []

    def variant(name, expect, edit, append=True):
        variants.append((name, expect, edit, append))

    def set_index(lines):
        def edit(root):
            (root / "meta/episodes.jsonl").write_text("".join(line + "\n" for line in lines))
        return edit

    def rec_edit(i, **change):
        recs = [dict(r) for r in records]
        recs[i].update(change)
        return set_index([json.dumps(r, separators=(",", ":")) for r in recs])

    def set_info(obj):
        def edit(root):
            write(root / "meta/info.json", json.dumps(obj) if not isinstance(obj, (bytes, str)) else obj)
        return edit

    def set_chunk(content, fix_index=False):
        def edit(root):
            write(root / records[0]["chunk"], content)
            if fix_index:
                recs = [dict(r) for r in records]
                recs[0]["checksum"] = crc_file_bytes(content)
                (root / "meta/episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
        return edit

    def remove(rel):
        def edit(root):
            p = root / rel
            shutil.rmtree(p) if p.is_dir() else p.unlink()
        return edit

    variant("valid", False, lambda root: None)
    variant("no-info", True, remove("meta/info.json"))
    variant("info-empty", True, set_info(""))
    variant("info-garbage", True, set_info(bytes(random.Random(ctx.seed + 5).randrange(256) for _ in range(500))))
    variant("info-schema-999", True, set_info(dict(info, schema_version=999)))
    variant("info-schema-0", True, set_info(dict(info, schema_version=0)))
    variant("info-fps-neg", None, set_info(dict(info, fps=-1)))
    variant("info-fps-1e39", None, set_info(dict(info, fps=1e39)))
    variant("info-no-observations", True, set_info({k: v for k, v in info.items() if k != "observations"}))
    variant("info-observations-empty", True, set_info(dict(info, observations=[])))
    if info.get("observations"):
        for label, change in (("shape-1e12", {"shape": [10**12]}), ("shape-0", {"shape": [0]}),
                              ("shape-2^40x2^40", {"shape": [2**40, 2**40]}), ("dtype-bogus", {"dtype": "q7"}),
                              ("name-action", {"name": "action"})):
            obs = [dict(o) for o in info["observations"]]
            obs[-1].update(change)
            variant(f"info-obs-{label}", True, set_info(dict(info, observations=obs)))
    variant("info-over-16MiB", True, set_info(json.dumps(info)[:-1] + ', "pad": "' + "x" * (17 << 20) + '"}'))
    variant("no-index", None, remove("meta/episodes.jsonl"))
    variant("index-empty", None, set_index([]))
    variant("index-garbage-line", True, set_index(index[:1] + ["{not json"] + index[1:]))
    variant("index-last-line-cut", None, lambda root: (root / "meta/episodes.jsonl").write_text(
        "".join(line + "\n" for line in index[:-1]) + index[-1][: len(index[-1]) // 2]))
    variant("index-duplicate-line", True, set_index(index + index[:1]))
    variant("index-reversed", None, set_index(index[::-1]))
    variant("index-gap", None, set_index(index[1:]))
    variant("index-points-to-missing-chunk", True, rec_edit(0, episode_index=99, chunk=records[0]["chunk"].replace(
        "000000", "000099")))
    variant("index-chunk-name-wrong", True, rec_edit(0, chunk="data/../meta/info.json"))
    variant("index-length-0", True, rec_edit(0, length=0))
    variant("index-length-2^40", True, rec_edit(0, length=2**40))
    variant("index-length-plus-1", True, rec_edit(0, length=records[0]["length"] + 1))
    variant("index-length-minus-1", True, rec_edit(0, length=records[0]["length"] - 1))
    variant("index-length-neg", True, rec_edit(0, length=-1))
    variant("index-episode-2^63", True, rec_edit(0, episode_index=2**63))
    variant("index-episode-2^64", True, rec_edit(0, episode_index=2**64))
    variant("index-outcome-bogus", True, rec_edit(0, outcome="bogus"))
    variant("index-checksum-malformed", True, rec_edit(0, checksum="crc32:XYZ"))
    variant("index-checksum-wrong", True, rec_edit(0, checksum="crc32:00000000"))
    variant("index-1M-blank-lines", None, lambda root: (root / "meta/episodes.jsonl").write_text(
        "\n".join(index) + "\n" * 1_000_000))
    variant("chunk-missing", True, remove(records[0]["chunk"]))
    variant("chunk-empty", True, set_chunk(b""))
    variant("chunk-truncated-8", True, set_chunk(c0[:8]))
    variant("chunk-truncated-half", True, set_chunk(c0[: len(c0) // 2]))
    variant("chunk-truncated-last-byte", True, set_chunk(c0[:-1]))
    variant("chunk-data-byte-flipped", True, set_chunk(c0[:-100] + bytes([c0[-100] ^ 1]) + c0[-99:]))
    hl = struct.unpack("<Q", c0[:8])[0]
    variant("chunk-header-byte-flipped", True, set_chunk(c0[:8 + hl // 2] + bytes([c0[8 + hl // 2] ^ 0x20]) +
                                                         c0[8 + hl // 2 + 1:]))
    variant("chunk-header-len-2^63", True, set_chunk(struct.pack("<Q", 2**63) + c0[8:]))
    variant("chunk-garbage", True, set_chunk(bytes(random.Random(ctx.seed + 6).randrange(256) for _ in range(len(c0)))))
    variant("chunk-is-directory", True, lambda root: ((root / records[0]["chunk"]).unlink(),
                                                      (root / records[0]["chunk"]).mkdir()))
    if len(records) > 1:
        variant("chunk-swapped-with-next", True, lambda root: shutil.copyfile(src / records[1]["chunk"],
                                                                             root / records[0]["chunk"]))
    # Older datasets have no checksums: then a flipped byte is invisible, a truncation is not.
    no_sums = [json.dumps({k: v for k, v in r.items() if k != "checksum"}) for r in records]
    variant("no-checksums-valid", False, set_index(no_sums))

    def edit_nosum_flip(root):
        set_index(no_sums)(root)
        write(root / records[0]["chunk"], c0[:-100] + bytes([c0[-100] ^ 1]) + c0[-99:])
    variant("no-checksums-data-flipped", None, edit_nosum_flip)

    def edit_nosum_trunc(root):
        set_index(no_sums)(root)
        write(root / records[0]["chunk"], c0[: len(c0) // 2])
    variant("no-checksums-chunk-truncated", True, edit_nosum_trunc)
    # NaN in the lidar column, checksums recomputed: the data "verify" but are not numbers.
    try:
        ch, cd = st_split(c0)
        lid = next(k for k in ch if k != "__metadata__" and ch[k]["dtype"] == "F32")
        s, e = ch[lid]["data_offsets"]
        cd2 = cd[:s] + struct.pack("<f", math.nan) * ((e - s) // 4) + cd[e:]
        variant(f"chunk-{lid}-nan-checksum-recomputed", None, set_chunk(st_join(ch, cd2), fix_index=True))
        ch2 = json.loads(json.dumps(ch))
        ch2[lid]["shape"] = [ch2[lid]["shape"][0] * 2] + ch2[lid]["shape"][1:]
        variant("chunk-shape-lies-checksum-recomputed", True, set_chunk(st_join(ch2, cd), fix_index=True))
        for col in ("action", "frame_index"):
            if col in ch:
                s, e = ch[col]["data_offsets"]
                fill = b"\xff" * (e - s)
                variant(f"chunk-{col}-all-ff-checksum-recomputed", True,
                        set_chunk(st_join(ch, cd[:s] + fill + cd[e:]), fix_index=True))
    except (ValueError, KeyError, StopIteration, json.JSONDecodeError):
        pass
    variant("stale-temp-file", False, lambda root: write(root / "data/.tmp-chunk-000007.safetensors", b"x" * 1000))
    variant("empty-dir", True, lambda root: (shutil.rmtree(root), root.mkdir()))
    variant("is-a-file", True, lambda root: (shutil.rmtree(root), write(root, b"not a dataset")))
    variant("missing", True, lambda root: shutil.rmtree(root))

    cases = []
    for name, expect, edit, append in variants:
        root = d / name / "data"
        if root.exists() or root.is_symlink():
            shutil.rmtree(root) if root.is_dir() else root.unlink()
        shutil.copytree(src, root)
        edit(root)
        names = names_for(root)[:1] + [f"{name}/data"]
        out = "model.safetensors"
        # A damaged chunk may be skipped, with a warning that names it; a dataset that is
        # not one (no info, a bad index) must be refused.
        episode_level = name.startswith("chunk-") or name in (
            "index-points-to-missing-chunk", "index-length-plus-1", "index-length-minus-1", "index-checksum-wrong",
            "no-checksums-chunk-truncated")
        train_expect = "warn" if expect is True and episode_level else expect
        cases.append(Case("dataset", f"train/{name}", ["train", "--data", root, "--model-config", ctx.bases.tiny,
                                                       "--epochs", 1, "--batch", 64, "--out", out], names, train_expect,
                          followup=eval_written(ctx, "dataset", f"train/{name}", out)))
        if append:
            # Appending writes into the dataset: run it on a copy made just before.
            def prep(wd, root=root):
                dst = wd / "data"
                if root.is_dir():
                    shutil.copytree(root, dst, symlinks=True)
                elif root.exists():
                    shutil.copyfile(root, dst)
            app_expect = None if expect else False
            cases.append(Case("dataset", f"collect-append/{name}", ["collect", "--suite", "random", "--episodes", 1,
                                                                   "--envs", 1, "--preset", ctx.bases.small,
                                                                   "--out", "data"],
                              ["data", "--out"], app_expect, prepare=prep,
                              check=check_stale_temp if name == "stale-temp-file" else None))
    valid = d / "valid" / "data"
    cases.append(Case("dataset", "train/same-data-twice", ["train", "--data", valid, "--data", valid,
                                                           "--model-config", ctx.bases.tiny, "--epochs", 1,
                                                           "--batch", 64, "--out", "m.safetensors"],
                      names_for(valid)[:1] + ["--data"], True,
                      note="issue 25: trains on its own validation episodes"))
    cases.append(Case("dataset", "train/same-data-two-spellings",
                      ["train", "--data", valid, "--data", str(valid) + "/../data", "--model-config", ctx.bases.tiny,
                       "--epochs", 1, "--batch", 64, "--out", "m.safetensors"],
                      names_for(valid)[:1] + ["--data"], True))
    lock_src = d / "valid" / "data" / "meta" / "episodes.jsonl"
    cases.append(Case("dataset", "collect-append/locked-by-another-writer",
                      ["collect", "--suite", "random", "--episodes", 1, "--envs", 1, "--preset", ctx.bases.small,
                       "--out", valid], names_for(valid)[:1], True, lock=lock_src,
                      note="this script holds flock() on meta/episodes.jsonl during the run"))
    return cases


def check_stale_temp(wd, rc, klass):
    left = list((wd / "data" / "data").glob(".tmp-*"))
    if rc == 0 and left:
        return "unclear", f"stale temporary files left after a successful append: {[p.name for p in left]}"
    return None


# --------------------------------------------------------------------------------------------
# Teleop traces


def gen_trace(ctx):
    d = ctx.inputs / "trace"
    small = str(ctx.bases.small)
    session = {"preset": small, "suite": "random", "seed": 1000, "episodes": 1, "model": None, "train_seed": 0,
               "learning_rate": 0.01}
    hdr = lambda **kw: json.dumps({"format": "cavenav-teleop-trace", "version": 1, "session": dict(session, **kw)})
    ev = lambda tick, event: json.dumps({"tick": tick, "event": event})
    key = lambda k, p=True: {"type": "key", "key": k, "pressed": p}
    quit_at = 200
    events = [ev(0, key("r")), ev(1, key("w")), ev(40, key("w", False)), ev(41, key("d")), ev(60, key("d", False)),
              ev(61, key("w")), ev(quit_at, key("escape"))]
    crafted = [hdr()] + events
    v = []
    add = lambda name, lines, expect, raw=None: v.append((name, raw if raw is not None else "\n".join(lines) + "\n",
                                                          expect))
    if ctx.bases.ok.get("trace"):
        base = ctx.bases.trace.read_text()
        add("expert-trace-valid", None, False, raw=base)
        for frac in (0.25, 0.5, 0.9):
            add(f"expert-trace-truncated-{frac}", None, True, raw=base[: int(len(base) * frac)])
        add("expert-trace-last-line-dropped", None, True, raw="".join(base.splitlines(True)[:-1]))
    add("crafted-valid", crafted, False)
    add("empty", [], True, raw="")
    add("garbage", [], True, raw=bytes(random.Random(ctx.seed + 7).randrange(256) for _ in range(800)))
    add("header-only", [hdr()], True)
    add("no-quit", [hdr()] + events[:-1], True)
    add("truncated-mid-line", None, True, raw="\n".join(crafted)[:-7])
    add("format-other", [json.dumps({"format": "x", "version": 1, "session": session})] + events, True)
    add("version-2", [json.dumps({"format": "cavenav-teleop-trace", "version": 2, "session": session})] + events, True)
    for label, change in (("episodes=0", {"episodes": 0}), ("episodes=1e6+1", {"episodes": 1_000_001}),
                          ("episodes=2^64", {"episodes": 2**64}), ("episodes=null", {"episodes": None}),
                          ("lr=-1", {"learning_rate": -1}), ("lr=0", {"learning_rate": 0}),
                          ("lr=1e39", {"learning_rate": 1e39}), ("seed=2^64-1", {"seed": 2**64 - 1}),
                          ("preset-missing", {"preset": str(d / "no-such.toml")}), ("preset-bogus", {"preset": "bogus"}),
                          ("suite-bogus", {"suite": "bogus"}), ("suite-missing-map", {"suite": str(d / "none.txt")}),
                          ("suite-bad-map", {"suite": str(write(d / "bad-map.txt", "S\n"))}),
                          ("model-missing", {"model": str(d / "none.safetensors")}),
                          ("model-garbage", {"model": str(write(d / "garbage.safetensors", b"\0" * 64))}),
                          ("unknown-field", {"bogus": 1})):
        expect = None if label in ("episodes=null", "seed=2^64-1") else True
        add(f"header-{label}", [hdr(**change)] + events, expect)
    add("header-not-json", ["{"] + events, True)
    add("tick-1e7-quit", [hdr()] + events[:-1] + [ev(10_000_000, key("escape"))], None)
    add("tick-1e7+1", [hdr()] + events[:-1] + [ev(10_000_001, key("escape"))], True)
    add("tick-2^63", [hdr()] + events[:-1] + [ev(2**63, key("escape"))], True)
    add("tick-2^64", [hdr()] + events[:-1] + [ev(2**64, key("escape"))], True)
    add("tick-negative", [hdr(), ev(-1, key("r"))] + events[1:], True)
    add("ticks-decrease", [hdr(), ev(50, key("r")), ev(10, key("w"))] + events[2:], True)
    add("event-after-quit", crafted + [ev(quit_at + 5, key("w"))], True)
    add("event-same-tick-after-quit", crafted + [ev(quit_at, key("w"))], None)
    add("two-quits", crafted + [ev(quit_at, {"type": "quit"})], None)
    add("quit-event", [hdr()] + events[:-1] + [ev(quit_at, {"type": "quit"})], False)
    add("training-done-without-press", [hdr()] + events[:-1] + [ev(100, {"type": "training_done", "round": 1}),
                                                                events[-1]], True)
    add("training-round-2-first", [hdr()] + events[:-1] + [ev(90, key("e")), ev(91, key("e", False)),
                                                           ev(100, {"type": "training_done", "round": 2}),
                                                           events[-1]], True)
    add("training-round-2^32", [hdr()] + events[:-1] + [ev(100, {"type": "training_done", "round": 2**32}),
                                                        events[-1]], True)
    add("unknown-event-type", [hdr(), ev(0, {"type": "teleport"})] + events, True)
    add("unknown-key", [hdr(), ev(0, key("q"))] + events, True)
    add("event-extra-field", [hdr(), ev(0, dict(key("w"), extra=1))] + events, True)
    add("pad-axis-1e30", [hdr(), ev(0, {"type": "pad_connected", "pad": 0, "name": "p"}),
                          ev(1, {"type": "pad_axis", "pad": 0, "axis": "left_stick_y", "value": 1e30})] + events, None)
    add("pad-axis-1e39", [hdr(), ev(0, {"type": "pad_axis", "pad": 0, "axis": "left_stick_y", "value": 1e39})]
        + events, True)
    add("pad-2^32", [hdr(), ev(0, {"type": "pad_connected", "pad": 2**32, "name": "p"})] + events, True)
    add("pad-never-connected", [hdr(), ev(1, {"type": "pad_button", "pad": 7, "button": "south", "pressed": True})]
        + events, None)
    add("line-over-64KiB", [hdr(), ev(0, {"type": "pad_connected", "pad": 0, "name": "n" * 70_000})] + events, True)
    add("100k-events-one-tick", [hdr()] + [ev(5, key("w", i % 2 == 0)) for i in range(100_000)] + events[-1:], None)
    add("blank-lines", [hdr(), ""] + events + ["", ""], None)
    cases = []
    for name, content, expect in v:
        path = make_input(d / f"{name}.jsonl", content)
        # A header that points at a missing or bad file is named by that file too.
        referenced = [x for x in (str(d / "no-such.toml"), str(d / "none.txt"), str(d / "bad-map.txt"),
                                  str(d / "none.safetensors"), str(d / "garbage.safetensors")) if x in str(content)]
        cases.append(Case("trace", name, ["teleop", "--headless", "--trace", path, "--data", "data"],
                          names_for(path) + referenced,
                          expect, note="a replay steps through every tick to the last event's" if "1e7" in name else ""))
    for name, content in (("directory", lambda p: p.mkdir()), ("missing", lambda p: None)):
        path = make_input(d / f"{name}.jsonl", content)
        cases.append(Case("trace", name, ["teleop", "--headless", "--trace", path, "--data", "data"],
                          names_for(path), True))
    return cases


# --------------------------------------------------------------------------------------------
# Reports


def numeric_paths(obj, path=()):
    if isinstance(obj, bool):
        return
    if isinstance(obj, (int, float)):
        yield path
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from numeric_paths(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from numeric_paths(v, path + (i,))


def set_path(obj, path, value):
    obj = json.loads(json.dumps(obj))
    cur = obj
    for p in path[:-1]:
        cur = cur[p]
    cur[path[-1]] = value
    return obj


def gen_report(ctx):
    if not (ctx.bases.ok.get("report") and ctx.bases.ok.get("shard0") and ctx.bases.ok.get("shard1")):
        return skipped(ctx, "report", "no base reports")
    full = json.loads(ctx.bases.report.read_text())
    s0 = json.loads(ctx.bases.shards[0].read_text())
    s1 = ctx.bases.shards[1]
    d = ctx.inputs / "report"
    cases = []
    seen = set()
    edits = []
    for p in numeric_paths(full):
        pattern = tuple("*" if isinstance(x, int) else x for x in p)
        if pattern in seen:
            continue
        seen.add(pattern)
        edits.append(p)
    for p in edits:
        label = ".".join(str(x) for x in p)
        for vlabel, value in (("-1", -1), ("1e20", 10**20), ("7.5", 7.5)):
            obj = set_path(full, p, value)
            same = obj == full
            path = write(d / "compare" / f"{label}={vlabel}.json", json.dumps(obj, indent=1))
            cases.append(Case("report", f"compare/{label}={vlabel}", ["report", "compare", path, ctx.bases.report],
                              names_for(path), None if same or label in ("seed",) else True))
        if p and p[0] == "suites":
            obj = set_path(s0, p, -1) if _has_path(s0, p) else None
            if obj is not None:
                path = write(d / "merge" / f"{label}=-1.json", json.dumps(obj, indent=1))
                cases.append(Case("report", f"merge/{label}=-1", ["report", "merge", path, s1, "--out", "m.json"],
                                  names_for(path), True))
    targeted = []
    if full.get("suites"):
        su = full["suites"][0]
        targeted += [
            ("success-7.5", set_path(full, ("suites", 0, "success_rate"), 7.5)),
            ("success--1", set_path(full, ("suites", 0, "success_rate"), -1.0)),
            ("ci-reversed", set_path(full, ("suites", 0, "ci95"), [1.0, 0.0])),
            ("ci-outside-0-1", set_path(full, ("suites", 0, "ci95"), [-0.5, 1.5])),
            ("max_steps-0", set_path(full, ("suites", 0, "max_steps"), 0)),
            ("name-changed", set_path(full, ("suites", 0, "name"), "other")),
            ("results-emptied", set_path(full, ("suites", 0, "results"), [])),
            ("results-doubled", set_path(full, ("suites", 0, "results"), full["suites"][0]["results"] * 2)),
            ("episodes-0", set_path(full, ("episodes",), 0)),
            ("episodes-2^64", set_path(full, ("episodes",), 2**64)),
            ("schema-999", set_path(full, ("schema",), 999)),
            ("suites-empty", set_path(full, ("suites",), [])),
            ("shard-5/2", dict(full, shard={"index": 5, "count": 2})),
            ("shard-0/0", dict(full, shard={"index": 0, "count": 0})),
            ("summary-goal-plus-1", set_path(full, ("suites", 0, "outcomes", "goal"),
                                             su.get("outcomes", {}).get("goal", 0) + 1)),
            ("unknown-field", dict(full, bogus=1)),  # ignored: a newer version's field
            ("driver-empty", dict(full, driver="")),
        ]
        if full["suites"][0]["results"]:
            r0 = full["suites"][0]["results"][0]
            for k, val in (("steps", 10**9), ("distance", -1.0), ("episode", 10**6), ("outcome", "bogus")):
                if k in r0:
                    targeted.append((f"result-{k}={val}", set_path(full, ("suites", 0, "results", 0, k), val)))
    for name, obj in targeted:
        path = write(d / "targeted" / f"{name}.json", json.dumps(obj, indent=1))
        cases.append(Case("report", f"compare/{name}", ["report", "compare", path], names_for(path),
                          None if name in ("driver-empty", "name-changed", "unknown-field") else True))
        cases.append(Case("report", f"merge-with-shard1/{name}", ["report", "merge", path, s1, "--out", "m.json"],
                          names_for(path) + names_for(s1), True))
    raw = ctx.bases.report.read_text()
    for name, content in (("empty", ""), ("garbage", "\0\1\2 not json"), ("truncated", raw[: len(raw) // 2]),
                          ("array", "[]"), ("nan-literal", raw.replace('"seed": 0', '"seed": NaN', 1)),
                          ("huge-nesting", "[" * 100_000 + "]" * 100_000)):
        path = write(d / "raw" / f"{name}.json", content)
        cases.append(Case("report", f"compare/{name}", ["report", "compare", path], names_for(path), True))
    s0p = ctx.bases.shards[0]
    other = write(d / "merge" / "other-seed-shard1.json",
                  json.dumps(dict(json.loads(s1.read_text()), seed=12345), indent=1))
    for name, files, expect in (("valid", [s0p, s1], False), ("same-shard-twice", [s0p, s0p], True),
                                ("one-shard-missing", [s0p], True), ("whole-plus-shard", [ctx.bases.report, s1], True),
                                ("shards-of-two-runs", [s0p, other], True)):
        cases.append(Case("report", f"merge/{name}", ["report", "merge", *files, "--out", "m.json"],
                          [str(f) for f in files] + [os.path.basename(str(f)) for f in files], expect))
    cases.append(Case("report", "merge/out-is-directory", ["report", "merge", s0p, s1, "--out", "/tmp"], ["/tmp", "--out"],
                      True))
    cases.append(Case("report", "compare/missing", ["report", "compare", d / "none.json"],
                      names_for(d / "none.json"), True))
    return cases


def _has_path(obj, path):
    try:
        for p in path:
            obj = obj[p]
        return True
    except (KeyError, IndexError, TypeError):
        return False


# --------------------------------------------------------------------------------------------
# Flags


BAD_NUMBERS = [("0", "0"), ("-1", "-1"), ("1e10", str(10**10)), ("1e20", str(10**20)), ("nan", "NaN"),
               ("empty", ""), ("word", "abc")]


def gen_flag(ctx):
    small = str(ctx.bases.small)
    data = str(ctx.bases.data)
    model = str(ctx.bases.model)
    base = {
        "eval": ["eval", "--suite", "random", "--episodes", "1", "--envs", "1", "--preset", small],
        "collect": ["collect", "--suite", "random", "--episodes", "1", "--envs", "1", "--preset", small, "--out", "d"],
        "train": ["train", "--data", data, "--model-config", str(ctx.bases.tiny), "--epochs", "1", "--batch", "64",
                  "--out", "m.safetensors"],
        "render": ["render", "--suite", "random", "--steps", "3", "--preset", small, "--out", "frames"],
        "bench": ["bench", "--envs", "1", "--agent-steps", "100", "--preset", small],
        "teleop": ["teleop", "--headless", "--driver", "expert", "--episodes", "1", "--preset", small, "--data", "d"],
        "map": ["map", "--out", "m.txt"],
    }
    cases = []

    def flag_case(cmd, flag, value, expect=None, label=None, extra=(), note="", names=()):
        args = list(base[cmd])
        if value is None:
            args.append(flag)
        elif flag in args:
            i = args.index(flag)
            args[i + 1:i + 2] = [value]
        elif flag == "--threads":
            args = ["--threads", value] + args
        else:
            args += [flag, value]
        args += list(extra)
        needs_data = cmd == "train" and not ctx.bases.ok.get("data")
        if needs_data:
            return
        named = [flag, *names]
        if value and len(value) >= 4 and ("/" in value or "." in value) and not value.replace(".", "").isdigit():
            named.append(value)
        cases.append(Case("flag", f"{cmd} {flag} {label or value}", args, named, expect, note,
                          followup=eval_written(ctx, "flag", f"{cmd} {flag} {label or value}", "m.safetensors")
                          if cmd == "train" else None))

    for cmd, flags in (("eval", ["--episodes", "--envs", "--seed"]), ("collect", ["--episodes", "--envs", "--seed"]),
                       ("train", ["--epochs", "--batch", "--seed", "--epoch-samples"]),
                       ("render", ["--steps", "--every", "--episode", "--seed", "--scale", "--cell-px"]),
                       ("bench", ["--envs", "--agent-steps"]), ("teleop", ["--episodes", "--seed", "--train-seed"]),
                       ("map", ["--seed"])):
        for flag in flags:
            for label, value in BAD_NUMBERS:
                seedlike = flag in ("--seed", "--train-seed", "--episode")
                valid = seedlike and label in ("0", "1e10")
                expect = False if valid else (None if label in ("0",) else True)
                if flag in ("--episode", "--epoch-samples") and label == "1e10":
                    expect = None
                note = ""
                if cmd == "bench" and flag == "--agent-steps" and label == "1e10":
                    expect, note = None, "10^10 is inside the flag's range (1..=10^10)"
                flag_case(cmd, flag, value, expect, label, note=note)
    for label, value in (("0", "0"), ("-1", "-1"), ("1025", "1025"), ("1e10", str(10**10)), ("nan", "NaN"),
                         ("empty", ""), ("word", "abc")):
        flag_case("eval", "--threads", value, True, label)
    flag_case("eval", "--threads", "1024", False, "1024-max")
    flag_case("eval", "--envs", "65536", None, "65536-max")
    flag_case("eval", "--envs", "65537", True)
    flag_case("eval", "--episodes", "100000001", True)
    flag_case("eval", "--seed", str(2**64 - 1), False, "u64max")
    for shard in ("0/2", "1/1", "2/2", "0/0", "-1/2", "1/-2", "a", "", "1/2/3", f"1/{10**25}", f"0/{10**18}",
                  "NaN/2", " 0/2"):
        valid = shard in ("0/2", "1/1", f"0/{10**18}")
        flag_case("eval", "--shard", shard, False if valid else (None if shard == " 0/2" else True), shard or "empty")
    for suite in ("", "bogus", "random,random", ",", "random,,caves"):
        flag_case("eval", "--suite", suite, None if suite in ("random,,caves",) else True, suite or "empty")
    flag_case("eval", "--json", "/tmp", True, "directory")
    flag_case("eval", "--json", "no/such/dir/r.json", None, "missing-dir", note="creating the folders is fine")
    flag_case("eval", "--report", "/dev/null", True, "a-file")
    flag_case("eval", "--sensors", "bogus", True)
    flag_case("eval", "--sensors", "gpu", None, note="no GPU here: an error is the documented outcome")
    flag_case("eval", "--driver", "policy", True, "policy-without-model", names=["--model"])
    flag_case("eval", "--nudge-oscillation", None, True, "with-expert")
    for label, value in (("nan", "NaN"), ("-1", "-1"), ("2", "2"), ("inf", "inf"), ("empty", ""), ("1e-45", "1e-45")):
        flag_case("collect", "--noise", value, None if label == "1e-45" else True, label)
    flag_case("collect", "--out", "/dev/null", True, "a-device")
    flag_case("collect", "--out", "", True, "empty")
    for label, value in (("0", "0"), ("-1", "-1"), ("nan", "NaN"), ("inf", "inf"), ("1e30", "1e30"),
                         ("1e-45", "1e-45"), ("empty", "")):
        flag_case("train", "--lr", value, None if label in ("1e30", "1e-45") else True, label,
                  note="an lr this large may write non-finite weights" if label == "1e30" else "")
    for label, value in (("1", "1"), ("-0.1", "-0.1"), ("nan", "NaN"), ("0.99999", "0.99999"), ("0", "0")):
        flag_case("train", "--val", value, None if label in ("0", "0.99999") else True, label)
    for label, value in (("nan", "NaN,1,1"), ("neg", "-1,1,1"), ("zeros", "0,0,0"), ("two", "1,2"),
                         ("1e39", "1e39,1,1"), ("inf", "inf,1,1"), ("empty", ""), ("four", "1,1,1,1")):
        flag_case("train", "--class-weights", value, True, label)
    flag_case("train", "--batch", "65537", True)
    flag_case("train", "--lr-schedule", "bogus", True)
    flag_case("train", "--out", "/tmp", True, "directory")
    flag_case("train", "--out", "no/such/dir/m.safetensors", None, "missing-dir", note="creating the folders is fine")
    flag_case("train", "--init", "/nonexistent.safetensors", True, "missing")
    flag_case("render", "--episode", str(2**64 - 1), None, "u64max")
    flag_case("render", "--scale", "65", True)
    flag_case("render", "--cell-px", "65", True)
    flag_case("render", "--steps", "10000001", True)
    flag_case("render", "--out", "/dev/null", True, "a-device")
    flag_case("bench", "--envs", "1,,2", True, "empty-item")
    flag_case("bench", "--envs", "65537", True)
    flag_case("bench", "--agent-steps", str(10**10 + 1), True, "1e10+1")
    flag_case("bench", "--json", "/tmp", True, "directory")
    for label, value in (("nan", "NaN"), ("0", "0"), ("-1", "-1"), ("inf", "inf")):
        flag_case("teleop", "--lr", value, True, label)
    flag_case("teleop", "--episodes", "1000001", True, "1e6+1")
    flag_case("map", "--generator", "bogus", True)
    flag_case("map", "--out", "m.bmp", True, "bmp")
    flag_case("map", "--out", "", True, "empty")
    flag_case("map", "--from", "/nonexistent.txt", True, "missing")
    cases.append(Case("flag", "eval -vvvvvvvv", ["-vvvvvvvv"] + base["eval"], ["-v"], False))
    cases.append(Case("flag", "unknown subcommand", ["bogus"], ["bogus"], True))
    cases.append(Case("flag", "unknown flag", ["eval", "--bogus"], ["--bogus"], True))
    cases.append(Case("flag", "no arguments", [], ["Usage", "usage"], True))
    if ctx.bases.ok.get("model"):
        cases.append(Case("flag", "eval --model with expert", base["eval"] + ["--model", model], ["--model"], None))
    cases += pipeline_cases(ctx)
    return cases


def pipeline_cases(ctx):
    """`pipeline --out DIR` with one bad flag each: it must refuse before touching DIR, where a
    file of the user's waits in DIR/data."""
    cases = []
    small = str(ctx.bases.small)
    bad = [("--epochs", "0"), ("--batch", "0"), ("--lr", "NaN"), ("--lr", "-1"), ("--noise", "2"),
           ("--dagger-rounds", "1001"), ("--dagger-samples", str(10**20)), ("--dagger-lr", "NaN"),
           ("--dagger-epochs", "0"), ("--select-episodes", str(10**7)), ("--demos", ""), ("--demos", "bogus=1"),
           ("--demos", "random=x"), ("--demos", f"random={10**25}"), ("--rollouts", "random=-1"),
           ("--model-config", "bogus"), ("--preset", "bogus"), ("--suite", "bogus"), ("--episodes", "0"),
           ("--envs", "0"), ("--threads", "0"), ("--class-weights", "1,1,1")]
    for flag, value in bad:
        def prep(wd):
            write(wd / "run" / "data" / "keep-me.txt", "a file of the user's\n")
            write(wd / "run" / "notes.txt", "a file of the user's\n")

        def check(wd, rc, klass):
            gone = [p for p in ("run/data/keep-me.txt", "run/notes.txt") if not (wd / p).exists()]
            if gone:
                return "data-loss", f"deleted {gone}"
            return None
        args = ["pipeline", "--out", "run", "--preset", small, "--demos", "random=1", "--rollouts", "random=1",
                "--episodes", "1", "--epochs", "1", "--dagger-rounds", "1", "--envs", "1"]
        if flag == "--threads":
            args = ["--threads", value] + args
        elif flag in args:
            i = args.index(flag)
            args[i + 1] = value
        else:
            args += [flag, value]
        cases.append(Case("flag", f"pipeline {flag} {value or 'empty'}", args, [flag], True, prepare=prep, check=check,
                          note="DIR/data/keep-me.txt must survive"))
    return cases


# --------------------------------------------------------------------------------------------
# The same map through different paths


def gen_paths(ctx):
    d = ctx.inputs / "paths"
    a = write(d / "maps" / "a.txt", HEADER + room(g=None, w=30, h=20))
    (d / "x").mkdir(parents=True, exist_ok=True)
    copy = write(d / "elsewhere" / "a.txt", a.read_bytes())
    renamed = write(d / "elsewhere" / "b.txt", a.read_bytes())
    crlf = write(d / "elsewhere" / "crlf" / "a.txt", a.read_bytes().replace(b"\n", b"\r\n"))
    spellings = [("plain", str(a)), ("dotdot", str(d / "x" / ".." / "maps" / "a.txt")),
                 ("dot-slashes", str(d) + "/./maps//a.txt"), ("copy", str(copy)), ("renamed", str(renamed)),
                 ("crlf-copy", str(crlf))]
    outputs = {}
    cases = []
    for label, path in spellings:
        def check(wd, rc, klass, label=label):
            if rc != 0:
                return None
            try:
                report = json.loads((wd / "r.json").read_text())
            except (OSError, ValueError) as e:
                return "mismatch", f"no report: {e}"
            results = [s.get("results") for s in report.get("suites", [])]
            outputs[label] = (results, (wd / "r.json").read_bytes())
            ref = outputs.get("plain")
            if ref is None or label == "plain":
                return None
            if ref[0] != results:
                return "mismatch", f"episode results differ from the plain path's"
            if label in ("dotdot", "dot-slashes", "copy") and ref[1] != outputs[label][1]:
                return "mismatch", "same file name, but the report JSON is not byte-identical"
            return None
        cases.append(Case("paths", label, ["eval", "--suite", path, "--episodes", 6, "--envs", 2, "--preset",
                                           ctx.bases.mappreset, "--json", "r.json"], names_for(path), False,
                          check=check, note=f"--suite {path}"))
    return cases


# --------------------------------------------------------------------------------------------


def skipped(ctx, kind, why):
    print(f"   skipping kind {kind}: {why}", file=sys.stderr)
    ctx.skipped.append(f"{kind}: {why}")
    return []


class Ctx:
    pass


def spread(cases, n):
    if n is None or len(cases) <= n:
        return cases
    step = len(cases) / n
    return [cases[int(i * step)] for i in range(n)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", default=str(Path(__file__).resolve().parent.parent / "target/release/cavenav"), help="the cavenav binary (default: %(default)s)")
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "cavenav-sweep"), help="folder for inputs, runs and results.json (default: %(default)s)")
    ap.add_argument("--kinds", default=",".join(KINDS), help=f"comma-separated, of: {','.join(KINDS)}")
    ap.add_argument("--limit", type=int, default=None, help="at most N cases of each kind (evenly spread)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds before a run counts as a hang (default 60)")
    ap.add_argument("--mem-gb", type=float, default=8.0, help="address-space limit of each run, GiB (0: none)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random garbage inputs")
    ap.add_argument("--keep", action="store_true", help="keep an existing OUT (default: cleared first)")
    args = ap.parse_args()
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        ap.error(f"unknown kinds {unknown}; choose from {KINDS}")
    if not (shutil.which(args.bin) or Path(args.bin).is_file()):
        ap.error(f"--bin {args.bin}: no such program")
    out = Path(args.out)
    if out.exists() and not args.keep:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    runner = Runner(args)
    ctx = Ctx()
    ctx.runner, ctx.seed, ctx.inputs, ctx.skipped = runner, args.seed, runner.out / "inputs", []
    ctx.bases = Bases(runner)
    print(f"sweep of {runner.bin} into {runner.out}: kinds {','.join(kinds)}", flush=True)
    ctx.bases.make()
    generators = {k: globals()[f"gen_{k}"] for k in KINDS}
    for kind in kinds:
        cases = spread(generators[kind](ctx), args.limit)
        print(f"== {kind}: {len(cases)} cases", flush=True)
        for case in cases:
            runner.run(case)
    seconds = time.monotonic() - started
    results = runner.results
    table = summary(results)
    print()
    print(table)
    bad = [r for r in results if r["class"] in FAILING]
    for r in bad:
        print(f"\n!! {r['class']}: {r['kind']} {r['name']} (exit {r['exit']}{', ' + r['signal'] if r['signal'] else ''},"
              f" {r['seconds']} s){' -- ' + r['note'] if r['note'] else ''}\n   {r['command']}")
        print("   " + "\n   ".join(r["stderr_head"].strip().splitlines()[:8]))
    print(f"\n{len(results)} runs in {seconds / 60:.1f} min; {len(bad)} failing; results in {runner.out / 'results.json'}")
    (runner.out / "results.json").write_text(json.dumps({
        "binary": runner.bin, "seconds": round(seconds, 1), "timeout": args.timeout, "kinds": kinds,
        "skipped": ctx.skipped, "summary": counts(results), "cases": results}, indent=1))
    (runner.out / "summary.md").write_text(table + "\n")
    return 1 if bad or ctx.skipped else 0


def counts(results):
    c = {}
    for r in results:
        c.setdefault(r["kind"], {}).setdefault(r["class"], 0)
        c[r["kind"]][r["class"]] += 1
    return c


def summary(results):
    c = counts(results)
    cols = [k for k in CLASSES if any(k in v for v in c.values())]
    lines = ["| kind | runs | " + " | ".join(cols) + " |", "|---|---:|" + "---:|" * len(cols)]
    total = {k: 0 for k in cols}
    for kind, per in c.items():
        lines.append(f"| {kind} | {sum(per.values())} | " + " | ".join(str(per.get(k, 0)) for k in cols) + " |")
        for k in cols:
            total[k] += per.get(k, 0)
    lines.append(f"| **all** | {sum(total.values())} | " + " | ".join(str(total[k]) for k in cols) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
