"""Camera intrinsics and the camera-to-robot-base extrinsics file (no camera SDK needed here).

Frames
------
The camera frame is the **colour optical frame** with OpenCV axes (x right, y down, z forward, metres): the
frame depth aligned to colour and back-projected with the colour intrinsics is expressed in. The
extrinsics map camera-frame points into the robot base frame: ``p_base = T @ [p_cam, 1]``.

Calibration file (JSON, metres), one of two forms::

    {"camera_to_base": [[r00, r01, r02, tx],
                        [r10, r11, r12, ty],
                        [r20, r21, r22, tz],
                        [0,   0,   0,   1 ]],
     "serial_number": "123456789012",          # optional: the camera this calibration belongs to
     "comment": "hand-eye, 2025-01-31"}        # optional, free text

    {"translation": [tx, ty, tz],
     "quaternion_wxyz": [qw, qx, qy, qz],      # our pose convention (constants.py): w first
     "serial_number": "123456789012"}

The loader checks every number is finite, the last row is ``0 0 0 1``, the rotation is orthonormal with
determinant +1 (within `ROTATION_TOL`; it is then projected onto the nearest rotation), the quaternion has
unit norm (within `QUATERNION_TOL`; it is then normalised) and the translation is at most
`MAX_TRANSLATION_M` (a larger one almost always means millimetres). Errors name the file and the fix.
`save_camera_calibration` writes the matrix form and never overwrites an existing file unless asked to.
"""

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.se3 import ROTATION_TOL, rotation_defect

#: Largest accepted | |q| - 1 | of a calibration quaternion.
QUATERNION_TOL = 1e-3
#: Largest accepted camera-to-base translation norm, metres.
MAX_TRANSLATION_M = 10.0

MATRIX_KEY = "camera_to_base"
TRANSLATION_KEY = "translation"
QUATERNION_KEY = "quaternion_wxyz"
SERIAL_KEY = "serial_number"
COMMENT_KEY = "comment"
ALLOWED_KEYS = (MATRIX_KEY, TRANSLATION_KEY, QUATERNION_KEY, SERIAL_KEY, COMMENT_KEY)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of one image stream (librealsense's `rs2_intrinsics`, without the SDK).

    Args:
        width: Image width in pixels.
        height: Image height in pixels.
        fx: Focal length along x, pixels.
        fy: Focal length along y, pixels.
        ppx: Principal point x, pixels (pixel centres at integer coordinates).
        ppy: Principal point y, pixels.
        model: Distortion model name as librealsense spells it ("none", "brown_conrady",
            "inverse_brown_conrady", "modified_brown_conrady", "ftheta", "kannala_brandt4").
        coeffs: The 5 distortion coefficients of `model`.
    """

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: str = "none"
    coeffs: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(
                f"CameraIntrinsics: width/height must be positive, got {self.width}x{self.height}."
            )
        values = (self.fx, self.fy, self.ppx, self.ppy, *self.coeffs)
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"CameraIntrinsics: fx, fy must be positive and all values finite, got {self}.")
        object.__setattr__(self, "coeffs", tuple(float(c) for c in self.coeffs))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 pinhole matrix [[fx, 0, ppx], [0, fy, ppy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.ppx], [0.0, self.fy, self.ppy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dict (the inverse of `from_dict`)."""
        return {
            "width": int(self.width),
            "height": int(self.height),
            "fx": float(self.fx),
            "fy": float(self.fy),
            "ppx": float(self.ppx),
            "ppy": float(self.ppy),
            "model": self.model,
            "coeffs": list(self.coeffs),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "CameraIntrinsics":
        return cls(
            width=int(data["width"]),
            height=int(data["height"]),
            fx=float(data["fx"]),
            fy=float(data["fy"]),
            ppx=float(data["ppx"]),
            ppy=float(data["ppy"]),
            model=str(data.get("model", "none")),
            coeffs=tuple(float(c) for c in data.get("coeffs", (0.0,) * 5)),
        )


@dataclass(frozen=True)
class CameraCalibration:
    """A validated camera-to-base calibration.

    Args:
        camera_to_base: (4, 4) float64 homogeneous transform, colour optical frame -> robot base, metres.
        serial_number: Serial number of the camera the file was made for, or None when the file names none.
        path: The file it was loaded from (None when built in memory).
        comment: The file's free-text comment, if any.
    """

    camera_to_base: np.ndarray
    serial_number: str | None = None
    path: Path | None = None
    comment: str | None = None


def _fail(source: str, problem: str) -> ValueError:
    return ValueError(
        f"Camera calibration {source}: {problem}. Expected JSON (metres) with either "
        f'"{MATRIX_KEY}": a 4x4 row-major list whose last row is [0, 0, 0, 1], or "{TRANSLATION_KEY}": '
        f'[x, y, z] with "{QUATERNION_KEY}": [qw, qx, qy, qz]; see '
        "lerobot_affordtraj/cameras/calibration.py. Fix the file (or recalibrate) and retry."
    )


def _number_array(value: Any, shape: tuple[int, ...], name: str, source: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise _fail(source, f'"{name}" must contain only numbers ({e})') from e
    if arr.shape != shape:
        raise _fail(source, f'"{name}" must have shape {shape}, got {arr.shape}')
    if not np.isfinite(arr).all():
        raise _fail(source, f'"{name}" contains NaN or infinite values')
    return arr


def validate_camera_to_base(matrix: Any, source: str = "(in memory)") -> np.ndarray:
    """Check a camera-to-base transform and return it as a (4, 4) float64 array with an exact rotation.

    Raises:
        ValueError: Non-finite values, a last row other than 0 0 0 1, a rotation that is not orthonormal
            with determinant +1 (within `ROTATION_TOL`), or a translation beyond `MAX_TRANSLATION_M`.
    """
    t = _number_array(matrix, (4, 4), MATRIX_KEY, source)
    if not np.allclose(t[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9, rtol=0.0):
        raise _fail(source, f"the last row of the 4x4 transform must be [0, 0, 0, 1], got {t[3].tolist()}")
    rot = t[:3, :3]
    ortho_err, det = rotation_defect(rot)
    if ortho_err > ROTATION_TOL or abs(det - 1.0) > ROTATION_TOL:
        hint = " (a reflection: check the axis convention)" if det < 0 else ""
        raise _fail(
            source,
            f"the 3x3 rotation block is not a rotation{hint}: max |R^T R - I| = {ortho_err:.2e}, det = "
            f"{det:.6f} (tolerance {ROTATION_TOL:g}); write the rotation with more decimals",
        )
    norm = float(np.linalg.norm(t[:3, 3]))
    if norm > MAX_TRANSLATION_M:
        raise _fail(
            source, f"translation norm {norm:.3f} exceeds {MAX_TRANSLATION_M} m: translations are in metres"
        )
    u, _, vt = np.linalg.svd(rot)
    out = t.copy()
    out[:3, :3] = u @ vt  # nearest rotation (within ROTATION_TOL of the given one)
    return out


def pose_to_camera_to_base(translation: Any, quaternion_wxyz: Any, source: str = "(in memory)") -> np.ndarray:
    """(4, 4) transform from a translation (3,) and a wxyz quaternion (4,), validated like the file."""
    import torch

    from ..geometry.se3 import quat_to_matrix

    t = _number_array(translation, (3,), TRANSLATION_KEY, source)
    q = _number_array(quaternion_wxyz, (4,), QUATERNION_KEY, source)
    qn = float(np.linalg.norm(q))
    if abs(qn - 1.0) > QUATERNION_TOL:
        raise _fail(
            source, f'"{QUATERNION_KEY}" must be a unit quaternion [qw, qx, qy, qz], got norm {qn:.6f}'
        )
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(torch.from_numpy(q / qn)).numpy()
    out[:3, 3] = t
    return validate_camera_to_base(out, source)


def camera_calibration_from_dict(data: Any, source: str = "(in memory)") -> CameraCalibration:
    """Parse one calibration JSON object (see the module docstring); `source` names it in errors."""
    if not isinstance(data, dict):
        raise _fail(source, f"the top level must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(ALLOWED_KEYS))
    if unknown:
        hint = ""
        if any(k.startswith("quat") or k in ("rotation", "q") for k in unknown):
            hint = f' (quaternions go in "{QUATERNION_KEY}", scalar first)'
        raise _fail(source, f"unknown keys {unknown}{hint}; allowed keys are {list(ALLOWED_KEYS)}")
    has_matrix = MATRIX_KEY in data
    has_pose = TRANSLATION_KEY in data or QUATERNION_KEY in data
    if has_matrix and has_pose:
        raise _fail(
            source, f'give either "{MATRIX_KEY}" or "{TRANSLATION_KEY}" + "{QUATERNION_KEY}", not both'
        )
    if has_matrix:
        matrix = validate_camera_to_base(data[MATRIX_KEY], source)
    elif TRANSLATION_KEY in data and QUATERNION_KEY in data:
        matrix = pose_to_camera_to_base(data[TRANSLATION_KEY], data[QUATERNION_KEY], source)
    elif has_pose:
        missing = QUATERNION_KEY if TRANSLATION_KEY in data else TRANSLATION_KEY
        raise _fail(source, f'"{missing}" is missing')
    else:
        raise _fail(source, "no transform found")
    serial = data.get(SERIAL_KEY)
    if serial is not None and not isinstance(serial, str | int):
        raise _fail(source, f'"{SERIAL_KEY}" must be a string, got {serial!r}')
    comment = data.get(COMMENT_KEY)
    return CameraCalibration(
        camera_to_base=matrix,
        serial_number=None if serial is None else str(serial),
        path=None,
        comment=None if comment is None else str(comment),
    )


def load_camera_calibration(path: str | Path) -> CameraCalibration:
    """Load and validate a calibration file.

    Raises:
        FileNotFoundError: No file at `path`.
        ValueError: The file is not JSON or does not follow the format (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"Camera calibration file {path} does not exist: check `calibration_path`, or "
            "write one with lerobot_affordtraj.cameras.calibration.save_camera_calibration "
            "(format in that module's docstring)."
        )
    source = str(path)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _fail(source, f"not valid JSON ({e})") from e
    calibration = camera_calibration_from_dict(data, source)
    return CameraCalibration(calibration.camera_to_base, calibration.serial_number, path, calibration.comment)


def save_camera_calibration(
    path: str | Path,
    camera_to_base: Any,
    *,
    serial_number: str | None = None,
    comment: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Validate `camera_to_base` (4, 4) and write it in the matrix form (atomically).

    Raises:
        FileExistsError: `path` exists and `overwrite` is False (an existing calibration is never replaced
            silently).
        ValueError: The transform fails `validate_camera_to_base`.
    """
    path = Path(path)
    matrix = validate_camera_to_base(camera_to_base, str(path))
    if path.exists() and not overwrite:
        raise FileExistsError(
            f"{path} already exists; choose another path or pass overwrite=True to replace that calibration."
        )
    data: dict[str, Any] = {MATRIX_KEY: matrix.tolist()}
    if serial_number is not None:
        data[SERIAL_KEY] = str(serial_number)
    if comment is not None:
        data[COMMENT_KEY] = comment
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
        if overwrite:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # fails if the file appeared meanwhile: never replaces a calibration
    except FileExistsError as e:
        raise FileExistsError(f"{path} already exists; choose another path or pass overwrite=True.") from e
    finally:
        Path(tmp).unlink(missing_ok=True)
    return path
