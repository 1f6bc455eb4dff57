"""Processors: LeRobot's standard steps kept, geometry normalized in one shared frame, round trip."""

import pytest
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_affordtraj.constants import (
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
)
from lerobot_affordtraj.processors.geometry_normalizer import (
    GEOMETRY_NORMALIZER_NAME,
    AffordTrajGeometryNormalizerStep,
)

from .helpers import frame_observation, make_tiny_policy


def test_standard_steps_are_kept(synthetic_dataset):
    _, pre, post = make_tiny_policy(synthetic_dataset)
    names = [type(s).__name__ for s in pre.steps]
    assert names == [
        "RenameObservationsProcessorStep",
        "AddBatchDimensionProcessorStep",
        "AffordTrajAnchorStep",
        "DeviceProcessorStep",
        "NormalizerProcessorStep",
        "AffordTrajGeometryNormalizerStep",
    ]
    assert [type(s).__name__ for s in post.steps] == ["UnnormalizerProcessorStep", "DeviceProcessorStep"]


def test_geometry_shares_the_point_cloud_frame(synthetic_dataset):
    """A contact point equal to a cloud point is normalized to exactly that point's normalized xyz."""
    _, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 7)
    obs[OBS_CONTACT_POINT] = obs[OBS_POINTCLOUD][10, :3].clone()
    out = pre(obs)
    assert out[OBS_POINTCLOUD].shape == (1, 64, 6)
    torch.testing.assert_close(out[OBS_CONTACT_POINT][0], out[OBS_POINTCLOUD][0, 10, :3])
    # The dataset's clouds land in [-1, 1] (the widest axis spans it; one scale for x, y, z).
    assert out[OBS_POINTCLOUD].abs().max() <= 1 + 1e-5
    stats = synthetic_dataset.meta.stats[OBS_POINTCLOUD]
    lo, hi = torch.as_tensor(stats["min"]).float(), torch.as_tensor(stats["max"]).float()
    centre, scale = (lo[:3] + hi[:3]) / 2, (hi[:3] - lo[:3]).max() / 2
    torch.testing.assert_close(
        out[OBS_AFFORDANCE_TRAJECTORY][0], (obs[OBS_AFFORDANCE_TRAJECTORY] - centre) / scale
    )
    torch.testing.assert_close(
        out[OBS_POINTCLOUD][0, :, 3:], 2 * (obs[OBS_POINTCLOUD][:, 3:] - lo[3:]) / (hi[3:] - lo[3:]) - 1
    )


def test_rigid_maths_commutes_with_normalization(synthetic_dataset):
    """Propagating the normalized contact through normalized poses = normalizing the metric result."""
    from lerobot_affordtraj.geometry.se3 import pose_apply, pose_inverse, propagate

    _, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 9)
    out = pre(obs)

    def tau(o):
        c_obj = pose_apply(pose_inverse(o[OBS_OBJECT_POSE]), o[OBS_CONTACT_POINT])
        return propagate(o[OBS_OBJECT_POSE_TRAJECTORY], c_obj)

    metric = tau(obs)
    torch.testing.assert_close(
        metric, obs[OBS_AFFORDANCE_TRAJECTORY], atol=1e-5, rtol=0
    )  # dataset is consistent
    step = pre.steps[-1]
    torch.testing.assert_close(
        tau({k: v[0] for k, v in out.items() if torch.is_tensor(v)}),
        step.normalize_points(metric),
        atol=1e-5,
        rtol=0,
    )


def test_quaternions_pass_through_translations_scaled(synthetic_dataset):
    _, pre, _ = make_tiny_policy(synthetic_dataset, conditioning="spot")
    obs = frame_observation(synthetic_dataset, 7)
    out = pre(obs)
    torch.testing.assert_close(
        out[OBS_OBJECT_POSE_TRAJECTORY][0, :, 3:], obs[OBS_OBJECT_POSE_TRAJECTORY][:, 3:]
    )
    assert not torch.allclose(
        out[OBS_OBJECT_POSE_TRAJECTORY][0, :, :3], obs[OBS_OBJECT_POSE_TRAJECTORY][:, :3]
    )


def test_state_is_min_max_normalized(synthetic_dataset):
    _, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 7)
    out = pre(obs)
    stats = synthetic_dataset.meta.stats[OBS_STATE]
    lo, hi = torch.as_tensor(stats["min"]).float(), torch.as_tensor(stats["max"]).float()
    torch.testing.assert_close(out[OBS_STATE][0], 2 * (obs[OBS_STATE] - lo) / (hi - lo).clamp_min(1e-8) - 1)


def test_saved_and_reloaded_processors_match(synthetic_dataset, tmp_path):
    policy, pre, post = make_tiny_policy(synthetic_dataset)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert f"policy_preprocessor_step_5_{GEOMETRY_NORMALIZER_NAME}.safetensors" in files
    pre2, post2 = make_pre_post_processors(policy.config, pretrained_path=str(tmp_path))
    obs = frame_observation(synthetic_dataset, 11)
    a, b = pre(dict(obs)), pre2(dict(obs))
    for key in a:
        if isinstance(a[key], torch.Tensor):
            torch.testing.assert_close(a[key], b[key])
    action = torch.randn(1, 4)
    torch.testing.assert_close(post(action), post2(action))


def test_geometry_step_without_stats_raises(synthetic_dataset):
    _, pre, _ = make_tiny_policy(synthetic_dataset)
    step = AffordTrajGeometryNormalizerStep(feature_shapes=pre.steps[-1].feature_shapes)
    with pytest.raises(ValueError, match="has no 'observation.pointcloud' stats"):
        step.observation({OBS_POINTCLOUD: torch.zeros(1, 64, 6)})
