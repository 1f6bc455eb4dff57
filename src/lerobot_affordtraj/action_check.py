"""Open-loop generalisation check of an action model: its executed chunks on recorded demo frames.

For every frame t of the chosen episodes the checkpoint predicts one chunk from the dataset's observation
history (frames t - n_obs_steps + 1 .. t, exactly the batch `lerobot-train` builds), and the chunk's
`n_action_steps` actions are compared with the demo's actions t .. t + n_action_steps - 1 (those inside
the episode): mean absolute error per action dimension, in the action's own units. Beside it the trivial
answers: the training dataset's mean action, and the demo's previous action held for the chunk (a
privileged reference: it reads the demo's own history; frames t >= 1 only).

Run on the checkpoint's training demos it says whether the model fits them; on held-out demos (a seed pool
training never saw, not an evaluation range) whether it generalises. A model that does not beat the mean
action on held-out demos does not read where the new object is.

Sensitivity: the same frames again with one input swapped for another episode's (its frame at the same
index, or its last one): the point cloud, or the state. The mean |change| of the chunk per dimension says
which input the model reads. Each frame's initial diffusion noise is fixed, so every change comes from the
inputs.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from .constants import ACTION, OBS_POINTCLOUD, OBS_STATE

#: The dataset file naming its demo seeds (written by `affordtraj-maniskill-demos`).
DEMOS_META = Path("meta") / "affordtraj_demos.json"
#: Seeds from here on are evaluation seeds (validation 150000+, final 200000+): never held-out demos.
FIRST_EVALUATION_SEED = 150_000
#: Inputs swapped for another episode's in the sensitivity rows.
SWAPPED_INPUTS = (OBS_POINTCLOUD, OBS_STATE)


def demo_seeds(root: str | Path) -> list[int]:
    """The demo seeds in `<root>/meta/affordtraj_demos.json` (ValueError naming the file if it is absent)."""
    path = Path(root) / DEMOS_META
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist: the check cannot verify which seeds these demos used. Make the demos "
            "with `affordtraj-maniskill-demos` (it writes the file)."
        )
    return [int(s) for s in json.loads(path.read_text())["demo_seeds"]]


def check_held_out(train_root: str | Path, held_out_root: str | Path) -> None:
    """Refuse held-out demos that share a seed with the training demos or lie in an evaluation range."""
    train, held = set(demo_seeds(train_root)), set(demo_seeds(held_out_root))
    if Path(train_root).resolve() == Path(held_out_root).resolve():
        raise ValueError(f"--held_out_root {held_out_root} is the training dataset; give a held-out one.")
    shared = sorted(train & held)
    if shared:
        raise ValueError(
            f"--held_out_root {held_out_root} shares demo seeds {shared[:10]} with the training demos at "
            f"{train_root}: make held-out demos from another seed pool (e.g. --seed=7000)."
        )
    evaluation = sorted(s for s in held if s >= FIRST_EVALUATION_SEED)
    if evaluation:
        raise ValueError(
            f"--held_out_root {held_out_root} has demos on evaluation seeds {evaluation[:10]} (>= "
            f"{FIRST_EVALUATION_SEED}); held-out demos come from a pool no evaluation uses (e.g. 7000+)."
        )


def check_features(config, dataset_meta, root: str | Path) -> None:
    """Refuse a dataset whose features differ from those the checkpoint was trained on."""
    features = dataset_meta.features
    for key, feature in {**config.input_features, **config.output_features}.items():
        if key not in features:
            raise ValueError(f"the dataset at {root} has no '{key}', which the checkpoint reads.")
        shape = tuple(features[key]["shape"])
        if shape != tuple(feature.shape):
            raise ValueError(
                f"'{key}' has shape {shape} in the dataset at {root}, the checkpoint was trained on "
                f"{tuple(feature.shape)}: use demos made like its training demos."
            )


@dataclass
class ChunkErrors:
    """Per-dimension mean |error| (action units) of one demo set; `swap` holds the mean |chunk change|."""

    frames: int
    policy: np.ndarray
    mean_action: np.ndarray
    previous_action: np.ndarray
    previous_frames: int
    swap: dict[str, np.ndarray] = field(default_factory=dict)


def _to_batch(items: list[dict]) -> dict:
    return torch.utils.data.default_collate(items)


#: Frames per model call (memory: the point encoder's activations grow with it).
CALL_SIZE = 128


def _chunks(policy, pre, post, batch: dict, noise: torch.Tensor) -> np.ndarray:
    """(B, n_action_steps, A) unnormalized actions of the model from a collated dataset batch."""
    out = []
    for lo in range(0, len(noise), CALL_SIZE):
        part = slice(lo, lo + CALL_SIZE)
        obs = {k: v[part] for k, v in batch.items() if k.startswith("observation.") or k == "task"}
        with torch.no_grad():
            actions = policy.model.generate_actions(pre(obs), noise=noise[part])
        out.append(post(actions).numpy().astype(np.float64))
    return np.concatenate(out)


def chunk_errors(policy, pre, post, dataset, mean_action: np.ndarray, seed: int = 0) -> ChunkErrors:
    """The check on every frame of `dataset` (loaded with the policy's delta timestamps)."""
    cfg = policy.config
    start, n = cfg.n_obs_steps - 1, cfg.n_action_steps
    items = [dataset[i] for i in range(len(dataset))]
    episodes = np.array([int(it["episode_index"]) for it in items])
    frame_idx = np.array([int(it["frame_index"]) for it in items])
    by_episode = {e: np.flatnonzero(episodes == e) for e in np.unique(episodes)}
    order = sorted(by_episode)
    partner = {e: order[(i + 1) % len(order)] for i, e in enumerate(order)}
    batch = _to_batch(items)
    noise = torch.randn(
        (len(items), cfg.horizon, cfg.action_feature.shape[0]), generator=torch.Generator().manual_seed(seed)
    )
    demo = batch[ACTION][:, start : start + n].numpy().astype(np.float64)
    valid = ~batch["action_is_pad"][:, start : start + n].numpy()
    own = _chunks(policy, pre, post, batch, noise)

    def mae(pred: np.ndarray, rows: np.ndarray) -> np.ndarray:
        mask = valid[rows][..., None]
        return (np.abs(pred[rows] - demo[rows]) * mask).sum((0, 1)) / mask.sum((0, 1)).clip(min=1)

    rows = np.arange(len(items))
    previous_rows = rows[frame_idx >= 1]
    previous = batch[ACTION][:, start - 1 : start].numpy().astype(np.float64) if start >= 1 else None
    if previous is None:  # n_obs_steps == 1: the action window starts at t; read t - 1 from the dataset
        previous = np.stack([dataset[max(i - 1, 0)][ACTION][0].numpy() for i in rows])[:, None]
    errors = ChunkErrors(
        frames=len(rows),
        policy=mae(own, rows),
        mean_action=mae(np.broadcast_to(mean_action, own.shape), rows),
        previous_action=mae(np.broadcast_to(previous, own.shape), previous_rows),
        previous_frames=len(previous_rows),
    )
    if len(order) < 2:
        return errors
    for key in SWAPPED_INPUTS:
        swapped = dict(batch)
        source = np.empty(len(items), dtype=np.int64)
        for e, idx in by_episode.items():
            other = by_episode[partner[e]]
            source[idx] = other[np.minimum(frame_idx[idx], len(other) - 1)]
        swapped[key] = batch[key][torch.as_tensor(source)]
        errors.swap[key] = np.abs(_chunks(policy, pre, post, swapped, noise) - own).mean((0, 1))
    return errors


def load_checkpoint(policy_path: str | Path):
    """(policy in eval mode, preprocessor, postprocessor) of a `pretrained_model` folder."""
    from lerobot.policies.factory import make_pre_post_processors

    from .modeling_affordtraj import AffordTrajPolicy

    policy = AffordTrajPolicy.from_pretrained(str(policy_path))
    policy.eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(policy_path))
    return policy, pre, post


def training_root(policy_path: str | Path) -> Path | None:
    """The dataset root named in the checkpoint's `train_config.json` (None if it names none)."""
    path = Path(policy_path) / "train_config.json"
    if not path.is_file():
        return None
    root = json.loads(path.read_text()).get("dataset", {}).get("root")
    return Path(root) if root else None


def run_check(
    policy_path: str | Path,
    train_root: str | Path,
    held_out_root: str | Path,
    repo_id: str,
    train_episodes: list[int] | None = None,
    held_out_episodes: list[int] | None = None,
    seed: int = 0,
) -> dict[str, ChunkErrors]:
    """{"training": ..., "held-out": ...}: the check on both demo sets (refusals before any model call)."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    check_held_out(train_root, held_out_root)
    policy, pre, post = load_checkpoint(policy_path)
    results = {}
    mean_action = None
    for name, root, episodes in (
        ("training", train_root, train_episodes),
        ("held-out", held_out_root, held_out_episodes),
    ):
        meta = LeRobotDatasetMetadata(repo_id, root=root)
        check_features(policy.config, meta, root)
        if mean_action is None:  # the training demos' mean action is the trivial answer for both sets
            mean_action = np.asarray(meta.stats[ACTION]["mean"], dtype=np.float64)
        delta = resolve_delta_timestamps(policy.config, meta)
        dataset = LeRobotDataset(repo_id, root=root, episodes=episodes, delta_timestamps=delta)
        pre.reset()
        results[name] = chunk_errors(policy, pre, post, dataset, mean_action, seed)
    return results


def markdown(results: dict[str, ChunkErrors], action_names: list[str]) -> str:
    """The check's table: one row per (demo set, predictor), one column per action dimension."""
    head = "| demos | predictor | frames | " + " | ".join(action_names) + " |"
    lines = [head, "|---" * (3 + len(action_names)) + "|"]
    for name, r in results.items():
        rows = [
            ("policy chunk", r.frames, r.policy),
            ("mean action", r.frames, r.mean_action),
            ("previous action held", r.previous_frames, r.previous_action),
        ]
        rows += [(f"change, {key.split('.')[-1]} swapped", r.frames, v) for key, v in r.swap.items()]
        for label, frames, values in rows:
            lines.append(f"| {name} | {label} | {frames} | " + " | ".join(f"{v:.3f}" for v in values) + " |")
    return "\n".join(lines)
