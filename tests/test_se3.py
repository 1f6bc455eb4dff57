"""SE(3) helpers and propagation, against 4x4 matrices (1e-6)."""

import pytest
import torch

from lerobot_affordtraj.affordance.se3 import (
    pose_apply,
    pose_compose,
    pose_in_frame,
    pose_inverse,
    pose_to_matrix,
    propagate,
    quat_canonical,
    quat_normalize,
)


def random_poses(*shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    q = quat_canonical(quat_normalize(torch.randn(*shape, 4, generator=g, dtype=torch.float64)))
    t = torch.randn(*shape, 3, generator=g, dtype=torch.float64)
    return torch.cat([t, q], dim=-1)


def test_propagation_equals_applying_each_se3_to_homogeneous_point():
    poses = random_poses(8, 5)  # batch 8, k = 0..4
    c = torch.randn(8, 3, dtype=torch.float64)
    c_h = torch.cat([c, torch.ones(8, 1, dtype=torch.float64)], dim=-1)
    expected = (pose_to_matrix(poses) @ c_h[:, None, :, None])[..., :3, 0]
    torch.testing.assert_close(propagate(poses, c), expected, atol=1e-6, rtol=0)


def test_target_frame_conversion_inverts():
    src, tgt = random_poses(16, seed=1), random_poses(16, seed=2)
    rel = pose_in_frame(tgt, src)
    torch.testing.assert_close(pose_compose(tgt, rel), src, atol=1e-6, rtol=0)
    expected = torch.linalg.inv(pose_to_matrix(tgt)) @ pose_to_matrix(src)
    torch.testing.assert_close(pose_to_matrix(rel), expected, atol=1e-6, rtol=0)


def test_inverse_and_compose_match_matrices():
    a, b = random_poses(10, seed=3), random_poses(10, seed=4)
    torch.testing.assert_close(pose_to_matrix(pose_compose(a, b)), pose_to_matrix(a) @ pose_to_matrix(b), atol=1e-6, rtol=0)
    torch.testing.assert_close(pose_to_matrix(pose_inverse(a)), torch.linalg.inv(pose_to_matrix(a)), atol=1e-6, rtol=0)
    p = torch.randn(10, 3, dtype=torch.float64)
    torch.testing.assert_close(pose_apply(pose_inverse(a), pose_apply(a, p)), p, atol=1e-6, rtol=0)


def test_sign_canonical_quaternion_is_the_same_rotation():
    pose = random_poses(6, seed=5)
    flipped = torch.cat([pose[:, :3], -pose[:, 3:]], dim=-1)
    torch.testing.assert_close(pose_to_matrix(pose), pose_to_matrix(flipped), atol=1e-12, rtol=0)
    assert (quat_canonical(flipped[:, 3:])[:, 0] >= 0).all()


def test_bad_quaternion_raises():
    with pytest.raises(ValueError, match="zero norm or NaN"):
        quat_normalize(torch.zeros(2, 4))
    with pytest.raises(ValueError, match="zero norm or NaN"):
        quat_normalize(torch.tensor([[float("nan"), 0, 0, 1.0]]))
