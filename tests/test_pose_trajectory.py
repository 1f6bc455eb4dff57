"""Pose-trajectory diffusion: unit, sign-canonical outputs; deterministic DDIM; bad history rejected;
learns screw motions (constant linear and angular velocity of T_k = D^k T_0)."""

import pytest
import torch

from lerobot_affordtraj.geometry.se3 import pose_compose, quat_canonical, quat_normalize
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
    return PoseTrajectoryDiffusion(**{"denoiser": "mlp", **kw})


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


def test_learns_constant_velocity_motion():
    """600 steps at batch 64 on synthetic screw motions T_k = D^k T_0 (~10 s here); errors printed per k.

    Stated error: translation < 15 mm and rotation < 4 deg at every k, both better than holding the last
    pose (measured with the MLP denoiser: 0.4 / 1.2 / 2.5 / 3.9 mm and 0.03 deg at k = 1..4).
    """
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    model = small_model()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    for _ in range(600):
        history, future = constant_velocity_batch(64, g)
        loss = model.compute_loss(history, future)
        opt.zero_grad()
        loss.backward()
        opt.step()
    history, future = constant_velocity_batch(256, torch.Generator().manual_seed(99))
    pred = model.sample(history, generator=torch.Generator().manual_seed(0))
    t_err = (pred[..., :3] - future[..., :3]).norm(dim=-1).mean(0)
    dot = (pred[..., 3:] * future[..., 3:]).sum(-1).abs().clamp(max=1)
    r_err = torch.rad2deg(2 * torch.acos(dot)).mean(0)
    hold = (history[:, -1:, :3] - future[..., :3]).norm(dim=-1).mean(0)
    hold_r = torch.rad2deg(
        2 * torch.acos((history[:, -1:, 3:] * future[..., 3:]).sum(-1).abs().clamp(max=1))
    ).mean(0)
    for k in range(4):
        print(
            f"k={k + 1}: translation error {t_err[k] * 1000:.2f} mm (hold-last {hold[k] * 1000:.2f} mm), "
            f"rotation error {r_err[k]:.2f} deg (hold-last {hold_r[k]:.2f} deg)"
        )
    assert (t_err < hold).all() and (t_err[1:] < 0.5 * hold[1:]).all(), t_err
    assert t_err.max() < 0.015 and r_err.max() < 4.0 and (r_err < hold_r).all(), r_err


def test_hold_reference_keeps_the_last_orientation_and_continues_translation():
    import math

    from lerobot_affordtraj.geometry.se3 import constant_velocity
    from lerobot_affordtraj.nn.pose_trajectory import PoseTrajectoryDiffusion

    a = 0.1
    turn = torch.tensor([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])
    history = torch.stack(
        [
            torch.cat([torch.zeros(3), torch.tensor([1.0, 0, 0, 0])]),
            torch.cat([torch.tensor([0.01, 0, 0]), turn]),
        ]
    )[None]
    hold = PoseTrajectoryDiffusion(denoiser="mlp", horizon=4, rotation_reference="hold").reference(history)
    velocity = PoseTrajectoryDiffusion(denoiser="mlp", horizon=4, rotation_reference="velocity").reference(
        history
    )
    torch.testing.assert_close(hold[..., :3], constant_velocity(history, 4)[..., :3])
    torch.testing.assert_close(hold[0, :, 3:], turn.expand(4, 4))
    torch.testing.assert_close(velocity, constant_velocity(history, 4))


def test_velocity_divisor_scales_only_the_velocity_input():
    history, _ = constant_velocity_batch(3, torch.Generator().manual_seed(0))
    flag = torch.zeros(3, dtype=torch.bool)
    base = small_model()._condition(history, None, flag)
    slow = small_model(velocity_divisor=16.0)._condition(history, None, flag)
    velocity = slice(2 * 7, 2 * 7 + 6)  # after the (2, 7) history
    torch.testing.assert_close(slow[:, velocity] * 16.0, base[:, velocity])
    torch.testing.assert_close(slow[:, : 2 * 7], base[:, : 2 * 7])
    with pytest.raises(ValueError, match="velocity_divisor must be > 0"):
        small_model(velocity_divisor=0.0)


def test_exact_history_scale_fits_each_kind_of_history_on_its_own_samples():
    """With `exact_history_scale` the noised histories' residuals set `residual_scale` and the exact ones'
    `exact_residual_scale` (much smaller: the tracker noise dominates a noised history's residual); sampling
    picks the scale of the history's kind; without history noise there is one kind, and one scale."""
    torch.manual_seed(0)
    kw = {"history_noise_mm": 2.0, "history_noise_deg": 1.0, "history_noise_prob": 0.5}
    model = small_model(exact_history_scale=True, scale_fit_batches=3, **kw)
    model.metres_per_unit.fill_(1.0)
    g = torch.Generator().manual_seed(0)
    for _ in range(3):
        history, future = constant_velocity_batch(64, g)
        model.compute_loss(history, future, repeats=2)
    assert int(model.scale_batches_seen) == 3
    # Screw motions are nearly constant velocity (mm-scale residuals at k = 4); noise on two history poses
    # adds ~2-3 mm per axis and step to a noised history's residuals.
    assert (model.exact_residual_scale < 0.5 * model.residual_scale).all()
    assert (model.residual_scale[0, :3] > 2e-3).all()
    history, _ = constant_velocity_batch(2, torch.Generator().manual_seed(1))
    noise = torch.ones(2, 4, 6)
    exact = model.sample(history, noise=noise, noisy_history=False)
    tracked = model.sample(history, noise=noise, noisy_history=True)
    assert not torch.allclose(exact, tracked)
    assert "exact_residual_scale" in model.state_dict()
    assert "exact_residual_scale" not in small_model(**kw).state_dict()
    assert "exact_residual_scale" not in small_model(exact_history_scale=True).state_dict()  # no noise


def test_auto_rotation_reference_chooses_from_the_exact_histories():
    """ "auto" holds the rotation until `scale_fit_batches` training batches are seen, then keeps the
    reference with the smaller rotation residual: "velocity" for steady screw motions (restarting the scale
    fit), "hold" for an orientation that only jitters about a fixed one."""
    torch.manual_seed(0)
    screw = small_model(rotation_reference="auto", scale_fit_batches=3)
    assert screw.rotation_reference == "auto"
    g = torch.Generator().manual_seed(0)
    for i in range(3):
        history, future = constant_velocity_batch(32, g)
        screw.compute_loss(history, future)
        assert screw.rotation_reference == ("auto" if i < 2 else "velocity")
    assert int(screw.scale_batches_seen) == 1  # the scale fit restarted, against the chosen reference

    jitter = small_model(rotation_reference="auto", scale_fit_batches=3)
    for _ in range(3):
        history, future = constant_velocity_batch(32, g)
        poses = torch.cat([history, future], 1)
        turn = axis_angle_quat(0.05 * torch.randn(*poses.shape[:2], 3, generator=g))
        poses = torch.cat([poses[..., :3], quat_canonical(turn)], -1)  # orientation jitters about identity
        jitter.compute_loss(poses[:, :2], poses[:, 2:])
    assert jitter.rotation_reference == "hold" and int(jitter.scale_batches_seen) == 3
    with pytest.raises(ValueError, match="rotation_reference must be one of"):
        small_model(rotation_reference="spin")
