"""The RGB-D camera: `PinholeCamera` (K and camera-to-world, validated once), `RGBDView` (one view of
the target object), depth units and object clouds. OpenCV camera axes (x right, y down, z forward); depth
is metres in memory, millimetres (uint16) where LeRobot stores it.

Back-projection itself is `pointcloud.depth_to_points` (the one used for the policy's point cloud).
The camera driver's `cameras.calibration` types are what a recording stores about its camera (the
extrinsics file with serial number and path, librealsense intrinsics with distortion); everything that
computes with a camera reads that record as a `PinholeCamera` (`from_record`), checked by the same
rotation test (`se3.rotation_defect`, `se3.ROTATION_TOL`).
"""

from dataclasses import dataclass

import numpy as np

from .pointcloud import depth_to_points
from .se3 import ROTATION_TOL, rotation_defect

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
                "PinholeCamera.intrinsics must be a finite (3, 3) K with positive focal lengths, "
                f"got {k.tolist()}."
            )
        self.intrinsics = k
        t = np.eye(4) if self.cam_to_world is None else np.asarray(self.cam_to_world, dtype=np.float64)
        if t.shape != (4, 4) or not np.isfinite(t).all():
            raise ValueError(
                f"PinholeCamera.cam_to_world must be a finite (4, 4) transform, got shape {t.shape}."
            )
        ortho_err, det = rotation_defect(t[:3, :3])
        if ortho_err > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
            raise ValueError(
                "PinholeCamera.cam_to_world must be rigid: its rotation block is not orthonormal with det +1 "
                "(check the extrinsic calibration, and that it is camera-to-world, not a projection)."
            )
        self.cam_to_world = t

    @classmethod
    def from_record(cls, record: dict, source: str = "camera record") -> "PinholeCamera":
        """From a camera's `calibration_record()` (what `meta/affordtraj_cameras.json` stores): K from
        `intrinsics` (fx, fy, ppx, ppy), camera-to-world (robot base) from the 4x4 `extrinsics`."""
        try:
            intr = record["intrinsics"]
            k = np.array([[intr["fx"], 0.0, intr["ppx"]], [0.0, intr["fy"], intr["ppy"]], [0.0, 0.0, 1.0]])
            ext = np.asarray(record["extrinsics"], dtype=np.float64)
        except (KeyError, TypeError) as err:
            raise ValueError(
                f"{source}: a camera record needs `intrinsics` (fx, fy, ppx, ppy) and a 4x4 `extrinsics` "
                f"(camera -> base); missing {err}."
            ) from err
        if not record.get("depth_aligned_to_color", True):
            raise ValueError(
                f"{source}: depth was not aligned to colour; record with align_depth_to_color=true."
            )
        return cls(k, ext)

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in the world frame."""
        return self.cam_to_world[:3, 3].copy()

    def back_project(self, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every pixel of a metric depth image in the world frame: (xyz (H*W, 3) float32, valid (H*W,)
        bool)."""
        return depth_to_points(depth_m, self.intrinsics, self.cam_to_world)


@dataclass
class RGBDView:
    """One camera view of the target object.

    Attributes:
        rgb: (H, W, 3) uint8.
        mask: (H, W) bool target-object mask.
        depth: (H, W) metres (0 = no return); None when unavailable (privileged mode only).
        intrinsics: (3, 3) K.
        cam_to_world: (4, 4) camera -> point-cloud frame, OpenCV axes.
    """

    rgb: np.ndarray
    mask: np.ndarray
    depth: np.ndarray | None
    intrinsics: np.ndarray
    cam_to_world: np.ndarray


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


def depth_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, 1) depth in metres → (H, W, 1) uint16 millimetres, LeRobot's stored depth unit.

    No return (0, negative, NaN or inf) is stored as 0; beyond 65.535 m is clipped (no sensor here sees it).
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    depth = depth.reshape(*depth.shape[:2], 1) if depth.ndim == 2 else depth
    if depth.ndim != 3 or depth.shape[2] != 1:
        raise ValueError(f"depth must be (H, W) or (H, W, 1) metres; got shape {depth.shape}.")
    valid = np.isfinite(depth) & (depth > 0)
    return np.where(valid, np.clip(np.round(depth * 1000.0), 0, 65535), 0).astype(np.uint16)


def stored_depth_to_metres(depth, shape: tuple[int, int] | None = None) -> np.ndarray:
    """LeRobot's stored depth (`observation.images.<cam>_depth`: millimetres whatever the dtype, uint16 from a
    robot, float once a dataset decoded it), (H, W), (H, W, 1) or (1, H, W) -> (H, W) float32 metres.

    Args:
        shape: (H, W) to reshape to (the colour image's), when the layout is not one of the above.
    """
    depth = np.asarray(depth.cpu() if hasattr(depth, "cpu") else depth, dtype=np.float32)
    if shape is not None:
        depth = depth.reshape(shape)
    elif depth.ndim == 3 and 1 in (depth.shape[0], depth.shape[-1]):
        depth = depth.reshape(depth.shape[1:] if depth.shape[0] == 1 else depth.shape[:2])
    if depth.ndim != 2:
        raise ValueError(
            f"stored depth must be (H, W), (H, W, 1) or (1, H, W) millimetres; got shape {depth.shape}."
        )
    return depth / np.float32(1000.0)
