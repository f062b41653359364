"""The library's runs with keyword arguments, their reports as dicts.

The keyword arguments are the fields of the Rust specs (``cavenav_runs::EvalSpec``,
``CollectSpec``, ``TrainSpec``), with the same defaults as the library; an unknown one is a
``ValueError``. The GIL is released while a run works.
"""

import json
import os

from cavenav import _cavenav


def _spec(kwargs):
    def plain(value):
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value

    return json.dumps({key: plain(value) for key, value in kwargs.items()})


def eval(**kwargs):
    """Evaluates a driver, as ``cavenav eval``: e.g. ``eval(driver="expert", suites=["test1"],
    episodes=20, seed=0)``. Returns the report (``schema``, ``driver``, ``suites`` with every
    episode's ``outcome`` and ``steps``, ...)."""
    if isinstance(kwargs.get("suites"), str):
        kwargs["suites"] = [kwargs["suites"]]
    return json.loads(_cavenav.eval(_spec(kwargs)))


def collect(**kwargs):
    """Records a dataset, as ``cavenav collect``: e.g. ``collect(suites=["random"],
    episodes=10, out="data")``. Returns the report."""
    if isinstance(kwargs.get("suites"), str):
        kwargs["suites"] = [kwargs["suites"]]
    return json.loads(_cavenav.collect(_spec(kwargs)))


def train(**kwargs):
    """Trains the network, as ``cavenav train``: e.g. ``train(data=["data"], epochs=2,
    out="model.safetensors")``. Returns the report."""
    if isinstance(kwargs.get("data"), (str, os.PathLike)):
        kwargs["data"] = [kwargs["data"]]
    return json.loads(_cavenav.train(_spec(kwargs)))


def bench(**kwargs):
    """Times the simulator as ``cavenav bench`` does (the same library call): e.g.
    ``bench(envs=[1, 256], agent_steps=100_000)``. Returns the report (``runs`` with
    ``agent_steps_per_s`` per environment count)."""
    return json.loads(_cavenav.bench(_spec(kwargs)))
