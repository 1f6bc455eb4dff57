"""Opt-in speed-up of LeRobot 0.6.1's delta-timestamp queries for numeric features (training data loading).

Why: `lerobot-train` reads every `observation.*` key at the policy's `observation_delta_indices` and the
action at `action_delta_indices`. LeRobot 0.6.1's `DatasetReader._query_hf_dataset` does one
`hf_dataset[key][indices]` per key, and each goes through `datasets`' formatting (a deep copy of the
features and a Python-list -> tensor conversion): measured here ~10 ms per key and item, 89 ms per item
for an affordtraj ManiSkill dataset (9 keys), i.e. ~3 s of loading per batch of 64 on 2 cores — the
whole training step is data loading. (Upstream: huggingface/lerobot issues #2549, #2895.)

What: `enable_fast_delta_queries()` replaces that method with one that takes the union of the needed
rows once from the Arrow table and converts each numeric column with NumPy; non-numeric keys (images
stored in parquet) still go through LeRobot's own path. Items are identical to LeRobot's (tested).

How to use: set `AFFORDTRAJ_FAST_DATASET=1` in the environment of `lerobot-train` (the plugin, which
every LeRobot CLI imports, applies it then); `affordtraj-quickstart` does. Off by default: it changes a
LeRobot internal and is checked against lerobot==0.6.1 only.
"""

import logging
import os

import numpy as np
import torch

logger = logging.getLogger(__name__)

ENV_VAR = "AFFORDTRAJ_FAST_DATASET"
NUMERIC = {
    "float32": np.float32,
    "float64": np.float64,
    "int64": np.int64,
    "int32": np.int32,
    "bool": np.bool_,
}
_original = None


def _column_array(column, n: int, shape, dtype) -> np.ndarray:
    """(n, *shape) array of an Arrow column of n rows: scalars, (nested) lists or datasets' ArrayND."""
    import pyarrow as pa

    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    while True:
        if isinstance(arr, pa.ExtensionArray):
            arr = arr.storage
        elif (
            pa.types.is_list(arr.type)
            or pa.types.is_large_list(arr.type)
            or pa.types.is_fixed_size_list(arr.type)
        ):
            arr = arr.flatten()
        else:
            break
    values = np.asarray(arr.to_numpy(zero_copy_only=False), dtype=dtype)
    return values.reshape((n, *shape)) if tuple(shape) not in ((1,), ()) else values.reshape(n)


def _fast_query_hf_dataset(self, query_indices: dict[str, list[int]]) -> dict:
    from datasets.formatting import query_table

    features = self._meta.features
    fast, slow = {}, {}
    for key, q_idx in query_indices.items():
        if key in self._meta.video_keys:
            continue
        rel = (
            q_idx
            if self._absolute_to_relative_idx is None
            else [self._absolute_to_relative_idx[i] for i in q_idx]
        )
        (fast if features.get(key, {}).get("dtype") in NUMERIC else slow)[key] = rel
    result = _original(self, {k: query_indices[k] for k in slow}) if slow else {}
    if not fast:
        return result
    union = sorted({i for rel in fast.values() for i in rel})
    table = query_table(self.hf_dataset._data, union, indices=self.hf_dataset._indices)
    position = {row: i for i, row in enumerate(union)}
    for key, rel in fast.items():
        ft = features[key]
        values = _column_array(table.column(key), len(union), ft["shape"], NUMERIC[ft["dtype"]])
        result[key] = torch.from_numpy(np.ascontiguousarray(values[[position[i] for i in rel]]))
    return result


def enable_fast_delta_queries() -> bool:
    """Patch `DatasetReader._query_hf_dataset` (idempotent). Returns False when LeRobot has no such method."""
    global _original
    try:
        from lerobot.datasets.dataset_reader import DatasetReader
    except ImportError:  # pragma: no cover - another LeRobot layout
        return False
    if not hasattr(DatasetReader, "_query_hf_dataset"):  # pragma: no cover
        return False
    if _original is None:
        _original = DatasetReader._query_hf_dataset
        DatasetReader._query_hf_dataset = _fast_query_hf_dataset
        logger.info("lerobot_affordtraj: fast delta-timestamp dataset queries enabled (%s=1)", ENV_VAR)
    return True


def disable_fast_delta_queries() -> None:
    global _original
    if _original is not None:
        from lerobot.datasets.dataset_reader import DatasetReader

        DatasetReader._query_hf_dataset = _original
        _original = None


def maybe_enable_from_env() -> None:
    if os.environ.get(ENV_VAR, "") not in ("", "0", "false", "False"):
        enable_fast_delta_queries()
