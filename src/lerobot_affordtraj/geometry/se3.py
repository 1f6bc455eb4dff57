"""SE(3) helpers on 7-D poses [x y z qw qx qy qz] (metres, wxyz quaternions), batched torch, one
definition each, and the numpy 4x4 <-> 7-D conversions of the perception backends.

A pose T maps points from its local frame to its parent frame: T(p) = R(q) p + t.
"""

import numpy as np
import torch
from torch import Tensor

QUAT_EPS = 1e-8
#: Largest accepted |R^T R - I| entry and |det R - 1| of a rotation read from outside (calibration files,
#: camera records): numbers written with 4-5 decimals pass, a shear, a scale or a reflection does not.
ROTATION_TOL = 1e-4


def quat_normalize(q: Tensor, eps: float = QUAT_EPS) -> Tensor:
    """Unit quaternions (..., 4); raises ValueError on a (near-)zero or non-finite quaternion."""
    norm = q.norm(dim=-1, keepdim=True)
    if not torch.isfinite(q).all() or (norm < eps).any():
        raise ValueError("quaternion with zero norm or NaN/inf values: poses must carry a valid rotation.")
    return q / norm


def quat_canonical(q: Tensor) -> Tensor:
    """q and -q are one rotation: return the representative with qw >= 0 (..., 4)."""
    return torch.where(q[..., :1] < 0, -q, q)


def quat_mul(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a * b of wxyz quaternions (..., 4)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def quat_conjugate(q: Tensor) -> Tensor:
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def quat_rotate(q: Tensor, v: Tensor) -> Tensor:
    """Rotate points v (..., 3) by unit quaternions q (..., 4), broadcasting the leading dims."""
    lead = torch.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    q, v = q.expand(*lead, 4), v.expand(*lead, 3)
    w, xyz = q[..., :1], q[..., 1:]
    t = 2 * torch.linalg.cross(xyz, v)
    return v + w * t + torch.linalg.cross(xyz, t)


def quat_to_matrix(q: Tensor) -> Tensor:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def pose_to_matrix(pose: Tensor) -> Tensor:
    """(..., 7) poses -> (..., 4, 4) homogeneous transforms."""
    out = torch.zeros(*pose.shape[:-1], 4, 4, dtype=pose.dtype, device=pose.device)
    out[..., :3, :3] = quat_to_matrix(pose[..., 3:])
    out[..., :3, 3] = pose[..., :3]
    out[..., 3, 3] = 1
    return out


def pose_inverse(pose: Tensor) -> Tensor:
    """T^{-1} of (..., 7) poses."""
    q_inv = quat_conjugate(pose[..., 3:])
    return torch.cat([-quat_rotate(q_inv, pose[..., :3]), q_inv], dim=-1)


def pose_compose(a: Tensor, b: Tensor) -> Tensor:
    """a * b (apply b, then a) of (..., 7) poses, quaternion sign-canonical."""
    q = quat_canonical(quat_mul(a[..., 3:], b[..., 3:]))
    return torch.cat([quat_rotate(a[..., 3:], b[..., :3]) + a[..., :3], q], dim=-1)


def pose_apply(pose: Tensor, points: Tensor) -> Tensor:
    """T p~ for poses (..., 7) and points (..., 3) (broadcasting): R p + t."""
    return quat_rotate(pose[..., 3:], points) + pose[..., :3]


def pose_in_frame(frame: Tensor, pose: Tensor) -> Tensor:
    """T^src_tgt = (T^tgt_W)^{-1} T^src_W (eq:src_in_tgt): `pose` (world) expressed in `frame` (world)."""
    return pose_compose(pose_inverse(frame), pose)


def propagate(poses: Tensor, point: Tensor) -> Tensor:
    """Affordance propagation (eq:afford_propagation): p_{t+k} = T_{t+k} c~ for every pose.

    Args:
        poses: (..., K, 7) poses T_{t+k}, expressed in the frame `point` is given in.
        point: (..., 3) anchor contact point c.
    Returns:
        (..., K, 3) the contact point carried by each pose.
    """
    return pose_apply(poses, point.unsqueeze(-2))


def check_pose(pose: Tensor, name: str, tol: float = 1e-3) -> None:
    """Raise ValueError unless `pose` (..., 7) is finite with unit quaternions (within `tol`)."""
    pose = torch.as_tensor(pose)
    if pose.shape[-1] != 7:
        raise ValueError(f"'{name}' must end in 7 values [x y z qw qx qy qz], got shape {tuple(pose.shape)}.")
    if not torch.isfinite(pose).all():
        raise ValueError(f"'{name}' contains NaN/inf: the object pose tracker lost the object; re-detect it.")
    norm = pose[..., 3:].norm(dim=-1)
    if ((norm - 1).abs() > tol).any():
        raise ValueError(
            f"'{name}' has non-unit quaternions (norms {norm.min().item():.4f}..{norm.max().item():.4f}); "
            "poses are [x y z qw qx qy qz] with a unit wxyz quaternion: normalise the tracker output."
        )


def quat_to_rotvec(q: Tensor) -> Tensor:
    """(..., 4) unit quaternions -> (..., 3) rotation vectors (axis * angle, angle in [0, pi])."""
    q = quat_canonical(q)
    v = q[..., 1:]
    n = v.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(n, q[..., :1])
    # angle / sin(angle / 2) -> 2 as the angle -> 0 (the series keeps small rotations exact).
    factor = torch.where(n > 1e-6, angle / n.clamp_min(1e-12), 2 / q[..., :1].clamp_min(1e-12))
    return v * factor


def rotvec_to_quat(r: Tensor) -> Tensor:
    """(..., 3) rotation vectors -> (..., 4) unit, sign-canonical wxyz quaternions."""
    angle = r.norm(dim=-1, keepdim=True)
    half = angle / 2
    # sin(a / 2) / a -> 1/2 - a^2 / 48 as a -> 0.
    factor = torch.where(angle > 1e-6, torch.sin(half) / angle.clamp_min(1e-12), 0.5 - angle**2 / 48)
    return quat_canonical(torch.cat([torch.cos(half), r * factor], dim=-1))


def quat_angle_deg(a: Tensor, b: Tensor) -> Tensor:
    """(...,) angle in degrees of the rotation between unit quaternions a and b (..., 4)."""
    dot = (a * b).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(2 * torch.acos(dot))


def constant_velocity(history: Tensor, horizon: int) -> Tensor:
    """(B, H, 7) poses continuing the last motion of a (B, >=2, 7) history: t_k = t + k v, q_k = dq^k q.

    Frame-independent: a rigid change of frame applied to the history moves the prediction with it.
    """
    last, prev = history[:, -1], history[:, -2]
    k = torch.arange(1, horizon + 1, dtype=history.dtype, device=history.device)[None, :, None]
    t = last[:, None, :3] + k * (last - prev)[:, None, :3]
    step = quat_to_rotvec(quat_mul(last[:, 3:], quat_conjugate(prev[:, 3:])))
    q = quat_mul(rotvec_to_quat(k * step[:, None]), last[:, None, 3:].expand(-1, horizon, -1))
    return torch.cat([t, quat_canonical(q)], dim=-1)


def perturb_poses(
    poses: Tensor, translation_std: float, rotation_std_deg: float, generator: torch.Generator | None = None
) -> Tensor:
    """Poses (..., 7) with per-axis Gaussian translation noise (std `translation_std`, the poses' units) and
    a rotation of Gaussian angle (std `rotation_std_deg`) about a uniformly random axis, independent per
    pose."""

    def randn(*shape):
        return torch.randn(*shape, generator=generator, dtype=poses.dtype).to(poses.device)

    lead = poses.shape[:-1]
    t = poses[..., :3] + translation_std * randn(*lead, 3)
    axis = torch.nn.functional.normalize(randn(*lead, 3), dim=-1)
    angle = torch.deg2rad(torch.tensor(rotation_std_deg, dtype=poses.dtype)) * randn(*lead, 1)
    dq = torch.cat([torch.cos(angle / 2), axis * torch.sin(angle / 2)], dim=-1)
    return torch.cat([t, quat_canonical(quat_mul(dq, poses[..., 3:]))], dim=-1)


def rotation_defect(rotation: np.ndarray) -> tuple[float, float]:
    """(max |R^T R - I|, det R) of a (3, 3) block: (0, 1) for an exact rotation, det < 0 for a reflection.
    A block is a rotation within `ROTATION_TOL` when both the first and |det - 1| are at most it."""
    r = np.asarray(rotation, dtype=np.float64)
    return float(np.abs(r.T @ r - np.eye(3)).max()), float(np.linalg.det(r))


def matrix_to_quat(rotation: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion [qw qx qy qz], sign-canonical (qw >= 0), float64.

    Shepperd's method (largest of the four squared components first), so it is stable near 180 deg.
    """
    m = np.asarray(rotation, dtype=np.float64)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise ValueError(f"matrix_to_quat needs a finite (3, 3) rotation, got shape {m.shape}.")
    trace = np.trace(m)
    diag = np.diag(m)
    if trace >= diag.max():
        s = 2.0 * np.sqrt(max(1.0 + trace, 0.0))
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif diag.argmax() == 0:
        s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif diag.argmax() == 1:
        s = 2.0 * np.sqrt(max(1.0 + m[1, 1] - m[0, 0] - m[2, 2], 0.0))
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(max(1.0 + m[2, 2] - m[0, 0] - m[1, 1], 0.0))
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    return quat_canonical(quat_normalize(torch.tensor(q, dtype=torch.float64))).numpy()


def matrix_to_pose(transform: np.ndarray) -> np.ndarray:
    """(4, 4) rigid transform -> (7,) pose [x y z qw qx qy qz] float64 (inverse of `pose_to_matrix`)."""
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"matrix_to_pose needs a (4, 4) transform, got shape {t.shape}.")
    return np.concatenate([t[:3, 3], matrix_to_quat(t[:3, :3])])


def pose_to_matrix_np(pose: np.ndarray) -> np.ndarray:
    """(7,) pose -> (4, 4) float64 transform (numpy front of `pose_to_matrix`)."""
    return pose_to_matrix(torch.as_tensor(np.asarray(pose, dtype=np.float64))).numpy()
