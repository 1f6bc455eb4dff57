"""Test helpers that build policies the way LeRobot's factory does (no shortcuts around it)."""

import torch
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig

#: A very small network for fast unit tests (the presets are tested separately).
TINY = dict(
    preset="small",
    down_dims=(16, 32),
    diffusion_step_embed_dim=16,
    pointcloud_encoder_dims=(16, 32),
    pointcloud_feature_dim=16,
    state_mlp_dims=(16, 16),
    static_affordance_hidden_dim=32,
    static_affordance_feature_dim=16,
    trajectory_d_model=16,
    trajectory_ff_dim=32,
    device="cpu",
)


def make_tiny_policy(dataset, **overrides):
    cfg = AffordTrajConfig(**{**TINY, **overrides})
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    return policy, pre, post


def frame_observation(dataset, index: int) -> dict:
    """One unbatched observation (what an env or robot adapter hands the preprocessor)."""
    item = dataset[index]
    return {k: v for k, v in item.items() if k.startswith("observation.")}


def training_batch(dataset, policy, indices=(0, 5, 30, 40)) -> dict:
    """A collated training batch with the policy's delta timestamps, as lerobot-train builds it."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    delta = resolve_delta_timestamps(policy.config, dataset.meta)
    ds = LeRobotDataset(dataset.repo_id, root=dataset.root, delta_timestamps=delta)
    items = [ds[i] for i in indices]
    return torch.utils.data.default_collate(items)
