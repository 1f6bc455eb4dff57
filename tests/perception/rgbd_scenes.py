"""Exact synthetic RGB-D frames for the perception tests: coloured boxes (any 6-D pose) on a finite table,
seen by a pinhole camera placed anywhere (ray casting: colour, metric z-depth and instance ids agree)."""

from dataclasses import dataclass

import numpy as np

from lerobot_affordtraj.geometry.camera import PinholeCamera

TABLE_HALF = 0.6  # the table is the square |x|, |y| <= 0.6 m at z = 0; beyond it: no depth return
TABLE_ID, BACKGROUND_ID = 0, -1


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) camera-to-world of a camera at `eye` looking at `target` (OpenCV
    axes: x right, y down, z forward)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, :3] = np.stack([x, y, z], axis=1)
    t[:3, 3] = eye
    return t


def make_camera(width=320, height=240, focal=300.0, eye=(0.55, 0.0, 0.45), target=(0.0, 0.0, 0.03)):
    k = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1]])
    return PinholeCamera(k, look_at(eye, target)), (height, width)


def rotation(axis, angle) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about `axis` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a /= np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def transform(rot=None, trans=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    t[:3, 3] = trans
    return t


@dataclass
class Box:
    """A box with half-extents `half` (3,), pose `pose` (4, 4) box-to-world, uniform colour (RGB uint8)."""

    pose: np.ndarray
    half: tuple[float, float, float]
    color: tuple[int, int, int]


def render(
    camera: PinholeCamera,
    size: tuple[int, int],
    boxes: list[Box],
    table: bool = True,
    noise_m: float = 0.0,
    seed: int = 0,
):
    """Ray-cast one frame: rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 = no return),
    ids (H, W) int (box index, TABLE_ID, BACKGROUND_ID). Faces are shaded by their angle to a light,
    which changes brightness, not hue. `noise_m`: Gaussian depth noise (seeded)."""
    h, w = size
    # OpenCV convention, as `depth_to_points`: pixel (u, v) is centred on integer coordinates.
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(camera.intrinsics).T  # z = 1: t is z-depth
    dirs = rays @ camera.cam_to_world[:3, :3].T
    origin = camera.position
    depth = np.full((h, w), np.inf)
    ids = np.full((h, w), BACKGROUND_ID)
    rgb = np.zeros((h, w, 3))
    light = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    if table:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -origin[2] / dirs[..., 2]
        hit = origin + np.nan_to_num(t)[..., None] * dirs
        on = (t > 0) & (np.abs(hit[..., 0]) <= TABLE_HALF) & (np.abs(hit[..., 1]) <= TABLE_HALF)
        depth[on] = t[on]
        ids[on] = TABLE_ID
        checker = (np.floor(hit[..., 0] / 0.05) + np.floor(hit[..., 1] / 0.05)) % 2
        rgb[on] = np.where(checker[on, None] > 0, 115.0, 95.0)
    for index, box in enumerate(boxes):
        rot, centre = box.pose[:3, :3], box.pose[:3, 3]
        half = np.asarray(box.half)
        o, d = rot.T @ (origin - centre), dirs @ rot
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-half - o) / d, (half - o) / d
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        t_near, t_far = near.max(-1), far.min(-1)
        hit = (t_far >= t_near) & (t_near > 0) & (t_near < depth)
        axis = np.argmax(near, axis=-1)  # the face the ray enters through
        normal_local = np.zeros((h, w, 3))
        np.put_along_axis(
            normal_local, axis[..., None], -np.sign(np.take_along_axis(d, axis[..., None], -1)), -1
        )
        shade = 0.55 + 0.45 * np.abs((normal_local @ rot.T) @ light)
        depth[hit] = t_near[hit]
        ids[hit] = index + 1
        rgb[hit] = np.asarray(box.color, dtype=np.float64) * shade[hit, None]
    depth[~np.isfinite(depth)] = 0.0
    if noise_m > 0:
        noise = np.random.default_rng(seed).normal(0.0, noise_m, size=depth.shape)
        depth = np.where(depth > 0, depth + noise, 0.0)
    return np.clip(rgb, 0, 255).astype(np.uint8), depth.astype(np.float32), ids


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def pose_errors(pose: np.ndarray, expected: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error deg) between two (7,) poses [x y z qw qx qy qz]."""
    dt = float(np.linalg.norm(pose[:3] - expected[:3]))
    dot = abs(float(np.dot(pose[3:], expected[3:])))
    return dt, float(np.degrees(2 * np.arccos(min(dot, 1.0))))
