"""``cavenav.Dataset``: a recorder dataset (``meta/info.json``, ``meta/episodes.jsonl``,
``data/chunk-NNNNNN.safetensors``) as numpy arrays, memory-mapped.

A safetensors file is an 8-byte little-endian header length, a JSON header naming each
tensor's dtype, shape and byte range, then the raw little-endian data: every tensor is a
``numpy.memmap`` view of its file, read only when touched. No other package is needed.
"""

import json
import struct
from pathlib import Path

import numpy as np

SCHEMA_VERSION = 1
_DTYPES = {"U8": np.uint8, "F32": np.float32, "I64": np.int64, "F64": np.float64, "I32": np.int32, "U16": np.uint16}


def read_safetensors(path):
    """Every tensor of a safetensors file as a read-only memory-mapped numpy array."""
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) != 8:
            raise ValueError(f"{path}: not a safetensors file (shorter than its header)")
        (size,) = struct.unpack("<Q", head)
        if size > 100_000_000:
            raise ValueError(f"{path}: not a safetensors file (a header of {size} bytes)")
        header = json.loads(f.read(size))
    start = 8 + size
    length = path.stat().st_size - start
    tensors = {}
    for name, spec in header.items():
        if name == "__metadata__":
            continue
        dtype = _DTYPES.get(spec["dtype"])
        if dtype is None:
            raise ValueError(f"{path}: tensor `{name}` has dtype {spec['dtype']}, which this reader does not know")
        begin, end = spec["data_offsets"]
        shape = tuple(spec["shape"])
        if end > length or end - begin != int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize:
            raise ValueError(f"{path}: tensor `{name}` does not fit the file (cut short?)")
        if end == begin:
            tensors[name] = np.zeros(shape, dtype=dtype)
        else:
            tensors[name] = np.memmap(path, dtype=np.dtype(dtype).newbyteorder("<"), mode="r", offset=start + begin, shape=shape)
    return tensors


class Dataset:
    """A cavenav dataset folder.

    - ``info``: ``meta/info.json`` as a dict (features, labels, preset, sensors);
    - ``episodes``: the index, one dict per episode (``episode_index``, ``seed``, ``length``,
      ``outcome``, ``driver``, ``suite``, ``chunk``); a last line cut short by a crash is
      ignored, as cavenav does;
    - ``len(ds)``: episodes; ``ds[i]``: episode ``i``'s tensors (``camera`` ``(T, 64, 64, 3)``
      uint8, ``lidar`` ``(T, 20)`` float32 in cells, ``action`` and the labels such as
      ``expert_action`` ``(T,)`` uint8, ``frame_index``, ``episode_index``), memory-mapped;
    - ``arrays(*names)``: those tensors of every episode concatenated (a copy), for training.
    """

    def __init__(self, path):
        self.path = Path(path)
        info_path = self.path / "meta" / "info.json"
        if not info_path.is_file():
            raise FileNotFoundError(f"{self.path} is not a cavenav dataset: no meta/info.json")
        self.info = json.loads(info_path.read_text())
        version = self.info.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ValueError(f"{info_path}: schema version {version}, this reader reads {SCHEMA_VERSION}")
        index = self.path / "meta" / "episodes.jsonl"
        text = index.read_text() if index.exists() else ""
        complete = text[: text.rfind("\n") + 1]
        self.episodes = [json.loads(line) for line in complete.splitlines() if line.strip()]

    def __len__(self):
        return len(self.episodes)

    def __getitem__(self, i):
        if not -len(self) <= i < len(self):
            raise IndexError(f"episode {i} of a dataset of {len(self)}")
        return read_safetensors(self.path / self.episodes[i]["chunk"])

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    @property
    def features(self):
        """Observation feature names (``camera``, ``lidar``, and any plugin sensor's)."""
        return [spec["name"] for spec in self.info["observations"]]

    @property
    def labels(self):
        """Label names (``action``, and ``expert_action`` where the expert labelled)."""
        return list(self.info["labels"])

    @property
    def total_frames(self):
        return sum(int(r["length"]) for r in self.episodes)

    def arrays(self, *names):
        """The named tensors (default: every feature and label) of all episodes, concatenated
        along the frame axis."""
        names = names or (*self.features, *self.labels, "episode_index", "frame_index")
        parts = {name: [] for name in names}
        for episode in self:
            for name in names:
                if name not in episode:
                    raise KeyError(f"dataset {self.path} has no `{name}` tensor (it has {sorted(episode)})")
                parts[name].append(np.asarray(episode[name]))
        return {name: np.concatenate(chunks) if chunks else np.zeros(0) for name, chunks in parts.items()}

    def __repr__(self):
        return f"Dataset({str(self.path)!r}: {len(self)} episodes, {self.total_frames} frames, {self.features} + {self.labels})"
