"""Configs of the fake cameras (LeRobot finds the camera classes in the sibling `fake_camera` module)."""

from dataclasses import dataclass

from lerobot.cameras import CameraConfig


@CameraConfig.register_subclass("ur7e_test_rgbd")
@dataclass(kw_only=True)
class UR7eTestRGBDCameraConfig(CameraConfig):
    """A camera with `read_rgbd()` (like `affordtraj_realsense`): colour and depth from one call."""

    use_depth: bool = True


@CameraConfig.register_subclass("ur7e_test_color")
@dataclass(kw_only=True)
class UR7eTestColorCameraConfig(CameraConfig):
    """A colour-only camera (like LeRobot's OpenCV camera)."""
