"""The tabletop scene of the real-arm pipeline tests: a red 5 cm cube on a grey table, seen obliquely by a
synthetic D455 (`tests/cameras/recording.py`) whose camera-to-base calibration file is written too."""

import json
from pathlib import Path

import numpy as np

from ..cameras.recording import Box, Plane, intrinsics_from_fov, look_at, write_recording

CUBE_CENTER = (0.45, 0.02, 0.025)
CUBE_SIZE = 0.05
WORKSPACE_MIN, WORKSPACE_MAX = (0.2, -0.3, -0.01), (0.8, 0.3, 0.4)


def scene(_i):
    return [
        Plane(point=(0, 0, 0), normal=(0, 0, 1), rgb=(110, 110, 110)),
        Box(center=CUBE_CENTER, size=(CUBE_SIZE,) * 3, rgb=(210, 30, 30)),
    ]


def write_scene_recording(directory: Path, num_frames: int, name: str = "front") -> tuple[Path, Path]:
    """(`.bag`, calibration JSON) of the scene; the camera 0.6 m up, looking
    at the cube from the robot side."""
    camera_to_base = look_at(eye=(0.05, 0.0, 0.6), target=(0.45, 0.0, 0.0), up=(1.0, 0.0, 0.0))
    bag = directory / f"{name}.bag"
    write_recording(
        bag,
        scene,
        num_frames=num_frames,
        fps=10,
        camera_to_scene=camera_to_base,
        color_intrinsics=intrinsics_from_fov(160, 120, 70.0),
        depth_intrinsics=intrinsics_from_fov(128, 96, 80.0),
    )
    calib = directory / f"{name}_calibration.json"
    calib.write_text(json.dumps({"camera_to_base": np.asarray(camera_to_base).tolist()}))
    return bag, calib
