"""The opt-in fast delta-timestamp query returns exactly what LeRobot's own query returns."""

import numpy as np
import pyarrow as pa
import pytest
import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.fast_dataset import (
    _chunk_array,
    disable_fast_delta_queries,
    enable_fast_delta_queries,
)


def items(dataset, indices, episodes=None):
    cfg = AffordTrajConfig(preset="small", device="cpu")
    ds = LeRobotDataset(
        dataset.repo_id,
        root=dataset.root,
        episodes=episodes,
        delta_timestamps=resolve_delta_timestamps(cfg, dataset.meta),
    )
    return [ds[i] for i in indices], ds


@pytest.mark.parametrize(
    "episodes, indices",
    [
        (None, [0, 1, 23, 24, 40, 71, 1]),  # episode starts and ends: padded queries included; a repeat
        ([1, 2], [0, 23, 24, 47]),  # an episode subset: relative indices
    ],
)
def test_fast_queries_match_lerobot_exactly(camera_dataset, episodes, indices):
    reference, _ = items(camera_dataset, indices, episodes)
    try:
        assert enable_fast_delta_queries()
        fast, ds = items(camera_dataset, indices, episodes)
        assert ds.reader.__dict__["_affordtraj_base"][1] is not None, "the base row skipped no column"
    finally:
        disable_fast_delta_queries()
    for ref, got in zip(reference, fast, strict=True):
        assert ref.keys() == got.keys()
        for key, value in ref.items():
            if isinstance(value, torch.Tensor):
                assert value.dtype == got[key].dtype and torch.equal(value, got[key]), key
            else:
                assert value == got[key], key


def test_chunk_arrays_are_views_of_each_chunk():
    """A column split over several Arrow chunks (a real dataset has one per file and row group) converts
    chunk by chunk, nested lists included."""
    column = pa.chunked_array(
        [[[[1.0, 2.0], [3.0, 4.0]]], [[[5.0, 6.0], [7.0, 8.0]], [[9.0, 0.0], [1.0, 2.0]]]]
    )
    arrays = [_chunk_array(c, (2, 2), np.float32) for c in column.chunks]
    assert [a.shape for a in arrays] == [(1, 2, 2), (2, 2, 2)]
    assert arrays[1][1].tolist() == [[9.0, 0.0], [1.0, 2.0]]
