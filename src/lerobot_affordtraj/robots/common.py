"""What every follower of this package shares: the feature-name contract and the camera handling.

Feature names. Both arms report and take `joint_1.pos` ... `joint_6.pos` (rad) and `gripper.pos`
(0 open ... 1 closed), and report the TCP pose `tcp_x.pos` ... `tcp_qz.pos` (metres, unit quaternion wxyz,
robot base frame). `affordtraj-enrich` reads the TCP position and the gripper command by these names, and
`lerobot-rollout` forwards only names ending in `.pos`.

Cameras. A follower's `<cam>` colour image is (H, W, 3) uint8 and, for a camera configured with
`use_depth`, `<cam>_depth` is (H, W, 1) uint16 millimetres (LeRobot's depth convention).
"""

import numpy as np
from lerobot.cameras import make_cameras_from_configs

from ..constants import POSE_NAMES

#: The six joints (radians), in the action vector's order.
JOINT_NAMES = tuple(f"joint_{i}.pos" for i in range(1, 7))
#: Normalised gripper closure, 0 = open ... 1 = closed.
GRIPPER_NAME = "gripper.pos"
#: The TCP pose [x y z qw qx qy qz] (metres, wxyz) in the robot base frame (observation only).
TCP_POSE_NAMES = tuple(f"tcp_{n}.pos" for n in POSE_NAMES)
#: Its position entries (what the contact label of a recorded episode is taken from).
TCP_POSITION_NAMES = TCP_POSE_NAMES[:3]


def uses_depth(camera_config) -> bool:
    """Whether a camera config asks for depth (`use_depth`, e.g. our `affordtraj_realsense` type)."""
    return bool(getattr(camera_config, "use_depth", False))


def make_follower_cameras(robot: str, camera_configs: dict) -> dict:
    """LeRobot's cameras of `camera_configs`, refused at construction when one streams no colour or is
    asked for depth its class cannot read (ValueError naming the robot and the camera)."""
    cameras = make_cameras_from_configs(camera_configs)
    for name, camera in cameras.items():
        if not getattr(camera, "use_rgb", True):
            raise ValueError(f"{robot}: camera {name!r} must stream colour (`use_rgb=true`).")
        if uses_depth(camera_configs[name]) and not (
            hasattr(camera, "read_rgbd") or hasattr(camera, "read_latest_depth")
        ):
            raise ValueError(
                f"{robot}: camera {name!r} has `use_depth=true` but its class {type(camera).__name__} reads "
                "no depth (no `read_rgbd` / `read_latest_depth`); use a depth camera type or turn depth off."
            )
    return cameras


def camera_features(cameras: dict, camera_configs: dict) -> dict[str, tuple[int, int, int]]:
    """`<cam>`: (H, W, 3) and, for depth cameras, `<cam>_depth`: (H, W, 1) (the camera's own size once
    connected, else its config's)."""
    features = {}
    for name, camera in cameras.items():
        cfg = camera_configs[name]
        h = int(getattr(camera, "height", None) or cfg.height)
        w = int(getattr(camera, "width", None) or cfg.width)
        features[name] = (h, w, 3)
        if uses_depth(cfg):
            features[f"{name}_depth"] = (h, w, 1)
    return features


def read_cameras(cameras: dict, camera_configs: dict) -> dict[str, np.ndarray]:
    """One frame per camera: `<cam>` colour and, for depth cameras, `<cam>_depth` (H, W, 1). A camera with
    `read_rgbd` gives both from one frameset (aligned); others are read one stream after the other."""
    obs = {}
    for name, camera in cameras.items():
        depth_wanted = uses_depth(camera_configs[name])
        if hasattr(camera, "read_rgbd"):
            rgb, depth = camera.read_rgbd()
        else:
            rgb = camera.read_latest()
            depth = camera.read_latest_depth() if depth_wanted else None
        obs[name] = rgb
        if depth_wanted:
            depth = np.asarray(depth)
            obs[f"{name}_depth"] = depth[..., None] if depth.ndim == 2 else depth
    return obs


def disconnect_cameras(cameras: dict) -> list[str]:
    """Disconnect every connected camera, each even when another fails; the failures, as messages."""
    problems = []
    for name, camera in cameras.items():
        if camera.is_connected:
            try:
                camera.disconnect()
            except Exception as err:  # noqa: BLE001 - every camera must get its chance to close
                problems.append(f"camera {name!r} did not disconnect: {err}")
    return problems
