"""A small synthetic affordtraj dataset with the real feature set, written as a real LeRobotDataset v3.

The scene: a box slides on a table at constant velocity while turning about z at a constant rate; a
contact point is fixed on the box; a point "gripper" moves towards the contact point. Observations
are produced the same way a converter would produce them (through `prepare_point_cloud`), and every
geometric feature is consistent with the others (the contact point lies on the box, the affordance
trajectory is the contact point carried by the future box poses). Used by the tests, the benchmarks
and as a worked example of the dataset layout; not a benchmark task.
"""

from pathlib import Path

import numpy as np

from .constants import (
    ACTION,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_OBJECT_CENTER,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
    POINT_DIM,
    POSE_DIM,
)
from .pointcloud import prepare_point_cloud

SYNTHETIC_TASK = "reach the contact point on the sliding box"
STATE_NAMES = ["ee_x", "ee_y", "ee_z", "gripper"]
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
POSE_NAMES = ["x", "y", "z", "qw", "qx", "qy", "qz"]


def synthetic_features(num_points: int, horizon: int) -> dict:
    """LeRobotDataset feature spec of the affordtraj dataset layout."""
    return {
        OBS_POINTCLOUD: {"dtype": "float32", "shape": (num_points, POINT_DIM), "names": None},
        OBS_STATE: {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        OBS_CONTACT_POINT: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        OBS_OBJECT_CENTER: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        OBS_OBJECT_POSE: {"dtype": "float32", "shape": (POSE_DIM,), "names": POSE_NAMES},
        OBS_TARGET_POSE: {"dtype": "float32", "shape": (POSE_DIM,), "names": POSE_NAMES},
        OBS_AFFORDANCE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, 3), "names": None},
        OBS_OBJECT_POSE_TRAJECTORY: {"dtype": "float32", "shape": (horizon, POSE_DIM), "names": None},
        ACTION: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }


def _yaw_quat(theta: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz quaternions of rotations by `theta` about z."""
    return np.stack([np.cos(theta / 2), 0 * theta, 0 * theta, np.sin(theta / 2)], axis=-1)


def _yaw_rotate(points: np.ndarray, theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.float64)
    return points @ rot.T


def synthetic_episode(rng: np.random.Generator, length: int, num_points: int, horizon: int) -> list[dict]:
    """Frames (dicts of feature arrays, without "task") of one synthetic episode."""
    half = 0.03
    centre0 = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2), half])
    velocity = np.array([rng.uniform(-0.004, 0.004), rng.uniform(-0.004, 0.004), 0.0])
    yaw0, yaw_rate = rng.uniform(-np.pi, np.pi), rng.uniform(-0.05, 0.05)
    contact_local = np.array([half, 0.0, half * 0.5])  # on the box's +x face
    # Box surface and table points in the box's own frame / the world.
    face = rng.uniform(-half, half, size=(600, 3))
    axis = rng.integers(0, 3, size=600)
    face[np.arange(600), axis] = np.sign(rng.uniform(-1, 1, size=600)) * half
    table = np.column_stack([rng.uniform(-0.3, 0.3, 1500), rng.uniform(-0.4, 0.4, 1500), np.zeros(1500)])

    steps = length + horizon
    centres = centre0 + velocity * np.arange(steps)[:, None]
    yaws = yaw0 + yaw_rate * np.arange(steps)
    poses = np.concatenate([centres, _yaw_quat(yaws)], axis=1)  # (steps, 7), qw = cos(yaw/2) may be < 0
    poses[poses[:, 3] < 0, 3:] *= -1  # sign-canonical quaternions
    contacts = np.stack([centres[i] + _yaw_rotate(contact_local, yaws[i]) for i in range(steps)])

    ee = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), 0.2])
    frames = []
    for t in range(length):
        box = centres[t] + _yaw_rotate(face, yaws[t])
        xyz = np.concatenate([box, table, ee[None]])
        rgb = np.concatenate(
            [np.tile([200, 40, 40], (len(box), 1)), np.tile([90, 90, 90], (len(table), 1)), [[40, 200, 40]]]
        ).astype(np.uint8)
        cloud = prepare_point_cloud(
            xyz, rgb, num_points, workspace_min=(-0.5, -0.5, -0.01), workspace_max=(0.5, 0.5, 0.5)
        )
        delta = np.clip(contacts[t] - ee, -0.02, 0.02)
        gripper = 1.0 if np.linalg.norm(contacts[t] - ee) < 0.02 else 0.0
        frames.append(
            {
                OBS_POINTCLOUD: cloud,
                OBS_STATE: np.append(ee, gripper).astype(np.float32),
                OBS_CONTACT_POINT: contacts[t].astype(np.float32),
                OBS_OBJECT_CENTER: centres[t].astype(np.float32),
                OBS_OBJECT_POSE: poses[t].astype(np.float32),
                # Single-object task: the target frame is the object's pose at the first frame.
                OBS_TARGET_POSE: poses[0].astype(np.float32),
                OBS_AFFORDANCE_TRAJECTORY: contacts[t + 1 : t + 1 + horizon].astype(np.float32),
                OBS_OBJECT_POSE_TRAJECTORY: poses[t + 1 : t + 1 + horizon].astype(np.float32),
                ACTION: np.append(delta, gripper).astype(np.float32),
            }
        )
        ee = ee + delta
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
):
    """Write a synthetic affordtraj LeRobotDataset to `root` (which must not exist) and return it.

    Uses LeRobot's own `create` / `add_frame` / `save_episode` / `finalize`, so stats exist for every
    float feature.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if root.exists():
        raise FileExistsError(f"{root} exists; make_synthetic_dataset never writes into an existing directory.")
    dataset = LeRobotDataset.create(
        repo_id=repo_id, fps=fps, features=synthetic_features(num_points, horizon), root=root, use_videos=False
    )
    rng = np.random.default_rng(seed)
    for _ in range(num_episodes):
        for frame in synthetic_episode(rng, episode_length, num_points, horizon):
            dataset.add_frame({**frame, "task": SYNTHETIC_TASK})
        dataset.save_episode()
    dataset.finalize()
    return dataset
