"""The opt-in fast delta-timestamp query returns exactly what LeRobot's own query returns."""

import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.fast_dataset import disable_fast_delta_queries, enable_fast_delta_queries


def items(dataset, indices):
    cfg = AffordTrajConfig(preset="small", device="cpu")
    ds = LeRobotDataset(
        dataset.repo_id, root=dataset.root, delta_timestamps=resolve_delta_timestamps(cfg, dataset.meta)
    )
    return [ds[i] for i in indices]


def test_fast_queries_match_lerobot_exactly(camera_dataset):
    indices = [0, 1, 23, 24, 40, 71]  # episode starts and ends: padded queries included
    reference = items(camera_dataset, indices)
    try:
        assert enable_fast_delta_queries()
        fast = items(camera_dataset, indices)
    finally:
        disable_fast_delta_queries()
    for ref, got in zip(reference, fast, strict=True):
        assert ref.keys() == got.keys()
        for key, value in ref.items():
            if isinstance(value, torch.Tensor):
                assert value.dtype == got[key].dtype and torch.equal(value, got[key]), key
            else:
                assert value == got[key], key
