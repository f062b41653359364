#!/usr/bin/env python3
"""`kill -9` during `cavenav collect --envs 16`: is any finished episode lost? (issue 25)

Standard library only. Runs one complete reference recording, then K recordings of the same
plan (same seed, suite, episodes, environments), each into a fresh dataset, each killed with
SIGKILL at a random moment (seeded), and checks each killed dataset:

- what is on disk: every complete index line's chunk exists, its CRC is the line's checksum,
  and it is byte-identical to the reference's chunk of that episode (episode j is the plan's
  j-th whatever the number of environments, so the bytes must match); `tools/check_integrity.py`
  passes; leftover `.tmp-*` files and chunks without an index line are listed;
- that it opens: a next `collect` (other seed, 1 episode) appends to it, exits 0, numbers its
  episode after the highest one kept, removes the temporary files, and the integrity check
  still passes with every kept chunk unchanged;
- a chunk written but not yet in the index when the kill came (an "orphan") is reported, and
  whether the append leaves it behind;
- what was lost: the episodes that had *finished* (ended in the simulation) before the kill,
  less those kept.

Knowing what had finished at the kill. The binary logs no episode endings, but its progress
bar (drawn only on a terminal) shows `ended/total` after every tick: the recording runs on a
pseudo-terminal, and the kill is sent at the first redraw of the bar after the random moment,
so the last count read is the number of episodes ended at most one redraw before the kill.
Which episodes those are follows from the reference: its index gives every episode's length,
and `cavenav_world::start_next_episodes` hands the plan's episodes to free environment slots in
slot order, each slot taking its next episode in the tick its last one ended, so every
episode's end tick, and the order in which episodes end, can be replayed. The killed index
itself lists episodes in the order they were written (= the order they ended); the script
checks that order against the replayed one. Finished-before-kill = the episodes whose end tick
is at most that of the last of the `ended` first ones (or of the latest episode kept, if later).

The recorder's documented guarantee (plugins/cavenav_recorder/src/recorder.rs): the tick that
ends an episode waits until the episode is staged (its chunk renamed into place and its index
line appended), so a kill loses only the episodes still running, never one that ended. Each
kill gets a verdict: `none lost` or `FAIL`. Exit status 1 on any FAIL, on a dataset that does
not open or append, or on a chunk that differs from the reference.

Usage: python3 tools/kill_collect.py [--bin PATH] [--out DIR] [--episodes N] [--kills K]
"""

import argparse
import fcntl
import heapq
import json
import os
import pty
import random
import re
import select
import shutil
import signal
import struct
import subprocess
import sys
import termios
import time
import tempfile
import zlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
BAR = re.compile(rb"\] (\d+)/(\d+)")


def index_lines(root):
    """The complete lines of a dataset's index, parsed, in file order."""
    path = root / "meta" / "episodes.jsonl"
    if not path.exists():
        return []
    text = path.read_bytes()
    text = text[: text.rfind(b"\n") + 1]
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def crc(blob):
    return f"crc32:{zlib.crc32(blob):08x}"


def run_on_pty(cmd, stdout_path, kill_after=None, cols=200):
    """Runs `cmd` with stderr on a pseudo-terminal. With `kill_after` seconds: SIGKILL at the
    first progress-bar redraw after that moment (or at once if the bar is quiet for 0.5 s).
    Returns (exit status, seconds, [(t, ended, total), ...] the bar's readings, killed?)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 50, cols, 0, 0))
    env = dict(os.environ, TERM="xterm-256color", COLUMNS=str(cols), LC_ALL="C")
    env.pop("RUST_LOG", None)
    with open(stdout_path, "wb") as out:
        started = time.monotonic()
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=slave, env=env,
                                start_new_session=True)
    os.close(slave)
    readings, buf, killed, rest = [], b"", False, b""
    while True:
        now = time.monotonic() - started
        wait = 0.2
        if kill_after is not None and not killed:
            wait = max(0.0, min(0.2, kill_after - now)) if now < kill_after else max(0.0, kill_after + 0.5 - now)
        ready, _, _ = select.select([master], [], [], wait)
        now = time.monotonic() - started
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                chunk = b""
            if not chunk:
                break
            buf = (buf + chunk)[-4096:]
            rest += chunk
            found = BAR.findall(buf)
            if found:
                ended, total = map(int, found[-1])
                if not readings or readings[-1][1:] != (ended, total):
                    readings.append((round(now, 3), ended, total))
                buf = buf[-200:]
            if kill_after is not None and not killed and now >= kill_after and found:
                os.kill(proc.pid, signal.SIGKILL)
                killed = True
        elif kill_after is not None and not killed and now >= kill_after + 0.5:
            # No redraw for a while (a slow tick, or the run is finishing): kill now.
            os.kill(proc.pid, signal.SIGKILL)
            killed = True
        if proc.poll() is not None and not ready:
            break
    rc = proc.wait()
    os.close(master)
    seconds = time.monotonic() - started
    return rc, seconds, readings, killed, rest.decode("utf-8", "replace")


def replay_schedule(lengths, envs):
    """End tick and order of ending of each plan episode: `envs` slots, episode j (in plan
    order) taken by the lowest free slot; an episode of L frames started at tick s ends at
    tick s + L - 1, and its slot starts the next episode at tick s + L."""
    end = {}
    order = []
    free = [(0, slot) for slot in range(min(envs, len(lengths)))]
    heapq.heapify(free)
    nxt = 0
    n = len(lengths)
    while nxt < n:
        tick, slot = heapq.heappop(free)
        j = nxt
        nxt += 1
        end[j] = tick + lengths[j] - 1
        heapq.heappush(free, (tick + lengths[j], slot))
    for j in sorted(end, key=lambda j: (end[j], j)):
        order.append(j)
    return end, order


def integrity(root):
    res = subprocess.run([sys.executable, str(HERE / "check_integrity.py"), str(root)], capture_output=True, text=True)
    return res.returncode == 0, (res.stdout + res.stderr).strip()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=str(Path(__file__).resolve().parent.parent / "target/release/cavenav"))
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "cavenav-kill-collect"))
    ap.add_argument("--episodes", type=int, default=256,
                    help="episodes of the recording (default 256: about 30 s with 16 environments on 2 cores)")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--kills", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill moments")
    ap.add_argument("--collect-seed", type=int, default=1000, help="--seed of the recordings")
    ap.add_argument("--suite", default="random")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--window", default="0.05,0.9", help="kill moments: uniform in this share of the reference's time")
    ap.add_argument("--no-append", action="store_true", help="skip the append check (saves a run per kill)")
    ap.add_argument("--keep", action="store_true", help="keep the killed datasets (default: removed once checked)")
    args = ap.parse_args()
    out = Path(args.out).resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    binary = str(Path(args.bin).resolve())

    def collect_cmd(root, seed=args.collect_seed, episodes=args.episodes, envs=args.envs):
        return [binary, "collect", "--driver", "expert", "--suite", args.suite, "--envs", str(envs), "--episodes",
                str(episodes), "--seed", str(seed), "--preset", args.preset, "--out", str(root)]

    started = time.monotonic()
    ref = out / "reference"
    rc, ref_seconds, ref_bar, _, _ = run_on_pty(collect_cmd(ref), out / "reference.stdout")
    if rc != 0:
        print(f"the reference recording failed (exit {rc}); see {out / 'reference.stdout'}")
        return 2
    ref_lines = index_lines(ref)
    ref_by = {r["episode_index"]: r for r in ref_lines}
    if sorted(ref_by) != list(range(args.episodes)):
        print(f"the reference holds episodes {sorted(ref_by)}, not 0..{args.episodes - 1}")
        return 2
    lengths = [ref_by[j]["length"] for j in range(args.episodes)]
    end, order = replay_schedule(lengths, args.envs)
    print(f"reference: {args.episodes} episodes, {sum(lengths)} frames, {ref_seconds:.1f} s "
          f"(bar seen {len(ref_bar)} times); episode lengths {min(lengths)}..{max(lengths)}")
    print(f"replayed order of ending: {order}")
    lo, hi = (float(x) for x in args.window.split(","))
    rng = random.Random(args.seed)
    moments = sorted(round(rng.uniform(lo, hi) * ref_seconds, 2) for _ in range(args.kills))
    rows, failures = [], 0
    for k, moment in enumerate(moments, 1):
        root = out / f"kill-{k:02d}"
        rc, seconds, bar, killed, _ = run_on_pty(collect_cmd(root), out / f"kill-{k:02d}.stdout", kill_after=moment)
        for _ in range(3):
            if killed:
                break
            # This run went faster than the reference and ended first: again, earlier.
            print(f"kill {k:2d}: the run ended ({seconds:.1f} s) before {moment} s; again at {moment * 0.7:.2f} s")
            moment = round(moment * 0.7, 2)
            shutil.rmtree(root, ignore_errors=True)
            rc, seconds, bar, killed, _ = run_on_pty(collect_cmd(root), out / f"kill-{k:02d}.stdout",
                                                     kill_after=moment)
        row = {"kill": k, "at_s": moment, "killed_at_s": round(seconds, 2), "exit": rc, "killed": killed,
               "bar_ended": bar[-1][1] if bar else 0, "problems": []}
        problems = row["problems"]
        if not killed or rc != -signal.SIGKILL:
            problems.append(f"not killed (exit {rc}): the run ended before {moment} s")
        lines = index_lines(root)
        written_order = [r["episode_index"] for r in lines]
        kept = []
        for r in lines:
            j = r["episode_index"]
            path = root / r["chunk"]
            if not path.exists():
                problems.append(f"index lists episode {j} but {r['chunk']} is missing")
                continue
            blob = path.read_bytes()
            if r.get("checksum") and crc(blob) != r["checksum"]:
                problems.append(f"episode {j}: chunk CRC {crc(blob)} is not the index's {r['checksum']}")
            if j not in ref_by or blob != (ref / ref_by[j]["chunk"]).read_bytes():
                problems.append(f"episode {j}: chunk differs from the reference's")
                continue
            if {k2: v for k2, v in r.items()} != ref_by[j]:
                problems.append(f"episode {j}: index line differs from the reference's: {r} vs {ref_by[j]}")
            kept.append(j)
        data_dir = root / "data"
        chunks = sorted(p.name for p in data_dir.glob("chunk-*")) if data_dir.exists() else []
        listed = {Path(r["chunk"]).name for r in lines}
        orphans = [c for c in chunks if c not in listed]
        temps = sorted(p.name for p in data_dir.glob(".tmp-*")) if data_dir.exists() else []
        # Is the written order the replayed order of ending?
        ends = [end[j] for j in written_order if j in end]
        if ends != sorted(ends):
            problems.append(f"episodes were written in the order {written_order}, which is not the replayed order "
                            f"of ending (end ticks {ends}): the finished-before-kill set below is uncertain")
        t_bar = sorted(end.values())[row["bar_ended"] - 1] if row["bar_ended"] > 0 else -1
        t_kept = max((end[j] for j in kept), default=-1)
        horizon = max(t_bar, t_kept)
        finished = sorted((j for j in end if end[j] <= horizon), key=lambda j: (end[j], j))
        lost = [j for j in finished if j not in kept]
        latest_kept = max((end[j] for j in kept), default=-1)
        behind = [j for j in lost if end[j] < latest_kept]
        ok_int, int_text = integrity(root) if root.exists() else (False, "no dataset directory")
        if not ok_int:
            problems.append(f"check_integrity: {int_text}")
        append = "skipped"
        if not args.no_append and root.exists():
            before = {j: (root / ref_by[j]["chunk"]).read_bytes() for j in kept}
            res = subprocess.run(collect_cmd(root, seed=args.collect_seed + 7919, episodes=1, envs=1),
                                 capture_output=True, text=True)
            after_lines = index_lines(root)
            new = [r["episode_index"] for r in after_lines if r["episode_index"] not in set(written_order)]
            temps_after = sorted(p.name for p in (root / "data").glob(".tmp-*"))
            listed_after = {Path(r["chunk"]).name for r in after_lines}
            orphans_after = [c for c in orphans if c not in listed_after and (root / "data" / c).exists()]
            row["orphan_chunks_after_append"] = orphans_after
            ok_int2, int_text2 = integrity(root)
            changed = [j for j in kept if (root / ref_by[j]["chunk"]).read_bytes() != before[j]]
            bad = []
            if res.returncode != 0:
                bad.append(f"exit {res.returncode}: {res.stderr.strip()[-400:]}")
            if len(new) != 1 or (kept and new and new[0] <= max(kept + [max(written_order, default=-1)])):
                bad.append(f"new episode numbers {new}")
            if temps_after:
                bad.append(f"temporary files left: {temps_after}")
            if not ok_int2:
                bad.append(f"integrity after append: {int_text2}")
            if changed:
                bad.append(f"kept chunks changed by the append: {changed}")
            if [r["episode_index"] for r in after_lines] != sorted(r["episode_index"] for r in after_lines):
                bad.append("index not in episode order after the append finished")
            append = "ok" if not bad else "FAIL: " + "; ".join(bad)
            if bad:
                problems.append("append " + append)
        verdict = "FAIL" if behind or lost else "none lost"
        if verdict == "FAIL" or problems:
            failures += 1
        row.update({"finished_before_kill": len(finished), "kept": len(kept), "lost": len(lost), "lost_episodes": lost,
                    "lost_behind_a_kept_one": behind, "written_order": written_order, "orphan_chunks": orphans,
                    "temp_files": temps, "integrity": "ok" if ok_int else "FAIL", "append": append,
                    "verdict": verdict})
        rows.append(row)
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
        left = row.get("orphan_chunks_after_append")
        print(f"kill {k:2d} at {moment:6.2f} s (sent {seconds:6.2f} s): bar {row['bar_ended']:3d} ended, "
              f"finished {len(finished):3d}, kept {len(kept):3d}, lost {len(lost)} {lost if lost else ''}; "
              f"orphans {orphans or 0}{f' (still there after the append: {left})' if left else ''}, tmp {len(temps)}; "
              f"integrity {row['integrity']}; append {append}; {verdict}"
              + ("".join(f"\n    problem: {p}" for p in problems)), flush=True)
    total = time.monotonic() - started
    print()
    print("| kill | at s | ended (bar) | finished before kill | kept | lost | tmp files | orphan chunks | opens+appends | verdict |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|---|")
    for r in rows:
        print(f"| {r['kill']} | {r['at_s']} | {r['bar_ended']} | {r['finished_before_kill']} | {r['kept']} | {r['lost']}"
              f"{' ' + str(r['lost_episodes']) if r['lost'] else ''} | {len(r['temp_files'])} | {len(r['orphan_chunks'])}"
              f" | {r['append'] if r['append'] in ('ok', 'skipped') else 'FAIL'} | {r['verdict']} |")
    print(f"\n{len(rows)} kills, {failures} failing; reference {ref_seconds:.1f} s; total {total / 60:.1f} min")
    (out / "results.json").write_text(json.dumps({
        "command": collect_cmd(Path("DIR")), "reference_seconds": round(ref_seconds, 1), "lengths": lengths,
        "end_ticks": [end[j] for j in range(args.episodes)], "kill_moments": moments, "kills": rows,
        "seconds": round(total, 1)}, indent=1))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
