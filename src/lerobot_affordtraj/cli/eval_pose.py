"""`affordtraj-eval-pose`: the pose-prediction table of a checkpoint on held-out demos.

    affordtraj-eval-pose --policy.path=outputs/train/checkpoints/last/pretrained_model \
        --dataset.repo_id=local/pushcube_heldout --dataset.root=data/pushcube_heldout \
        --output_dir=outputs/eval_pose

Translation (mm) and rotation (deg) error at each k = 1..H of the checkpoint's pose model, of holding
the last pose and of constant-velocity extrapolation, with 95 % intervals (bootstrap over episodes),
on all frames, on the frames where the object moves, and around the onset of its motion; once with
the ground-truth pose history and once with tracker-like noise on it (`--history_noise_mm`,
`--history_noise_deg`; the pose model is told that history is tracked, `pose_tracked_history`, as a
policy fed by a 6-D tracker is configured). Writes `pose_eval.md` (tables), `pose_eval.json` (every
number) and `pose_eval.png` (error against episode step t for each k). See `lerobot_affordtraj.pose_eval`.
"""

import json
import logging
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

import draccus
import torch

from ..constants import OBS_OBJECT_POSE, OBS_STATE, OBS_TARGET_POSE
from ..plots import pyplot, save_figure
from ..pose_eval import (
    FRAME_SETS,
    PREDICTORS,
    TRIVIAL,
    beats_trivial,
    episode_errors,
    per_step_curves,
    perturb_history,
    read_episodes,
    summarize,
)
from ..progress import progress
from .help_text import documented

logger = logging.getLogger(__name__)


@dataclass
class PolicyRef:
    """Args:
    path: A checkpoint directory (`.../checkpoints/<step>/pretrained_model`) with the policy and its
        processors.
    """

    path: str | None = None


@dataclass
class EvalPoseDatasetConfig:
    """Args:
    repo_id: Dataset repo id (held-out demos no training or tuning saw).
    root: Local dataset directory.
    episodes: Episodes to evaluate (None: all).
    """

    repo_id: str = "local/heldout"
    root: str | None = None
    episodes: list[int] | None = None


@documented
@dataclass
class EvalPoseConfig:
    """Args:
    policy: The checkpoint (`--policy.path`); its conditioning must have a pose model ("traj", "spot" or
        "full").
    dataset: The held-out demos.
    output_dir: Where pose_eval.md / .json / .png are written (created; existing files are replaced).
    history_noise_mm: Std (mm, per axis) of the translation noise of the noisy-history run (0: skip that run).
    history_noise_deg: Std (deg, random axis) of the rotation noise of the noisy-history run.
    noise_seed: Seed of the injected history noise.
    moving_mm: A frame is "moving" when the object moves more than this within the next H steps.
    bootstrap: Bootstrap resamples for the intervals.
    device: Torch device of the pose model.
    """

    policy: PolicyRef = field(default_factory=PolicyRef)
    dataset: EvalPoseDatasetConfig = field(default_factory=EvalPoseDatasetConfig)
    output_dir: str = "outputs/eval_pose"
    history_noise_mm: float = 2.0
    history_noise_deg: float = 1.0
    noise_seed: int = 0
    moving_mm: float = 2.0
    bootstrap: int = 2000
    device: str = "cpu"


class PosePredictor:
    """The checkpoint's pose model as the policy calls it: raw world poses in, world poses (m) out."""

    def __init__(self, path: str, device: str = "cpu"):
        from lerobot.policies.factory import make_pre_post_processors
        from lerobot.processor import NormalizerProcessorStep

        from ..modeling_affordtraj import AffordTrajPolicy
        from ..processors.geometry_normalizer import AffordTrajGeometryNormalizerStep

        if not Path(path).is_dir():
            raise ValueError(
                f"--policy.path={path} is not a directory; give a checkpoint's pretrained_model folder."
            )
        self.policy = AffordTrajPolicy.from_pretrained(path).to(device).eval()
        config = self.policy.config
        if self.policy.model.pose_model is None:
            raise ValueError(
                f"the checkpoint at {path} has conditioning={config.conditioning!r}, which has no pose "
                "model; only 'traj', 'spot' and 'full' checkpoints predict poses."
            )
        pre, _ = make_pre_post_processors(config, pretrained_path=path)
        self.geometry = next(s for s in pre.steps if isinstance(s, AffordTrajGeometryNormalizerStep))
        self.normalizer = next(s for s in pre.steps if isinstance(s, NormalizerProcessorStep))
        self.horizon, self.device = config.affordance_horizon, device

    @torch.no_grad()
    def __call__(self, history: torch.Tensor, target: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        from lerobot.processor import TransitionKey

        obs = {OBS_OBJECT_POSE: history.float(), OBS_TARGET_POSE: target.float(), OBS_STATE: state.float()}
        obs = self.normalizer({TransitionKey.OBSERVATION: obs})[TransitionKey.OBSERVATION]
        obs = self.geometry.observation(obs)
        batch = {k: v.to(self.device) for k, v in obs.items()}
        poses = self.policy.model.predict_future_poses(batch).cpu().double()
        return torch.cat([self.geometry.unnormalize_points(poses[..., :3]), poses[..., 3:]], dim=-1)


def _fmt(cell: dict) -> str:
    return f"{cell['mean']:.2f} [{cell['lo']:.2f}, {cell['hi']:.2f}]"


def markdown_tables(results: dict, horizon: int) -> str:
    """One table per history condition and frame set: rows predictors and differences, columns k."""
    lines = []
    for history, summary in results.items():
        for frame_set in FRAME_SETS:
            lines += [
                f"### {history} history, {frame_set} frames ({summary[frame_set]['frames']} frames)",
                "",
            ]
            head = " | ".join(f"k={k + 1}" for k in range(horizon))
            for metric, unit in (("translation_mm", "translation (mm)"), ("rotation_deg", "rotation (deg)")):
                lines += [f"| {unit} | {head} |", "|---" * (horizon + 1) + "|"]
                cells = summary[frame_set][metric]
                for row in (*PREDICTORS, *(f"model-{p}" for p in TRIVIAL)):
                    lines.append(
                        f"| {row} | "
                        + " | ".join(_fmt(cells[f"k={k + 1}"][row]) for k in range(horizon))
                        + " |"
                    )
                lines.append("")
            verdict = all(beats_trivial(summary, frame_set, m) for m in ("translation_mm", "rotation_deg"))
            lines += [
                (
                    f"Model beats both trivial predictors at every k (paired 95 % interval < 0), "
                    f"translation and rotation: **{'yes' if verdict else 'no'}**"
                ),
                "",
            ]
    return "\n".join(lines)


def plot_per_step(curves: dict, path: Path, title: str) -> None:
    """Error against episode step t, one panel per k and metric (the paper's per-episode-step figure)."""
    plt = pyplot()
    histories = list(curves)
    horizon = next(iter(curves.values()))["translation_mm"]["model"].shape[1]
    fig, axes = plt.subplots(
        2 * len(histories),
        horizon,
        figsize=(3.2 * horizon, 2.6 * 2 * len(histories)),
        squeeze=False,
        sharex=True,
    )
    for h, history in enumerate(histories):
        for m, (metric, unit) in enumerate((("translation_mm", "mm"), ("rotation_deg", "deg"))):
            for k in range(horizon):
                ax = axes[2 * h + m, k]
                for p in PREDICTORS:
                    ax.plot(curves[history][metric][p][:, k], label=p, lw=1.2)
                ax.set_title(f"{history} history, k={k + 1}", fontsize=9)
                ax.set_ylabel(f"{metric.split('_')[0]} error ({unit})", fontsize=8)
                ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("episode step t")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=110)


def run(cfg: EvalPoseConfig) -> dict:
    """Evaluate and write the outputs; returns the JSON record."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if cfg.policy.path is None:
        raise ValueError("give the checkpoint: --policy.path=<.../pretrained_model>.")
    if cfg.dataset.root is not None and not Path(cfg.dataset.root).is_dir():
        raise ValueError(f"--dataset.root={cfg.dataset.root} is not a directory.")
    predictor = PosePredictor(cfg.policy.path, cfg.device)
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    episodes = read_episodes(dataset, cfg.dataset.episodes)
    runs = {"ground-truth": (0.0, 0.0)}
    if cfg.history_noise_mm or cfg.history_noise_deg:
        runs[f"noisy ({cfg.history_noise_mm:g} mm, {cfg.history_noise_deg:g} deg)"] = (
            cfg.history_noise_mm,
            cfg.history_noise_deg,
        )
    results, curves = {}, {}
    for name, (mm, deg) in runs.items():
        # As a policy fed by a 6-D tracker is configured: the pose model is told its history is tracked.
        predictor.policy.config.pose_tracked_history = bool(mm or deg)
        rng = torch.Generator().manual_seed(cfg.noise_seed)
        errors = []
        for episode in progress(episodes, desc=f"pose eval, {name} history", unit="episode"):
            seen = perturb_history(episode.object_pose, mm, deg, rng) if (mm or deg) else None
            errors.append(episode_errors(episode, predictor.horizon, predictor, seen, cfg.moving_mm))
        results[name] = summarize(errors, predictor.horizon, cfg.bootstrap, cfg.noise_seed)
        curves[name] = {
            m: per_step_curves(errors, predictor.horizon, m) for m in ("translation_mm", "rotation_deg")
        }
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "checkpoint": str(cfg.policy.path),
        "dataset": {
            "repo_id": cfg.dataset.repo_id,
            "root": cfg.dataset.root,
            "episodes": [e.index for e in episodes],
        },
        "settings": asdict(cfg),
        "policy": {
            k: getattr(predictor.policy.config, k)
            for k in ("conditioning", "pose_denoiser", "pose_num_inference_steps", "pose_condition_on_state")
        },
        "tracked_history": {name: bool(mm or deg) for name, (mm, deg) in runs.items()},
        "results": results,
        "beats_trivial_on_moving_frames": {
            name: {m: beats_trivial(s, "moving", m) for m in ("translation_mm", "rotation_deg")}
            for name, s in results.items()
        },
    }
    (out / "pose_eval.json").write_text(json.dumps(record, indent=2))
    title = f"{cfg.dataset.repo_id}: {len(episodes)} episodes, {Path(cfg.policy.path)}"
    (out / "pose_eval.md").write_text(
        f"# Pose prediction, {title}\n\n" + markdown_tables(results, predictor.horizon)
    )
    plot_per_step(curves, out / "pose_eval.png", title)
    return record


@draccus.wrap()
def main(cfg: EvalPoseConfig) -> None:
    logging.basicConfig(level=logging.INFO)
    try:
        record = run(cfg)
    except ValueError as e:
        print(f"affordtraj-eval-pose: {e}", file=sys.stderr)
        sys.exit(2)
    out = Path(cfg.output_dir)
    print((out / "pose_eval.md").read_text())
    print(f"wrote {out / 'pose_eval.md'}, {out / 'pose_eval.json'}, {out / 'pose_eval.png'}")
    for name, verdict in record["beats_trivial_on_moving_frames"].items():
        print(f"{name} history, moving frames: beats hold-last and constant velocity at every k: {verdict}")


if __name__ == "__main__":
    main()
