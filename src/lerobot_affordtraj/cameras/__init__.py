"""LeRobot camera types of lerobot-affordtraj (`--robot.cameras='{top: {type: affordtraj_realsense, ...}}'`).

Importing this package registers the camera configs only; camera classes and their SDKs load on first use.
`calibration` holds the intrinsics dataclass and the camera-to-base extrinsics file format.
"""

from .calibration import (
    CameraCalibration,
    CameraIntrinsics,
    load_camera_calibration,
    save_camera_calibration,
)
from .realsense_rgbd import (
    RealSenseRGBDCameraConfig,
    UnsupportedRealSenseError,
    check_realsense_supported,
)

__all__ = [
    "CameraCalibration",
    "CameraIntrinsics",
    "RealSenseRGBDCameraConfig",
    "UnsupportedRealSenseError",
    "check_realsense_supported",
    "load_camera_calibration",
    "save_camera_calibration",
]
