"""Camera-to-base calibration files and the intrinsics dataclass (no camera SDK involved)."""

import json
import math

import numpy as np
import pytest

from lerobot_affordtraj.cameras.calibration import (
    CameraIntrinsics,
    load_camera_calibration,
    save_camera_calibration,
    validate_camera_to_base,
)

# 90 deg about z, then translation: camera x -> base y.
ROT_Z90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
T = np.eye(4)
T[:3, :3] = ROT_Z90
T[:3, 3] = [0.4, -0.1, 0.6]


def write(tmp_path, data, name="calib.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def test_matrix_and_quaternion_forms_agree(tmp_path):
    m = load_camera_calibration(
        write(tmp_path, {"camera_to_base": T.tolist(), "serial_number": "123"}, "m.json")
    )
    c = math.cos(math.pi / 4)
    q = load_camera_calibration(
        write(tmp_path, {"translation": [0.4, -0.1, 0.6], "quaternion_wxyz": [c, 0.0, 0.0, c]}, "q.json")
    )
    np.testing.assert_allclose(m.camera_to_base, T, atol=1e-12)
    np.testing.assert_allclose(q.camera_to_base, T, atol=1e-12)
    assert m.serial_number == "123" and q.serial_number is None and m.path.name == "m.json"


def test_slightly_rounded_rotation_is_projected(tmp_path):
    rounded = np.round(validate_camera_to_base(T) @ _rot_x(0.3), 5)  # 5 decimals, as people write them
    loaded = load_camera_calibration(write(tmp_path, {"camera_to_base": rounded.tolist()})).camera_to_base
    r = loaded[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(loaded, rounded, atol=1e-4)


def _rot_x(a):
    out = np.eye(4)
    out[1:3, 1:3] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return out


def _with(**changes):
    m = T.copy()
    for (i, j), v in changes.get("entries", {}).items():
        m[i, j] = v
    return m.tolist()


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"camera_to_base": _with(entries={(0, 0): 0.9})}, "not a rotation"),
        ({"camera_to_base": (np.diag([1.0, 1.0, -1.0, 1.0])).tolist()}, "reflection"),
        ({"camera_to_base": _with(entries={(3, 0): 0.1})}, "last row"),
        ({"camera_to_base": _with(entries={(0, 3): float("nan")})}, "NaN"),
        ({"camera_to_base": _with(entries={(0, 3): 400.0})}, "metres"),
        ({"camera_to_base": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, r"shape \(4, 4\)"),
        ({"camera_to_base": [["a"] * 4] * 4}, "only numbers"),
        ({"translation": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1]}, "scalar first"),
        ({"translation": [0, 0, 0], "quaternion_wxyz": [2, 0, 0, 0]}, "unit quaternion"),
        ({"translation": [0, 0, 0]}, "quaternion_wxyz.*missing"),
        (
            {"camera_to_base": T.tolist(), "translation": [0, 0, 0], "quaternion_wxyz": [1, 0, 0, 0]},
            "not both",
        ),
        ({"comment": "empty"}, "no transform"),
        ([1, 2, 3], "JSON object"),
        ("{not json", "not valid JSON"),
    ],
)
def test_bad_files_name_the_file_and_the_format(tmp_path, data, match):
    path = write(tmp_path, data)
    with pytest.raises(ValueError, match=match) as e:
        load_camera_calibration(path)
    assert str(path) in str(e.value) and "camera_to_base" in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="calibration_path"):
        load_camera_calibration(tmp_path / "nope.json")


def test_save_round_trip_and_never_overwrites(tmp_path):
    path = save_camera_calibration(tmp_path / "sub" / "top.json", T, serial_number="42", comment="hand-eye")
    loaded = load_camera_calibration(path)
    np.testing.assert_allclose(loaded.camera_to_base, T, atol=1e-15)
    assert (loaded.serial_number, loaded.comment) == ("42", "hand-eye")
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        save_camera_calibration(path, np.eye(4))
    assert path.read_bytes() == before
    save_camera_calibration(path, np.eye(4), overwrite=True)
    np.testing.assert_array_equal(load_camera_calibration(path).camera_to_base, np.eye(4))
    assert sorted(p.name for p in path.parent.iterdir()) == ["top.json"]  # no temporary file left
    with pytest.raises(ValueError, match="last row"):
        save_camera_calibration(tmp_path / "bad.json", np.zeros((4, 4)))
    assert not (tmp_path / "bad.json").exists()


def test_intrinsics_dataclass():
    intr = CameraIntrinsics(640, 480, 600.0, 601.0, 319.5, 239.5, "brown_conrady", (0.1, 0, 0, 0, 0))
    np.testing.assert_array_equal(intr.K, [[600.0, 0, 319.5], [0, 601.0, 239.5], [0, 0, 1]])
    assert CameraIntrinsics.from_dict(json.loads(json.dumps(intr.to_dict()))) == intr
    with pytest.raises(ValueError, match="positive"):
        CameraIntrinsics(0, 480, 600.0, 600.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        CameraIntrinsics(640, 480, float("nan"), 600.0, 0.0, 0.0)
    with pytest.raises(AttributeError):
        intr.fx = 1.0  # frozen
