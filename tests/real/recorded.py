"""A dataset in the exact format `lerobot-record` writes with our followers and an RGB-D camera, made
from the ray-cast synthetic scene (so every geometric quantity is known): `observation.images.top`
(colour video), `observation.images.top_depth` (uint16 mm depth video), `observation.state` with
`joint_*.pos`, `gripper.pos`, `tcp_*.pos`, `action` with the joints and `gripper.pos`, and
`meta/affordtraj_cameras.json` as the follower writes it."""

from pathlib import Path

import numpy as np

from lerobot_affordtraj.cameras.records import write_camera_records
from lerobot_affordtraj.synthetic import MAX_STEP, SyntheticScene

CAMERA = "top"
JOINTS = [f"joint_{i}.pos" for i in range(1, 7)]
TCP = ["tcp_x.pos", "tcp_y.pos", "tcp_z.pos", "tcp_qw.pos", "tcp_qx.pos", "tcp_qy.pos", "tcp_qz.pos"]
OBS_NAMES = [*JOINTS, "gripper.pos", *TCP]
ACTION_NAMES = [*JOINTS, "gripper.pos"]
TASK = "pick up the box"


def camera_record(scene: SyntheticScene) -> dict:
    cam = scene.camera
    k = cam.intrinsics
    intr = {
        "width": cam.width,
        "height": cam.height,
        "fx": float(k[0, 0]),
        "fy": float(k[1, 1]),
        "ppx": float(k[0, 2]),
        "ppy": float(k[1, 2]),
        "model": "none",
        "coeffs": [0.0] * 5,
    }
    return {
        "camera_type": "affordtraj_realsense",
        "serial_number": "synthetic",
        "width": cam.width,
        "height": cam.height,
        "intrinsics": intr,
        "depth_intrinsics": intr,
        "depth_aligned_to_color": True,
        "depth_scale_m": 0.001,
        "depth_unit": "mm",
        "extrinsics": cam.cam_to_world.tolist(),
    }


def recorded_episode(scene: SyntheticScene, steps: int):
    """Frames of one teleoperated-looking episode: the TCP moves to the box's contact point and closes."""
    ee, closed = scene.ee0.astype(np.float64).copy(), 0.0
    for t in range(steps):
        rgb, depth, _ = scene.render(t)
        if np.linalg.norm(scene.contact(t) - ee) < MAX_STEP:
            closed = 1.0
        joints = np.concatenate([ee, [0.1 * t, 0.0, 0.0]])  # stand-in joint readings (no kinematics here)
        state = np.concatenate([joints, [closed], ee, [0.0, 1.0, 0.0, 0.0]]).astype(np.float32)
        step = np.clip(scene.contact(t + 1) - ee, -MAX_STEP, MAX_STEP)
        action = np.concatenate([joints + np.append(step, [0, 0, 0]), [closed]]).astype(np.float32)
        depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)[..., None]
        yield {
            "observation.state": state,
            "observation.images.top": rgb,
            "observation.images.top_depth": depth_mm,
            "action": action,
            "task": TASK,
        }
        ee = ee + step


def make_recorded_dataset(
    root: Path, episodes: int = 2, steps: int = 16, seed: int = 0, repo_id="local/recorded"
):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.feature_utils import hw_to_dataset_features

    rng = np.random.default_rng(seed)
    scenes = [SyntheticScene.sample(rng) for _ in range(episodes)]
    for s in scenes:  # start the TCP near the box so it is reached within `steps`
        s.ee0 = s.contact(0) + np.array([0.06, -0.04, 0.12])
    cam = scenes[0].camera
    hw = {name: float for name in OBS_NAMES} | {
        CAMERA: (cam.height, cam.width, 3),
        f"{CAMERA}_depth": (cam.height, cam.width, 1),
    }
    features = hw_to_dataset_features(hw, "observation", use_video=True)
    features.update(hw_to_dataset_features({name: float for name in ACTION_NAMES}, "action"))
    ds = LeRobotDataset.create(repo_id, fps=10, features=features, root=root, use_videos=True)
    write_camera_records(root, "affordtraj_ur7e", {CAMERA: camera_record(scenes[0])})
    for scene in scenes:
        for frame in recorded_episode(scene, steps):
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return scenes
