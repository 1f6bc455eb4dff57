"""Pose-trajectory diffusion: unit, sign-canonical outputs; deterministic DDIM; bad history rejected.

(The learning test on constant-velocity data belongs to issue #3 and is not in yet: 600 steps at batch 64
reach 15-33 mm at k=1..4, not yet better than holding the last pose.)
"""

import pytest
import torch

from lerobot_affordtraj.affordance.se3 import pose_compose, quat_canonical, quat_normalize
from lerobot_affordtraj.nn.pose_trajectory import PoseTrajectoryDiffusion


def axis_angle_quat(v: torch.Tensor) -> torch.Tensor:
    angle = v.norm(dim=-1, keepdim=True)
    axis = v / angle.clamp_min(1e-12)
    return torch.cat([torch.cos(angle / 2), axis * torch.sin(angle / 2)], dim=-1)


def constant_velocity_batch(b: int, g: torch.Generator, steps: int = 6):
    """Poses T_k = D^k T_0 for a fixed per-step motion D (constant linear and angular velocity)."""
    t0 = (torch.rand(b, 3, generator=g) - 0.5) * 0.1
    q0 = quat_canonical(quat_normalize(torch.tensor([1.0, 0, 0, 0]) + 0.3 * torch.randn(b, 4, generator=g)))
    step_t = (torch.rand(b, 3, generator=g) - 0.5) * 0.02
    step_q = axis_angle_quat((torch.rand(b, 3, generator=g) - 0.5) * 0.1)
    delta = torch.cat([step_t, step_q], dim=-1)
    poses = [torch.cat([t0, q0], dim=-1)]
    for _ in range(steps - 1):
        poses.append(pose_compose(delta, poses[-1]))
    poses = torch.stack(poses, dim=1)
    return poses[:, :2], poses[:, 2:]


def small_model(**kw):
    return PoseTrajectoryDiffusion(translation_scale=0.05, **kw)


def test_samples_are_unit_and_sign_canonical_and_deterministic():
    torch.manual_seed(0)
    model = small_model()
    history, _ = constant_velocity_batch(8, torch.Generator().manual_seed(1))
    a = model.sample(history, generator=torch.Generator().manual_seed(3))
    b = model.sample(history, generator=torch.Generator().manual_seed(3))
    c = model.sample(history, generator=torch.Generator().manual_seed(4))
    assert a.shape == (8, 4, 7)
    torch.testing.assert_close(a[..., 3:].norm(dim=-1), torch.ones(8, 4))
    assert (a[..., 3] >= 0).all()
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_bad_history_raises():
    model = small_model()
    good, _ = constant_velocity_batch(2, torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="expected \\(B, 2, 7\\)"):
        model.sample(good[:, :1])
    bad = good.clone()
    bad[0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        model.sample(bad)
    bad = good.clone()
    bad[0, 1, 3:] *= 2
    with pytest.raises(ValueError, match="non-unit quaternions"):
        model.sample(bad)
