"""RealSense RGB-D camera type `affordtraj_realsense` (config here; the camera class is loaded on first use).

Importing this package registers the config with LeRobot's `CameraConfig` registry without importing
pyrealsense2. LeRobot's `make_cameras_from_configs` finds `RealSenseRGBDCamera` here (the config module's
parent package), which imports the camera module and the SDK only then.
"""

from .config_realsense_rgbd import (
    CAMERA_TYPE,
    RealSenseRGBDCameraConfig,
    UnsupportedRealSenseError,
    check_realsense_supported,
)

_LAZY = {"RealSenseRGBDCamera", "depth_to_millimetres", "intrinsics_from_rs"}


def __getattr__(name: str):
    if name in _LAZY:
        from . import camera_realsense_rgbd

        return getattr(camera_realsense_rgbd, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CAMERA_TYPE",
    "RealSenseRGBDCamera",
    "RealSenseRGBDCameraConfig",
    "UnsupportedRealSenseError",
    "check_realsense_supported",
    "depth_to_millimetres",
]
