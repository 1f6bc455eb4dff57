"""RGB-D geometry shared by the perception backends: the pinhole camera, depth units, object clouds,
and 4x4 <-> 7-D pose conversion (our convention: [x y z qw qx qy qz], see `affordance/se3.py`).

Back-projection itself is `pointcloud.depth_to_points` (the one used for the policy's point cloud).
"""

from dataclasses import dataclass

import numpy as np
import torch

from ..affordance.se3 import pose_to_matrix, quat_canonical, quat_normalize
from ..pointcloud import depth_to_points

#: Depth units of RealSense D4xx z16 frames (the `_depth` images LeRobot records): 1 mm.
D4XX_DEPTH_SCALE = 0.001


@dataclass
class PinholeCamera:
    """A calibrated RGB-D camera (colour and depth aligned, OpenCV axes: x right, y down, z forward).

    Attributes:
        intrinsics: (3, 3) K of the (aligned) depth image.
        cam_to_world: (4, 4) camera-to-world (robot base) transform; None = identity, i.e. the
            "world" is the camera frame.
    """

    intrinsics: np.ndarray
    cam_to_world: np.ndarray | None = None

    def __post_init__(self):
        k = np.asarray(self.intrinsics, dtype=np.float64)
        if k.shape != (3, 3) or not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError(
                f"PinholeCamera.intrinsics must be a finite (3, 3) K with positive focal lengths, got {k.tolist()}."
            )
        self.intrinsics = k
        t = np.eye(4) if self.cam_to_world is None else np.asarray(self.cam_to_world, dtype=np.float64)
        if t.shape != (4, 4) or not np.isfinite(t).all():
            raise ValueError(
                f"PinholeCamera.cam_to_world must be a finite (4, 4) transform, got shape {t.shape}."
            )
        r = t[:3, :3]
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
            raise ValueError(
                "PinholeCamera.cam_to_world must be rigid: its rotation block is not orthonormal with det +1 "
                "(check the extrinsic calibration, and that it is camera-to-world, not a projection)."
            )
        self.cam_to_world = t

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in the world frame."""
        return self.cam_to_world[:3, 3].copy()

    def back_project(self, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every pixel of a metric depth image in the world frame: (xyz (H*W, 3) float32, valid (H*W,) bool)."""
        return depth_to_points(depth_m, self.intrinsics, self.cam_to_world)


def depth_to_meters(depth: np.ndarray, depth_scale: float = D4XX_DEPTH_SCALE) -> np.ndarray:
    """Raw integer depth (H, W) or (H, W, 1) (e.g. uint16 in mm) -> (H, W) float32 metres (0 = no return).

    Float input is taken as metres already and returned as float32 (H, W).
    """
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W) or (H, W, 1), got shape {depth.shape}.")
    if np.issubdtype(depth.dtype, np.integer):
        if not depth_scale > 0:
            raise ValueError(f"depth_scale must be positive (metres per depth unit), got {depth_scale}.")
        return depth.astype(np.float32) * np.float32(depth_scale)
    if np.issubdtype(depth.dtype, np.floating):
        return depth.astype(np.float32, copy=False)
    raise ValueError(f"depth must be integer units or float metres, got dtype {depth.dtype}.")


def object_points(depth_m: np.ndarray, mask: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """World points (M, 3) float32 of the mask's pixels that have a depth return (the tracker's input).

    Only the mask's bounding box is back-projected (same `depth_to_points`, principal point shifted).
    """
    depth_m = depth_to_meters(depth_m)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth_m.shape:
        raise ValueError(f"mask {mask.shape} and depth {depth_m.shape} must have the same (H, W).")
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return np.zeros((0, 3), dtype=np.float32)
    (v0, v1), (u0, u1) = (rows[0], rows[-1] + 1), (cols[0], cols[-1] + 1)
    k = camera.intrinsics.copy()
    k[0, 2] -= u0
    k[1, 2] -= v0
    xyz, valid = depth_to_points(depth_m[v0:v1, u0:u1], k, camera.cam_to_world)
    return xyz[valid & mask[v0:v1, u0:u1].reshape(-1)]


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
    """(4, 4) rigid transform -> (7,) pose [x y z qw qx qy qz] float64 (inverse of `se3.pose_to_matrix`)."""
    t = np.asarray(transform, dtype=np.float64)
    if t.shape != (4, 4):
        raise ValueError(f"matrix_to_pose needs a (4, 4) transform, got shape {t.shape}.")
    return np.concatenate([t[:3, 3], matrix_to_quat(t[:3, :3])])


def pose_to_matrix_np(pose: np.ndarray) -> np.ndarray:
    """(7,) pose -> (4, 4) float64 transform (numpy front of `se3.pose_to_matrix`)."""
    return pose_to_matrix(torch.as_tensor(np.asarray(pose, dtype=np.float64))).numpy()
