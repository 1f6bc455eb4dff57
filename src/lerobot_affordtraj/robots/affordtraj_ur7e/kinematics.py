"""UR7e forward kinematics (the UR5e's nominal Denavit-Hartenberg parameters) and the TCP workspace check.

The UR7e shares the UR5e's arm geometry (only payload and joint speeds differ), so its nominal kinematics are
UR's published UR5e DH table. Transforms follow the standard DH convention
``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; the result is the flange (tool0) pose in the controller's base
frame, the frame `getActualTCPPose` reports in. The controller itself uses per-robot calibrated kinematics, so
expect millimetre-level differences from these nominal values: good enough for a workspace box, not for
metrology.

Poses from the controller are ``[x y z rx ry rz]`` (metres, rotation vector). The observation exposes the
rotation as a unit quaternion in **wxyz** order, sign-canonical (qw >= 0), like every pose in this project.
"""

import math
from collections.abc import Sequence

import numpy as np
import torch

from ...geometry.se3 import quat_canonical, quat_normalize

#: UR5e / UR7e nominal DH parameters (metres, radians).
UR5E_DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
UR5E_DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
UR5E_DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def rotvec_to_matrix(rotvec: Sequence[float]) -> np.ndarray:
    """(3,) rotation vector (axis * angle, rad) -> (3, 3) rotation matrix (Rodrigues)."""
    rv = np.asarray(rotvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-12:
        return np.eye(3)
    kx, ky, kz = rv / theta
    k = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(theta) * k + (1.0 - math.cos(theta)) * (k @ k)


def rotvec_to_quat_wxyz(rotvec: Sequence[float]) -> np.ndarray:
    """(3,) rotation vector -> (4,) unit quaternion [qw qx qy qz], sign-canonical (qw >= 0)."""
    rv = np.asarray(rotvec, dtype=np.float64).reshape(3)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-12:
        quat = np.array([1.0, 0.0, 0.0, 0.0])
    else:
        quat = np.concatenate([[math.cos(theta / 2)], math.sin(theta / 2) * rv / theta])
    return quat_canonical(quat_normalize(torch.from_numpy(quat))).numpy()


def pose_to_matrix(pose: Sequence[float]) -> np.ndarray:
    """(6,) ``[x y z rx ry rz]`` -> (4, 4) homogeneous transform."""
    pose = np.asarray(pose, dtype=np.float64).reshape(6)
    out = np.eye(4)
    out[:3, :3] = rotvec_to_matrix(pose[3:])
    out[:3, 3] = pose[:3]
    return out


def forward_kinematics(q: Sequence[float], tcp_offset: Sequence[float] | None = None) -> np.ndarray:
    """(4, 4) pose of the TCP in the base frame for joint positions q (6,) [rad].

    Args:
        q: (6,) joint positions, base to wrist 3.
        tcp_offset: (6,) TCP offset from the flange ``[x y z rx ry rz]`` as set on the teach pendant
            (None: the flange itself).
    """
    q = np.asarray(q, dtype=np.float64).reshape(6)
    out = np.eye(4)
    for theta, d, a, alpha in zip(q, UR5E_DH_D, UR5E_DH_A, UR5E_DH_ALPHA, strict=True):
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        out = out @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    if tcp_offset is not None:
        out = out @ pose_to_matrix(tcp_offset)
    return out


def box_violation(point: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Distance [m] from `point` (3,) to the axis-aligned box [lower, upper] (0 inside)."""
    below = np.maximum(lower - point, 0.0)
    above = np.maximum(point - upper, 0.0)
    return float(np.linalg.norm(below + above))


def limit_to_workspace(
    q_now: np.ndarray,
    q_target: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    tcp_offset: Sequence[float] | None = None,
    iterations: int = 12,
) -> tuple[np.ndarray, bool]:
    """Joint target (6,) whose TCP stays in the box, and whether `q_target` had to be shortened.

    The command moves along the joint-space segment from `q_now` (measured) towards `q_target`. If the
    target's TCP leaves the box, the step is shortened (bisection on the fraction of the segment) to the
    farthest point whose TCP is inside. An arm that is already outside the box (e.g. it started there) may
    move as long as it does not get farther from the box, so it can always be brought back in.
    """
    allowed = box_violation(forward_kinematics(q_now, tcp_offset)[:3, 3], lower, upper) + 1e-9
    if box_violation(forward_kinematics(q_target, tcp_offset)[:3, 3], lower, upper) <= allowed:
        return q_target, False
    step = q_target - q_now
    good, bad = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (good + bad)
        if box_violation(forward_kinematics(q_now + mid * step, tcp_offset)[:3, 3], lower, upper) <= allowed:
            good = mid
        else:
            bad = mid
    return q_now + good * step, True
