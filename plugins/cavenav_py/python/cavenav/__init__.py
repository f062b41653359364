"""cavenav from Python: Gymnasium environments of a robot finding a goal in 2-D caves.

- ``cavenav.CaveEnv``: one environment (``gymnasium.make("cavenav/Cave-v0")``);
- ``cavenav.VectorCaveEnv``: N environments in one native App, stepped by one call
  (``gymnasium.make_vec("cavenav/Cave-v0", num_envs=N, vectorization_mode="vector_entry_point")``);
- ``cavenav.Dataset``: a recorder dataset as numpy arrays (memory-mapped);
- ``cavenav.eval``, ``cavenav.collect``, ``cavenav.train``: the library's runs, reports as dicts.
"""

from gymnasium.envs.registration import register, registry

from cavenav._cavenav import __version__, suite_names
from cavenav.dataset import Dataset
from cavenav.env import ACTIONS, CaveEnv
from cavenav.runs import bench, collect, eval, train
from cavenav.vector import VectorCaveEnv

__all__ = [
    "ACTIONS",
    "CaveEnv",
    "Dataset",
    "VectorCaveEnv",
    "__version__",
    "bench",
    "collect",
    "eval",
    "suite_names",
    "train",
]

if "cavenav/Cave-v0" not in registry:
    register(
        id="cavenav/Cave-v0",
        entry_point="cavenav.env:CaveEnv",
        vector_entry_point="cavenav.vector:VectorCaveEnv",
    )
