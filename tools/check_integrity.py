#!/usr/bin/env python3
"""Check the checksums of cavenav datasets and policy checkpoints, with the standard library only.

Usage: python3 tools/check_integrity.py PATH [PATH ...]

A directory is a dataset: each line of meta/episodes.jsonl that has a `checksum` must match
the CRC-32 of its chunk file. A file is a checkpoint (safetensors): its `checksum` metadata
must match the CRC-32 of the data section, then of every other metadata entry in key order as
key, NUL, value, NUL. Older files without checksums are reported as such. Exits 1 on any
mismatch or unreadable file.
"""

import json
import struct
import sys
import zlib
from pathlib import Path


def crc(data: bytes, start: int = 0) -> str:
    return f"crc32:{zlib.crc32(data, start):08x}"


def check_dataset(root: Path) -> list:
    problems, checked, unchecked = [], 0, 0
    index = root / "meta" / "episodes.jsonl"
    text = index.read_text()
    for n, line in enumerate(text[: text.rfind("\n") + 1].splitlines(), 1):
        record = json.loads(line)
        if "checksum" not in record:
            unchecked += 1
            continue
        found = crc((root / record["chunk"]).read_bytes())
        if found != record["checksum"]:
            problems.append(f"{index}, line {n}: {record['chunk']} is {found}, the index says {record['checksum']}")
        checked += 1
    print(f"{root}: {checked} chunks checked, {unchecked} without a checksum")
    return problems


def check_checkpoint(path: Path) -> list:
    data = path.read_bytes()
    (length,) = struct.unpack("<Q", data[:8])
    meta = json.loads(data[8 : 8 + length]).get("__metadata__", {})
    stored = meta.get("checksum")
    if stored is None:
        print(f"{path}: no checksum (written before checksums existed)")
        return []
    entries = b"".join(k.encode() + b"\0" + v.encode() + b"\0" for k, v in sorted(meta.items()) if k != "checksum")
    found = crc(entries, zlib.crc32(data[8 + length :]))
    print(f"{path}: checksum {'ok' if found == stored else 'MISMATCH'}")
    return [] if found == stored else [f"{path}: checksum is {found}, the file says {stored}"]


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__.strip().splitlines()[2])
        return 2
    problems = []
    for arg in sys.argv[1:]:
        path = Path(arg)
        try:
            problems += check_dataset(path) if path.is_dir() else check_checkpoint(path)
        except (OSError, ValueError, KeyError) as e:
            problems.append(f"{path}: {e}")
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
