"""`affordtraj-show`: a PNG or MP4 of the point cloud, the anchor contact c and the trajectory tau.

Dataset frame (labels: c and tau from the dataset, green):

    affordtraj-show --dataset.repo_id=local/x --dataset.root=data/x --episode=0 --frame=5 --output=frame.png

A whole dataset episode with the policy's own c (anchor step) and tau (pose model) next to the labels:

    affordtraj-show --dataset.repo_id=... --dataset.root=... --episode=0 --policy.path=CKPT --output=ep.mp4

An eval episode in an env (the policy acts; c and tau are what it was conditioned on):

    affordtraj-show --env.type=affordtraj_synthetic --seed=10000 --policy.path=CKPT --output=eval.mp4

`--output` ending in .png draws `--frame` only; .mp4 draws every frame of the episode.
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch

from ..constants import (
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_TARGET_POSE,
)
from ..visualize import draw_affordance, write_png, write_video
from .help_text import documented

logger = logging.getLogger(__name__)


@dataclass
class ShowDatasetConfig:
    """Args:
    repo_id: Dataset repo id (None: no dataset, use `env_type`).
    root: Local dataset directory.
    """

    repo_id: str | None = None
    root: str | None = None


@dataclass
class ShowPolicyConfig:
    """Args:
    path: Checkpoint directory (`.../pretrained_model`) whose preprocessor and pose model make c and tau.
    """

    path: str | None = None


@dataclass
class ShowEnvConfig:
    """Args:
    type: A `lerobot-eval` env type (e.g. affordtraj_synthetic, maniskill); None: dataset mode.
    task: Env task (None: the env's default).
    """

    type: str | None = None
    task: str | None = None


@documented
@dataclass
class ShowConfig:
    """Args:
    dataset: Dataset to draw from.
    policy: Optional policy checkpoint (required in env mode).
    env: Env to run one episode in (with the policy).
    episode: Dataset episode index.
    frame: Frame within the episode for a PNG.
    seed: Env seed of the eval episode.
    output: .png (one frame) or .mp4 (the episode).
    fps: Video frame rate.
    """

    dataset: ShowDatasetConfig = field(default_factory=ShowDatasetConfig)
    policy: ShowPolicyConfig = field(default_factory=ShowPolicyConfig)
    env: ShowEnvConfig = field(default_factory=ShowEnvConfig)
    episode: int = 0
    frame: int = 0
    seed: int = 10_000
    output: str = "outputs/affordance.png"
    fps: int = 10


class PolicyTracer:
    """Runs a checkpoint's preprocessor + policy and reports c and tau in metres for each step."""

    def __init__(self, path: str):
        from lerobot.policies.factory import make_pre_post_processors

        from ..modeling_affordtraj import AffordTrajPolicy
        from ..processors.anchor_step import AffordTrajAnchorStep
        from ..processors.geometry_normalizer import AffordTrajGeometryNormalizerStep

        self.policy = AffordTrajPolicy.from_pretrained(path).eval()
        self.pre, self.post = make_pre_post_processors(self.policy.config, pretrained_path=path)
        self.anchor = next(s for s in self.pre.steps if isinstance(s, AffordTrajAnchorStep))
        self.geometry = next(s for s in self.pre.steps if isinstance(s, AffordTrajGeometryNormalizerStep))

    def step(self, observation: dict) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(action (A,), c (3,) or None, tau (H, 3) or None) for one raw observation (batch 1)."""
        batch = self.pre(observation)
        with torch.inference_mode():
            action, tau = self.policy.select_action_and_trajectory(batch)
            action = self.post(action)
        metres = self.geometry.unnormalize_points
        contact = batch.get(OBS_CONTACT_POINT)
        contact = None if contact is None else metres(contact.reshape(-1, 3)[0].cpu()).numpy()
        tau = metres(tau[0].cpu()).numpy() if tau is not None and tau.shape[-1] == 3 else None
        return action[0].cpu().numpy(), contact, tau


def _dataset_frames(cfg: ShowConfig) -> list[np.ndarray]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..geometry.se3 import pose_apply, pose_inverse, propagate

    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    ep = dataset.meta.episodes[cfg.episode]
    lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    indices = range(lo, hi) if cfg.output.endswith(".mp4") else [lo + cfg.frame]
    if lo + cfg.frame >= hi:
        raise ValueError(f"episode {cfg.episode} has {hi - lo} frames; --frame={cfg.frame} is past its end.")
    tracer = PolicyTracer(cfg.policy.path) if cfg.policy.path else None
    images = []
    for i in range(lo, hi) if tracer else indices:  # the policy needs the history from the start
        item = dataset[i]
        ref_c = item.get(OBS_CONTACT_POINT)
        ref_tau = item.get(OBS_AFFORDANCE_TRAJECTORY)
        if ref_tau is None and OBS_OBJECT_POSE_TRAJECTORY in item and ref_c is not None:
            ref_tau = propagate(
                item[OBS_OBJECT_POSE_TRAJECTORY], pose_apply(pose_inverse(item[OBS_OBJECT_POSE]), ref_c)
            )
        c, tau = ref_c, None
        if tracer is not None:
            obs = {
                k: v
                for k, v in item.items()
                if k.startswith("observation.") and k not in (OBS_CONTACT_POINT, OBS_TARGET_POSE)
            }
            obs = {k: v.unsqueeze(0) for k, v in obs.items()}
            obs["observation.episode_step"] = torch.tensor([[float(i - lo)]])
            _, c, tau = tracer.step({**obs, "task": [item["task"]]})
        if i in indices:
            images.append(
                draw_affordance(
                    item[OBS_POINTCLOUD].numpy(),
                    None if c is None else np.asarray(c),
                    tau,
                    None if ref_tau is None else np.asarray(ref_tau),
                    title=f"ep {cfg.episode} t {i - lo}",
                )
            )
    return images


def _env_frames(cfg: ShowConfig) -> list[np.ndarray]:
    from lerobot.envs.factory import make_env_config
    from lerobot.envs.utils import preprocess_observation

    if not cfg.policy.path:
        raise ValueError("env mode needs --policy.path (the policy acts in the env).")
    env_cfg = make_env_config(cfg.env.type, **({"task": cfg.env.task} if cfg.env.task else {}))
    env = env_cfg.create_envs(1)[cfg.env.type][0]
    tracer = PolicyTracer(cfg.policy.path)
    obs, _ = env.reset(seed=[cfg.seed])
    images, done, t = [], False, 0
    task = list(env.call("task_description"))
    while not done:
        raw_cloud = obs["pointcloud"][0]
        batch = preprocess_observation(obs)
        action, c, tau = tracer.step({**batch, "task": task})
        images.append(draw_affordance(raw_cloud, c, tau, title=f"seed {cfg.seed} t {t}"))
        obs, _, terminated, truncated, info = env.step(action[None])
        done, t = bool(terminated[0] or truncated[0]), t + 1
    success = bool(np.asarray(info.get("is_success", [False])).reshape(-1)[0])
    logger.info("episode seed %d: %d steps, success=%s", cfg.seed, t, success)
    print(f"episode seed {cfg.seed}: {t} steps, success={success}")
    env.close()
    return images


@draccus.wrap()
def main(cfg: ShowConfig) -> None:
    logging.basicConfig(level=logging.INFO)
    if (cfg.dataset.repo_id is None) == (cfg.env.type is None):
        raise ValueError(
            "give exactly one of --dataset.repo_id (dataset frames) or --env.type (an eval episode)."
        )
    if not (cfg.output.endswith(".png") or cfg.output.endswith(".mp4")):
        raise ValueError(f"--output must end in .png or .mp4, got {cfg.output!r}.")
    images = _dataset_frames(cfg) if cfg.dataset.repo_id else _env_frames(cfg)
    if cfg.output.endswith(".png"):
        index = 0 if cfg.dataset.repo_id else min(cfg.frame, len(images) - 1)
        path = write_png(images[index], cfg.output)
    else:
        path = write_video(images, cfg.output, fps=cfg.fps)
    print(f"wrote {Path(path).resolve()}")


if __name__ == "__main__":
    main()
