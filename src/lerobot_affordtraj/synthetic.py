"""A small synthetic affordtraj scene, dataset and (in `sim/synthetic_env.py`) `lerobot-eval` env.

The scene: a textured 10 cm box slides on a table at constant velocity while turning about z at a
constant rate; a contact point is fixed on the box's top face; a point "gripper" must reach it. One
top-down pinhole RGB-D camera sees the scene; it is rendered exactly (ray casting), so colour, depth,
segmentation, intrinsics and extrinsics are consistent, and the point cloud is the depth image
back-projected and passed through `prepare_point_cloud` (the same path a real RGB-D camera takes).
Every geometric feature agrees with the others: the contact point lies on the box, the affordance
trajectory is the contact point carried by the future box poses. Used by the tests, the benchmarks
and as a worked example of the dataset layout; not a benchmark task.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .constants import (
    ACTION,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_CENTER,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
    POINT_DIM,
    POSE_DIM,
    POSE_NAMES,
    CameraKeys,
)
from .geometry.pointcloud import depth_to_points, prepare_point_cloud

SYNTHETIC_TASK = "reach the contact point on the sliding box"
STATE_NAMES = ["ee_x", "ee_y", "ee_z", "gripper"]
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
CAMERA = "top"
#: Segmentation ids of the rendered scene.
SEG_TABLE, SEG_BOX = 1, 2
#: Largest end-effector move per step (m); actions are clipped to it.
MAX_STEP = 0.02
BOX_HALF = 0.05
#: Contact point in the box frame: on the top face, off-centre (so the yaw matters).
CONTACT_LOCAL = np.array([0.6 * BOX_HALF, 0.3 * BOX_HALF, BOX_HALF])
WORKSPACE_MIN, WORKSPACE_MAX = (-0.3, -0.3, 0.004), (0.3, 0.3, 0.5)


@dataclass
class SyntheticCamera:
    """A top-down pinhole camera 0.7 m above the table centre (OpenCV axes: x right, y down, z forward)."""

    width: int = 192
    height: int = 192
    focal: float = 300.0
    height_above_table: float = 0.7

    @property
    def intrinsics(self) -> np.ndarray:
        return np.array(
            [[self.focal, 0, self.width / 2], [0, self.focal, self.height / 2], [0, 0, 1]], dtype=np.float32
        )

    @property
    def cam_to_world(self) -> np.ndarray:
        t = np.eye(4, dtype=np.float32)
        t[:3, :3] = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]], dtype=np.float32)
        t[2, 3] = self.height_above_table
        return t


def _texture(seed: int, cells: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(30, 256, size=(cells, cells, 3)).astype(np.uint8)


#: The box's top-face texture (the same object in every episode) and the table's.
BOX_TEXTURE = _texture(1234, 8)


def yaw_quat(theta: np.ndarray) -> np.ndarray:
    """(..., 4) sign-canonical wxyz quaternions of rotations by `theta` about z."""
    q = np.stack([np.cos(theta / 2), 0 * theta, 0 * theta, np.sin(theta / 2)], axis=-1)
    return np.where(q[..., :1] < 0, -q, q)


def yaw_matrix(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class SyntheticScene:
    """One episode's box motion (analytic in the step t) and its rendering.

    Attributes:
        centre0, velocity: (3,) box centre at t = 0 and per-step velocity (m).
        yaw0, yaw_rate: yaw at t = 0 and per step (rad).
        ee0: (3,) initial end-effector position.
        onset: The box rests until this step and moves from then on (0: moves from the start).
    """

    centre0: np.ndarray
    velocity: np.ndarray
    yaw0: float
    yaw_rate: float
    ee0: np.ndarray
    camera: SyntheticCamera = field(default_factory=SyntheticCamera)
    onset: int = 0

    @classmethod
    def sample(cls, rng: np.random.Generator, motion_onset: int | None = None) -> "SyntheticScene":
        """A random scene; with `motion_onset` the box rests until that step, then slides at 4-6 mm/step."""
        scene = cls(
            centre0=np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), BOX_HALF]),
            velocity=np.array([rng.uniform(-0.002, 0.002), rng.uniform(-0.002, 0.002), 0.0]),
            yaw0=float(rng.uniform(-np.pi, np.pi)),
            yaw_rate=float(rng.uniform(-0.05, 0.05)),
            ee0=np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), 0.25]),
        )
        if motion_onset is not None:
            heading = rng.uniform(-np.pi, np.pi)
            scene.velocity = rng.uniform(0.004, 0.006) * np.array([np.cos(heading), np.sin(heading), 0.0])
            scene.onset = motion_onset
        return scene

    def _moving_time(self, t: float) -> float:
        return max(t - self.onset, 0)

    def centre(self, t: float) -> np.ndarray:
        return self.centre0 + self.velocity * self._moving_time(t)

    def yaw(self, t: float) -> float:
        return self.yaw0 + self.yaw_rate * self._moving_time(t)

    def pose(self, t: float) -> np.ndarray:
        """(7,) box pose [x y z qw qx qy qz] at step t."""
        return np.concatenate([self.centre(t), yaw_quat(np.array(self.yaw(t)))])

    def contact(self, t: float) -> np.ndarray:
        """(3,) the contact point (fixed on the box) at step t."""
        return self.centre(t) + yaw_matrix(self.yaw(t)) @ CONTACT_LOCAL

    def render(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray-cast the camera view at step t: rgb (H, W, 3) uint8, depth (H, W) float32 m, seg (H, W)
        int32."""
        cam = self.camera
        k_inv = np.linalg.inv(cam.intrinsics.astype(np.float64))
        u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
        rays_cam = np.stack([u, v, np.ones_like(u)], -1) @ k_inv.T  # z = 1: the ray parameter is the depth
        c2w = cam.cam_to_world.astype(np.float64)
        dirs, origin = rays_cam @ c2w[:3, :3].T, c2w[:3, 3]
        depth = -origin[2] / dirs[..., 2]  # the table plane z = 0
        table_hit = origin + depth[..., None] * dirs
        checker = (np.floor(table_hit[..., 0] / 0.02) + np.floor(table_hit[..., 1] / 0.02)) % 2
        rgb = np.where(checker[..., None] > 0, 120, 95).astype(np.float64) * np.ones(3)
        seg = np.full(depth.shape, SEG_TABLE, np.int32)
        # The box: slab test in the box frame.
        rot = yaw_matrix(self.yaw(t))
        o_box, d_box = rot.T @ (origin - self.centre(t)), dirs @ rot
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-BOX_HALF - o_box) / d_box, (BOX_HALF - o_box) / d_box
        t_near, t_far = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
        inside = (t_far >= t_near) & (t_near > 0) & (t_near < depth)
        depth = np.where(inside, t_near, depth)
        seg[inside] = SEG_BOX
        local = o_box + t_near[..., None] * d_box
        top = inside & (np.argmax(np.minimum(t1, t2), -1) == 2)
        cells = BOX_TEXTURE.shape[0]
        iu = np.clip(((local[..., 0] + BOX_HALF) / (2 * BOX_HALF) * cells).astype(int), 0, cells - 1)
        iv = np.clip(((local[..., 1] + BOX_HALF) / (2 * BOX_HALF) * cells).astype(int), 0, cells - 1)
        rgb[top] = BOX_TEXTURE[iv[top], iu[top]]
        rgb[inside & ~top] = (150, 40, 40)
        return rgb.astype(np.uint8), depth.astype(np.float32), seg

    def frame(self, t: int, ee: np.ndarray, num_points: int, camera: bool = False) -> dict[str, np.ndarray]:
        """Observation features at step t (what the dataset stores and the env hands over), unbatched.

        The cloud: the depth image back-projected, cropped above the table, plus the end effector as
        point 0 (so farthest point sampling always keeps it).
        """
        rgb, depth, seg = self.render(t)
        cam = self.camera
        xyz, valid = depth_to_points(depth, cam.intrinsics, cam.cam_to_world)
        xyz = np.concatenate([ee[None].astype(np.float32), xyz])
        colours = np.concatenate([[[40, 200, 40]], rgb.reshape(-1, 3)]).astype(np.uint8)
        cloud = prepare_point_cloud(
            xyz,
            colours,
            num_points,
            valid_mask=np.append(True, valid),
            workspace_min=WORKSPACE_MIN,
            workspace_max=WORKSPACE_MAX,
        )
        gripper = float(np.linalg.norm(self.contact(t) - ee) < MAX_STEP)
        out = {
            OBS_POINTCLOUD: cloud,
            OBS_STATE: np.append(ee, gripper).astype(np.float32),
            OBS_OBJECT_CENTER: self.centre(t).astype(np.float32),
            OBS_OBJECT_POSE: self.pose(t).astype(np.float32),
        }
        if camera:
            keys = CameraKeys(CAMERA)
            out.update(
                {
                    keys.image: rgb,
                    keys.depth: depth,
                    keys.segmentation: seg.astype(np.float32),
                    keys.intrinsics: cam.intrinsics,
                    keys.cam_to_world: cam.cam_to_world,
                }
            )
        return out

    def expert_action(self, t: int, ee: np.ndarray) -> np.ndarray:
        """The demonstrator: move towards where the contact point will be next step, close when there."""
        delta = np.clip(self.contact(t + 1) - ee, -MAX_STEP, MAX_STEP)
        return np.append(delta, float(np.linalg.norm(self.contact(t) - ee) < MAX_STEP)).astype(np.float32)


def synthetic_features(num_points: int, horizon: int, camera: bool = False) -> dict:
    """LeRobotDataset feature spec of the affordtraj dataset layout (+ the RGB-D camera when `camera`)."""
    features = {
        OBS_POINTCLOUD: {"dtype": "float32", "shape": (num_points, POINT_DIM), "names": None},
        OBS_STATE: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        OBS_CONTACT_POINT: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        OBS_OBJECT_CENTER: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        OBS_OBJECT_POSE: {"dtype": "float32", "shape": (POSE_DIM,), "names": POSE_NAMES},
        OBS_INITIAL_OBJECT_POSE: {"dtype": "float32", "shape": (POSE_DIM,), "names": POSE_NAMES},
        OBS_TARGET_POSE: {"dtype": "float32", "shape": (POSE_DIM,), "names": POSE_NAMES},
        OBS_AFFORDANCE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, 3), "names": None},
        OBS_OBJECT_POSE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, POSE_DIM), "names": None},
        ACTION: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }
    if camera:
        cam, keys = SyntheticCamera(), CameraKeys(CAMERA)
        hw = (cam.height, cam.width)
        features.update(
            {
                keys.image: {"dtype": "image", "shape": (*hw, 3), "names": ["height", "width", "channels"]},
                keys.depth: {"dtype": "float32", "shape": hw, "names": None},
                keys.segmentation: {"dtype": "float32", "shape": hw, "names": None},
                keys.intrinsics: {"dtype": "float32", "shape": (3, 3), "names": None},
                keys.cam_to_world: {"dtype": "float32", "shape": (4, 4), "names": None},
            }
        )
    return features


def synthetic_episode(
    rng: np.random.Generator,
    length: int,
    num_points: int,
    horizon: int,
    camera: bool = False,
    motion_onset: int | None = None,
) -> list[dict]:
    """Frames (dicts of feature arrays, without "task") of one demonstrated synthetic episode."""
    scene = SyntheticScene.sample(rng, motion_onset)
    ee = scene.ee0.copy()
    frames = []
    for t in range(length):
        frame = scene.frame(t, ee, num_points, camera)
        future = np.arange(t + 1, t + 1 + horizon)
        action = scene.expert_action(t, ee)
        frame.update(
            {
                OBS_CONTACT_POINT: scene.contact(t).astype(np.float32),
                # Single-object task: the target frame is the object's pose at the first frame.
                OBS_TARGET_POSE: scene.pose(0).astype(np.float32),
                OBS_INITIAL_OBJECT_POSE: scene.pose(0).astype(np.float32),
                OBS_AFFORDANCE_TRAJECTORY: np.stack([scene.contact(k) for k in future]).astype(np.float32),
                OBS_OBJECT_POSE_TRAJECTORY: np.stack([scene.pose(k) for k in future]).astype(np.float32),
                ACTION: action,
            }
        )
        frames.append(frame)
        ee = ee + action[:3]
    return frames


def make_synthetic_dataset(
    root: str | Path,
    repo_id: str = "local/affordtraj_synthetic",
    num_episodes: int = 2,
    episode_length: int = 24,
    num_points: int = 64,
    horizon: int = 4,
    fps: int = 20,
    seed: int = 0,
    camera: bool = False,
    motion_onset: int | None = None,
):
    """Write a synthetic affordtraj LeRobotDataset to `root` (which must not exist) and return it.

    Uses LeRobot's own `create` / `add_frame` / `save_episode` / `finalize`, so stats exist for every
    float feature. Episode i's scene is
    `SyntheticScene.sample(np.random.default_rng([seed, i]), motion_onset)`; with `motion_onset` the box
    rests until that step (objects that move only late in an episode).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if root.exists():
        raise FileExistsError(
            f"{root} exists; make_synthetic_dataset never writes into an existing directory."
        )
    dataset = LeRobotDataset.create(
        repo_id=repo_id,
        fps=fps,
        features=synthetic_features(num_points, horizon, camera),
        root=root,
        use_videos=False,
    )
    for i in range(num_episodes):
        rng = np.random.default_rng([seed, i])
        for frame in synthetic_episode(rng, episode_length, num_points, horizon, camera, motion_onset):
            dataset.add_frame({**frame, "task": SYNTHETIC_TASK})
        dataset.save_episode()
    dataset.finalize()
    return dataset
