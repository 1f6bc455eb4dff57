"""SE(3) helpers on 7-D poses [x y z qw qx qy qz] (wxyz quaternions), batched torch, one definition each.

A pose T maps points from its local frame to its parent frame: T(p) = R(q) p + t.
"""

import torch
from torch import Tensor

QUAT_EPS = 1e-8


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
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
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
