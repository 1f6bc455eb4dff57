"""Opt-in speed-up of LeRobot 0.6.1's delta-timestamp queries for numeric features (training data loading).

Why: `lerobot-train` reads every `observation.*` key at the policy's `observation_delta_indices` and the
action at `action_delta_indices`. LeRobot 0.6.1's `DatasetReader._query_hf_dataset` does one
`hf_dataset[key][indices]` per key, and each goes through `datasets`' formatting (a deep copy of the
features and a Python-list -> tensor conversion): measured here ~10 ms per key and item, 89 ms per item
for an affordtraj ManiSkill dataset (9 keys), i.e. ~3 s of loading per batch of 64 on 2 cores — the
whole training step is data loading. (Upstream: huggingface/lerobot issues #2549, #2895.)

What: `enable_fast_delta_queries()` replaces that method with one that reads the needed rows of each
numeric column from NumPy views of the Arrow chunks (made once per reader, no copy of the memory-mapped
table), and makes `DatasetReader.get_item` format only the columns those queries do not overwrite (LeRobot
formats the whole row first, point cloud included, then replaces every delta key). Non-numeric keys
(images stored in parquet) still go through LeRobot's own path. Items are identical to LeRobot's (tested).
Measured side by side: docs/maniskill.md ("Training speed").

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
_original_get_item = None


def _chunk_array(chunk, shape, dtype) -> np.ndarray:
    """(rows, *shape) array of one Arrow chunk (scalars, (nested) lists or datasets' ArrayND): a view of the
    Arrow buffer (memory-mapped file) for numeric columns without nulls, so caching it costs no memory."""
    import pyarrow as pa

    arr = chunk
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
    n = len(chunk)
    return values.reshape((n, *shape)) if tuple(shape) not in ((1,), ()) else values.reshape(n)


def _column_views(reader, key: str, shape, dtype) -> tuple[list[np.ndarray], np.ndarray]:
    """Per-chunk arrays of one numeric column and each chunk's first row, built once per reader and table.

    Why: converting the queried rows per item re-creates datasets' extension types for every chunk touched
    (~100 times per item on a 3 000-frame ManiSkill dataset: half of the remaining loading time)."""
    table = reader.hf_dataset._data.table  # the same pyarrow table under get_item's column view
    cache = reader.__dict__.setdefault("_affordtraj_columns", {})
    hit = cache.get(key)
    if hit is None or hit[0] is not table:
        chunks = [_chunk_array(c, shape, dtype) for c in table.column(key).chunks]
        starts = np.cumsum([0] + [len(c) for c in chunks])[:-1]
        hit = cache[key] = (table, chunks, starts)
    return hit[1], hit[2]


def _table_rows(reader, rel: list[int]) -> np.ndarray:
    """Rows of the Arrow table for dataset rows `rel` (through the dataset's indices mapping, if any)."""
    rows = np.asarray(rel, dtype=np.int64)
    indices = reader.hf_dataset._indices
    if indices is not None:
        rows = np.asarray(indices.column(0).to_numpy(zero_copy_only=False), dtype=np.int64)[rows]
    return rows


def _fast_query_hf_dataset(self, query_indices: dict[str, list[int]]) -> dict:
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
    for key, rel in fast.items():
        ft = features[key]
        chunks, starts = _column_views(self, key, ft["shape"], NUMERIC[ft["dtype"]])
        rows = _table_rows(self, rel)
        which = np.searchsorted(starts, rows, side="right") - 1
        values = np.stack([chunks[c][r - starts[c]] for c, r in zip(which, rows, strict=True)])
        result[key] = torch.from_numpy(values)
    return result


def _fast_keys(reader) -> set[str]:
    """The delta-queried keys `_fast_query_hf_dataset` reads itself (numeric, not video)."""
    features = reader._meta.features
    return {
        key
        for key in reader.delta_indices or {}
        if key not in reader._meta.video_keys and features.get(key, {}).get("dtype") in NUMERIC
    }


def _base_view(reader, full):
    """`full` formatted like LeRobot formats it, minus the columns the delta queries overwrite; None when they
    overwrite none (cached per reader and dataset)."""
    hit = reader.__dict__.get("_affordtraj_base")
    if hit is not None and hit[0] is full:
        return hit[1]
    skip = _fast_keys(reader)
    view = None
    if skip:
        fmt = full.format
        view = full.with_format(
            type=fmt["type"],
            columns=[c for c in (fmt["columns"] or full.column_names) if c not in skip],
            output_all_columns=fmt["output_all_columns"],
            **fmt["format_kwargs"],
        )
    reader.__dict__["_affordtraj_base"] = (full, view)
    return view


def _fast_get_item(self, idx) -> dict:
    full = self.hf_dataset
    view = _base_view(self, full) if self.delta_indices is not None and full is not None else None
    if view is None:
        return _original_get_item(self, idx)
    self.hf_dataset = view
    try:
        return _original_get_item(self, idx)
    finally:
        self.hf_dataset = full


def enable_fast_delta_queries() -> bool:
    """Patch `DatasetReader._query_hf_dataset` and `get_item` (idempotent). Returns False when LeRobot has no
    such methods."""
    global _original, _original_get_item
    try:
        from lerobot.datasets.dataset_reader import DatasetReader
    except ImportError:  # pragma: no cover - another LeRobot layout
        return False
    if not all(hasattr(DatasetReader, m) for m in ("_query_hf_dataset", "get_item")):  # pragma: no cover
        return False
    if _original is None:
        _original, _original_get_item = DatasetReader._query_hf_dataset, DatasetReader.get_item
        DatasetReader._query_hf_dataset = _fast_query_hf_dataset
        DatasetReader.get_item = _fast_get_item
        logger.info("lerobot_affordtraj: fast delta-timestamp dataset queries enabled (%s=1)", ENV_VAR)
    return True


def disable_fast_delta_queries() -> None:
    global _original, _original_get_item
    if _original is not None:
        from lerobot.datasets.dataset_reader import DatasetReader

        DatasetReader._query_hf_dataset, DatasetReader.get_item = _original, _original_get_item
        _original = _original_get_item = None


def maybe_enable_from_env() -> None:
    if os.environ.get(ENV_VAR, "") not in ("", "0", "false", "False"):
        enable_fast_delta_queries()
