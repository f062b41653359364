"""Datasets and runs from Python: collect, read back as numpy, train, evaluate."""

import numpy as np
import pytest

import cavenav


def test_collect_then_read_the_dataset_as_numpy(tmp_path):
    out = tmp_path / "demos"
    report = cavenav.collect(suites="test1", episodes=2, envs=2, seed=1, out=str(out))
    assert isinstance(report, dict)
    ds = cavenav.Dataset(out)
    assert len(ds) == 2 and ds.features[:2] == ["camera", "lidar"]
    first = ds[0]
    length = ds.episodes[0]["length"]
    assert first["camera"].shape == (length, 64, 64, 3) and first["camera"].dtype == np.uint8
    assert first["lidar"].shape == (length, 20) and first["action"].shape == (length,)
    assert isinstance(first["camera"], np.memmap)
    arrays = ds.arrays("lidar", "action")
    assert arrays["lidar"].shape == (ds.total_frames, 20)
    assert set(np.unique(arrays["action"])) <= {0, 1, 2}


def test_runs_refuse_unknown_arguments_and_missing_files(tmp_path):
    with pytest.raises(ValueError, match="unknown field `episode`"):
        cavenav.eval(episode=3)
    with pytest.raises(ValueError, match="no suite `nowhere`"):
        cavenav.eval(suites=["nowhere"], episodes=1)
    with pytest.raises(FileNotFoundError):
        cavenav.Dataset(tmp_path / "none")
    with pytest.raises((OSError, ValueError)):
        cavenav.train(data=[str(tmp_path / "none")], epochs=1, out=str(tmp_path / "m.safetensors"))
