"""SE(3) helpers and propagation, against 4x4 matrices (1e-6)."""

import pytest
import torch

from lerobot_affordtraj.geometry.se3 import (
    pose_apply,
    pose_compose,
    pose_in_frame,
    pose_inverse,
    pose_to_matrix,
    propagate,
    quat_canonical,
    quat_mul,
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
    torch.testing.assert_close(
        pose_to_matrix(pose_compose(a, b)), pose_to_matrix(a) @ pose_to_matrix(b), atol=1e-6, rtol=0
    )
    torch.testing.assert_close(
        pose_to_matrix(pose_inverse(a)), torch.linalg.inv(pose_to_matrix(a)), atol=1e-6, rtol=0
    )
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


def test_rotation_vectors_round_trip_and_small_angles():
    from lerobot_affordtraj.geometry.se3 import quat_angle_deg, quat_to_rotvec, rotvec_to_quat

    q = random_poses(50, seed=6)[:, 3:]
    torch.testing.assert_close(rotvec_to_quat(quat_to_rotvec(q)), quat_canonical(q), atol=1e-9, rtol=0)
    tiny = torch.tensor([[1e-9, -2e-9, 3e-9]], dtype=torch.float64)
    torch.testing.assert_close(quat_to_rotvec(rotvec_to_quat(tiny)), tiny, atol=1e-15, rtol=1e-6)
    r = torch.tensor([[0.0, 0.0, 0.5]], dtype=torch.float64)  # 0.5 rad about z
    assert quat_angle_deg(
        rotvec_to_quat(r), torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64)
    ).item() == pytest.approx(torch.rad2deg(torch.tensor(0.5)).item())


def test_constant_velocity_repeats_the_last_motion():
    from lerobot_affordtraj.geometry.se3 import constant_velocity, rotvec_to_quat

    step = torch.cat(
        [torch.tensor([0.01, -0.02, 0.0]), rotvec_to_quat(torch.tensor([0.0, 0.1, 0.0]))]
    ).double()
    p0 = random_poses(1, seed=7)[0]
    # A world-frame motion: translation adds the step, rotation is left-multiplied by it.
    poses = [p0]
    for _ in range(5):
        last = poses[-1]
        q = quat_canonical(quat_mul(step[3:], last[3:]))
        poses.append(torch.cat([last[:3] + step[:3], q]))
    poses = torch.stack(poses)[None]
    pred = constant_velocity(poses[:, :2], 4)
    torch.testing.assert_close(pred, poses[:, 2:6], atol=1e-6, rtol=0)


def test_perturbed_poses_have_the_requested_spread():
    from lerobot_affordtraj.geometry.se3 import perturb_poses, quat_angle_deg

    poses = random_poses(20000, seed=8)
    noisy = perturb_poses(poses, 0.002, 1.0, torch.Generator().manual_seed(0))
    assert (noisy[:, :3] - poses[:, :3]).std().item() == pytest.approx(0.002, rel=0.03)
    angle = quat_angle_deg(noisy[:, 3:], poses[:, 3:])
    assert angle.pow(2).mean().sqrt().item() == pytest.approx(1.0, rel=0.05)  # |N(0, 1 deg)|
    torch.testing.assert_close(noisy[:, 3:].norm(dim=-1), torch.ones(20000, dtype=torch.float64))
