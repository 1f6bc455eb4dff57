"""Pose-prediction evaluation: the pose model against the trivial predictors on held-out demos.

For every frame t of every episode, each predictor gets the pose history (frames t-1, t; the first
frame repeated at t = 0, as the policy's observation queue does) and predicts the next H poses;
the error at each k = 1..H against the dataset's pose at t + k (only where t + k is inside the
episode) is the translation distance (mm) and the rotation angle (deg), in the world (point-cloud)
frame, after undoing the geometry normalization.

Predictors: "model" (the checkpoint's pose model, exactly as the policy calls it at inference),
"hold" (the last pose repeated) and "constant_velocity" (the last motion repeated, `se3.constant_velocity`).

Frame sets: "all"; "moving" (the ground-truth translation moves > `moving_mm` within the next H steps);
"onset" (the frames around the first motion of the object, a proxy of first contact: from H steps
before the first frame whose pose is > `moving_mm` from the first one, to 3 steps after it).

Intervals: 95 % percentile bootstrap over episodes (frames of one episode are correlated), for the
mean error of each predictor and for the paired difference model - trivial predictor.
"""

import warnings
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from .constants import OBS_OBJECT_POSE, OBS_STATE, OBS_TARGET_POSE
from .geometry.se3 import constant_velocity, perturb_poses, quat_angle_deg

PREDICTORS = ("model", "hold", "constant_velocity")
TRIVIAL = ("hold", "constant_velocity")
FRAME_SETS = ("all", "moving", "onset")
#: Frames after the onset of motion that still count as "onset".
ONSET_AFTER = 3


def hold_last(history: Tensor, horizon: int) -> Tensor:
    """(B, H, 7) the last pose of the history repeated."""
    return history[:, -1:].expand(-1, horizon, -1).clone()


@dataclass
class EpisodePoses:
    """One episode's raw (metres, world frame) arrays. object_pose, target_pose (T, 7); state (T, S)."""

    index: int
    object_pose: np.ndarray
    target_pose: np.ndarray
    state: np.ndarray


def read_episodes(dataset, episodes: list[int] | None = None) -> list[EpisodePoses]:
    """The pose, target-frame and state columns of a LeRobotDataset, split by episode."""
    for key in (OBS_OBJECT_POSE, OBS_TARGET_POSE, OBS_STATE):
        if key not in dataset.meta.features:
            raise ValueError(
                f"the dataset at {dataset.root} has no '{key}' feature; pose evaluation needs "
                f"object poses, target frames and the state (an affordtraj dataset)."
            )
    table = dataset.hf_dataset.with_format(None)
    columns = {
        key: np.asarray(table[key], dtype=np.float64) for key in (OBS_OBJECT_POSE, OBS_TARGET_POSE, OBS_STATE)
    }
    episode_index = np.asarray(table["episode_index"])
    chosen = sorted(set(episode_index.tolist())) if episodes is None else list(episodes)
    out = []
    for ep in chosen:
        rows = np.flatnonzero(episode_index == ep)
        if rows.size == 0:
            raise ValueError(
                f"episode {ep} is not in the dataset at {dataset.root} "
                f"(it has episodes {sorted(set(episode_index.tolist()))[:5]}...)."
            )
        out.append(
            EpisodePoses(int(ep), *(columns[k][rows] for k in (OBS_OBJECT_POSE, OBS_TARGET_POSE, OBS_STATE)))
        )
    return out


def perturb_history(
    poses: np.ndarray, noise_mm: float, noise_deg: float, generator: torch.Generator
) -> np.ndarray:
    """Tracker-like noise on (T, 7) poses in metres (`se3.perturb_poses`: per-axis translation std
    `noise_mm`, rotation of std `noise_deg` about a random axis), independent per frame."""
    if noise_mm == 0 and noise_deg == 0:
        return poses
    return perturb_poses(
        torch.as_tensor(poses, dtype=torch.float64), noise_mm / 1000.0, noise_deg, generator
    ).numpy()


def onset_frame(object_pose: np.ndarray, moving_mm: float) -> int | None:
    """First frame whose translation is more than `moving_mm` from the episode's first pose (None: never)."""
    moved = np.flatnonzero(np.linalg.norm(object_pose[:, :3] - object_pose[0, :3], axis=1) * 1000 > moving_mm)
    return int(moved[0]) if moved.size else None


@dataclass
class EpisodeErrors:
    """Errors of one episode. translation_mm, rotation_deg: predictor -> (T, H) (NaN where t + k is past
    the end); valid (T, H); moving, onset (T,) frame masks."""

    index: int
    translation_mm: dict[str, np.ndarray]
    rotation_deg: dict[str, np.ndarray]
    valid: np.ndarray
    moving: np.ndarray
    onset: np.ndarray


def episode_errors(
    episode: EpisodePoses,
    horizon: int,
    predict_model,
    observed_pose: np.ndarray | None = None,
    moving_mm: float = 2.0,
) -> EpisodeErrors:
    """Errors of every predictor at every frame of one episode.

    Args:
        predict_model: callable(history (T, 2, 7), target (T, 2, 7), state (T, 2, S)) -> (T, H, 7)
            predicted world poses, all float64 tensors in metres (normalization is its business).
        observed_pose: (T, 7) the history the predictors see (e.g. with tracker noise); default the
            ground truth. The errors are always against the ground truth.
    """
    gt = episode.object_pose
    seen = gt if observed_pose is None else observed_pose
    n = len(gt)
    idx = np.stack([np.maximum(np.arange(n) - 1, 0), np.arange(n)], axis=1)  # (T, 2) history frames
    as_t = lambda a: torch.as_tensor(a[idx], dtype=torch.float64)
    history = as_t(seen)
    predictions = {
        "model": predict_model(history, as_t(episode.target_pose), as_t(episode.state)),
        "hold": hold_last(history, horizon),
        "constant_velocity": constant_velocity(history, horizon),
    }
    future_idx = np.arange(n)[:, None] + np.arange(1, horizon + 1)[None]
    valid = future_idx < n
    target = torch.as_tensor(gt[np.minimum(future_idx, n - 1)], dtype=torch.float64)
    translation, rotation = {}, {}
    for name, pred in predictions.items():
        pred = pred.to(torch.float64)
        t_err = (pred[..., :3] - target[..., :3]).norm(dim=-1).numpy() * 1000
        r_err = quat_angle_deg(pred[..., 3:], target[..., 3:]).numpy()
        translation[name] = np.where(valid, t_err, np.nan)
        rotation[name] = np.where(valid, r_err, np.nan)
    displacement = np.linalg.norm(gt[np.minimum(future_idx, n - 1), :3] - gt[:, None, :3], axis=-1) * 1000
    moving = (np.where(valid, displacement, 0.0) > moving_mm).any(axis=1)
    onset = np.zeros(n, dtype=bool)
    first = onset_frame(gt, moving_mm)
    if first is not None:
        onset[max(first - horizon, 0) : first + ONSET_AFTER + 1] = True
    return EpisodeErrors(episode.index, translation, rotation, valid, moving, onset)


def _frame_mask(e: EpisodeErrors, frame_set: str) -> np.ndarray:
    return {"all": np.ones_like(e.moving), "moving": e.moving, "onset": e.onset}[frame_set]


def _bootstrap(
    sums: np.ndarray, counts: np.ndarray, rng: np.random.Generator, n_boot: int
) -> tuple[float, float]:
    """95 % percentile interval of sum/count over episodes resampled with replacement."""
    if len(sums) < 2:
        return float("nan"), float("nan")
    pick = rng.integers(0, len(sums), size=(n_boot, len(sums)))
    c = counts[pick].sum(1)
    stats = np.where(c > 0, sums[pick].sum(1) / np.maximum(c, 1), np.nan)
    lo, hi = np.nanpercentile(stats, [2.5, 97.5])
    return float(lo), float(hi)


def summarize(errors: list[EpisodeErrors], horizon: int, n_boot: int = 2000, seed: int = 0) -> dict:
    """Per frame set, metric and k: each predictor's mean with its interval, and the paired difference
    model - trivial with its interval (negative: the model is better).

    Returns: {frame_set: {"frames": n, metric: {"k=1": {predictor: {"mean", "lo", "hi", "n"},
    "model-hold": {"mean", "lo", "hi"}, ...}}}}.
    """
    rng = np.random.default_rng(seed)
    out: dict = {}
    for frame_set in FRAME_SETS:
        entry: dict = {"frames": int(sum(_frame_mask(e, frame_set).sum() for e in errors))}
        for metric, attr in (("translation_mm", "translation_mm"), ("rotation_deg", "rotation_deg")):
            per_k: dict = {}
            for k in range(horizon):
                cell: dict = {}
                masks = [(_frame_mask(e, frame_set) & e.valid[:, k]) for e in errors]
                counts = np.array([m.sum() for m in masks], dtype=float)
                values = {
                    p: [getattr(e, attr)[p][m, k] for e, m in zip(errors, masks, strict=True)]
                    for p in PREDICTORS
                }
                for p in PREDICTORS:
                    sums = np.array([v.sum() for v in values[p]])
                    mean = float(sums.sum() / counts.sum()) if counts.sum() else float("nan")
                    lo, hi = _bootstrap(sums, counts, rng, n_boot)
                    cell[p] = {"mean": mean, "lo": lo, "hi": hi, "n": int(counts.sum())}
                for p in TRIVIAL:
                    sums = np.array([(a - b).sum() for a, b in zip(values["model"], values[p], strict=True)])
                    mean = float(sums.sum() / counts.sum()) if counts.sum() else float("nan")
                    lo, hi = _bootstrap(sums, counts, rng, n_boot)
                    cell[f"model-{p}"] = {"mean": mean, "lo": lo, "hi": hi}
                per_k[f"k={k + 1}"] = cell
            entry[metric] = per_k
        out[frame_set] = entry
    return out


def beats_trivial(summary: dict, frame_set: str = "moving", metric: str = "translation_mm") -> bool:
    """True when at every k the paired interval of model - trivial lies below 0 for both trivial
    predictors."""
    return all(cell_beats_trivial(cell) for cell in summary[frame_set][metric].values())


def cell_beats_trivial(cell: dict) -> bool:
    """True when at one k the paired interval of model - trivial lies below 0 for both trivial predictors."""
    return all(cell[f"model-{p}"]["hi"] < 0 for p in TRIVIAL)


def per_step_curves(errors: list[EpisodeErrors], horizon: int, metric: str = "translation_mm") -> dict:
    """predictor -> (T_max, H) mean error over episodes at each episode step t (NaN where none)."""
    t_max = max(len(e.valid) for e in errors)
    out = {}
    for p in PREDICTORS:
        stack = np.full((len(errors), t_max, horizon), np.nan)
        for i, e in enumerate(errors):
            stack[i, : len(e.valid)] = getattr(e, metric)[p]
        with warnings.catch_warnings():  # steps no episode reaches are NaN, by design
            warnings.simplefilter("ignore", RuntimeWarning)
            out[p] = np.nanmean(stack, axis=0)
    return out


def _row(cells: dict, predictor: str, bold: bool = False) -> str:
    values = []
    for cell in cells.values():
        text = f"{cell[predictor]['mean']:.2f}"
        values.append(f"**{text}**" if bold and cell_beats_trivial(cell) else text)
    return " / ".join(values)


def summary_table(evaluations: dict[str, dict], frame_set: str = "moving") -> tuple[str, list[str]]:
    """One markdown table of several `affordtraj-eval-pose` results (task -> its `pose_eval.json`): per task
    and history, the mean errors at k = 1..H of the model, hold-last and constant velocity on `frame_set`
    frames, the model's entries in bold where it beats both (paired 95 % interval of the difference below 0).

    Returns the table and the misses: one line per (task, history, metric) where the model does not beat
    both at every k, with the k that it misses.
    """
    header = (
        "| task | history | frames | translation (mm): model | hold-last | constant velocity "
        "| rotation (°): model | hold-last | constant velocity |"
    )
    lines = [header, "|---" * 9 + "|"]
    misses = []
    for task, evaluation in evaluations.items():
        for history, sets in evaluation["results"].items():
            entry = sets[frame_set]
            cols = []
            for metric in ("translation_mm", "rotation_deg"):
                cells = entry[metric]
                cols += [
                    _row(cells, "model", bold=True),
                    _row(cells, "hold"),
                    _row(cells, "constant_velocity"),
                ]
                missed = [k for k, cell in cells.items() if not cell_beats_trivial(cell)]
                if missed:
                    misses.append(f"{task}, {history} history, {metric}: not at {', '.join(missed)}")
            lines.append(f"| {task} | {history} | {entry['frames']} | " + " | ".join(cols) + " |")
    return "\n".join(lines) + "\n", misses
