"""`affordtraj_realsense`: synthetic `.bag` recordings (real pyrealsense2 software device + recorder) played
through `RealSenseRGBDCamera` and the real librealsense pipeline, `rs.align` included.

Geometry tolerances (stated here and in the report):
* fronto-parallel scene (plane 0.8 m, box face 0.6 m): on pixels whose 5x5 neighbourhood sees one surface,
  aligned depth equals the true colour-camera depth within 1 mm (z16 quantisation), and box pixels
  back-project inside the box face (x, y within 1 mm of its extent);
* tilted table + cube seen from 45 deg, points taken to the base frame with the calibration file: interior
  points lie within 8 mm of their true surface (max) and 3 mm (median). The bound is alignment's own
  resampling error: each colour pixel takes the depth of the depth pixel covering it, and one depth pixel
  spans about 1.5 cm of depth on the tilted table at this resolution.
"""

import json
import subprocess
import sys
import time

import numpy as np
import pytest
from lerobot.cameras.configs import CameraConfig
from lerobot.cameras.utils import make_cameras_from_configs
from lerobot.utils.errors import DeviceNotConnectedError
from scipy.ndimage import maximum_filter, minimum_filter

from lerobot_affordtraj.cameras.calibration import save_camera_calibration
from lerobot_affordtraj.cameras.realsense_rgbd import (
    RealSenseRGBDCamera,
    RealSenseRGBDCameraConfig,
    UnsupportedRealSenseError,
    check_realsense_supported,
    depth_to_millimetres,
)

from ..helpers import PROBE_TIMEOUT_S
from .recording import Box, Plane, intrinsics_from_fov, look_at, write_recording

pytest.importorskip("pyrealsense2")

TIMEOUT_MS = 300  # short read timeout for the fault tests
PLANE = Plane(point=(0.0, 0.0, 0.8), normal=(0.0, 0.0, -1.0), rgb=(50, 60, 70))
BOX = Box(center=(0.06, 0.02, 0.65), size=(0.2, 0.2, 0.1), rgb=(200, 0, 0))  # front face at z = 0.6 m


def indexed_scene(i):
    """Frame i: plane at 0.80 + 0.01 i m with red channel i (depth and colour both tell the frame)."""
    return [Plane((0.0, 0.0, 0.8 + 0.01 * i), (0.0, 0.0, -1.0), (i, 60, 70))]


def camera(path, **kwargs) -> RealSenseRGBDCamera:
    return RealSenseRGBDCamera(RealSenseRGBDCameraConfig(playback_path=path, **kwargs))


def back_project(depth_mm, intr):
    """(H, W, 1) mm depth -> (H, W, 3) metres, colour optical frame."""
    z = depth_mm[..., 0].astype(np.float64) / 1000.0
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    return np.stack([(u - intr.ppx) / intr.fx * z, (v - intr.ppy) / intr.fy * z, z], axis=-1)


def interior(mask):
    """Pixels whose 5x5 neighbourhood has one value of `mask`. `rs.align` splats every depth pixel over the
    colour pixels its footprint covers, nearest depth winning, so foreground edges grow by up to about one
    depth pixel (1-2 colour pixels here): a 2-pixel margin leaves them out."""
    return minimum_filter(mask, 5) == maximum_filter(mask, 5)


@pytest.fixture(scope="module")
def box_recording(tmp_path_factory):
    """Plane + box, colour 64x48 (70 deg) vs depth 48x36 (80 deg), 15 mm baseline, 3 frames, 1 mm units."""
    return write_recording(tmp_path_factory.mktemp("rs") / "box.bag", [PLANE, BOX], num_frames=3)


@pytest.fixture(scope="module")
def indexed_recording(tmp_path_factory):
    return write_recording(tmp_path_factory.mktemp("rs") / "indexed.bag", indexed_scene, num_frames=4)


# ----------------------------------------------------------------------------- config and registration
def test_config_registered_and_parsed_by_draccus():
    import draccus

    assert CameraConfig.get_choice_class("affordtraj_realsense") is RealSenseRGBDCameraConfig
    cfg = draccus.decode(
        CameraConfig,
        {"type": "affordtraj_realsense", "playback_path": "a.bag", "fps": 30, "width": 64, "height": 48},
    )
    assert isinstance(cfg, RealSenseRGBDCameraConfig) and cfg.type == "affordtraj_realsense"
    assert cfg.use_depth and cfg.use_rgb  # what LeRobot's robots look at to add `<cam>_depth`


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({}, "serial_number_or_name"),
        ({"playback_path": "a.db3"}, r"\.bag"),
        ({"serial_number_or_name": "1", "fps": 30}, "together"),
        ({"serial_number_or_name": "1", "depth_width": 48}, "depth_width"),
        ({"serial_number_or_name": "1", "read_timeout_ms": 0}, "read_timeout_ms"),
        ({"serial_number_or_name": "1", "warmup_s": -1}, "warmup_s"),
        (
            {
                "serial_number_or_name": "1",
                "fps": 30,
                "width": 64,
                "height": 48,
                "align_depth_to_color": False,
                "depth_width": 48,
                "depth_height": 36,
            },
            "colour resolution",
        ),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RealSenseRGBDCameraConfig(**kwargs)


def test_import_stays_light():
    code = (
        "import sys, lerobot_affordtraj.cameras; "
        "print(sorted(m for m in ('pyrealsense2', 'cv2', 'lerobot.cameras.realsense') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=PROBE_TIMEOUT_S, check=True
    )
    assert out.stdout.strip() == "[]"


# ----------------------------------------------------------------------------- L515
@pytest.mark.parametrize(
    ("name", "line"),
    [("Intel RealSense L515", "L500"), ("Intel RealSense L515", None), (None, "L500"), ("L535", "")],
)
def test_l515_rejected(name, line):
    with pytest.raises(UnsupportedRealSenseError) as e:
        check_realsense_supported(name, line)
    msg = str(e.value)
    assert "D4xx" in msg and "2.54.2" in msg and "Python 3.11" in msg and "source" in msg


def test_d4xx_accepted_and_l515_name_rejected_by_config():
    check_realsense_supported("Intel RealSense D455", "D400")
    check_realsense_supported("", None)
    with pytest.raises(UnsupportedRealSenseError):
        RealSenseRGBDCameraConfig(serial_number_or_name="Intel RealSense L515")


def test_l515_recording_rejected_on_connect(tmp_path):
    rec = write_recording(
        tmp_path / "l515.bag",
        [PLANE],
        num_frames=1,
        name="Intel RealSense L515",
        product_line="L500",
        depth_scale=0.00025,
    )
    cam = camera(rec.path)
    with pytest.raises(UnsupportedRealSenseError, match="L515"):
        cam.connect()
    assert not cam.is_connected and cam.thread is None


# ----------------------------------------------------------------------------- depth units
def test_depth_to_millimetres():
    raw = np.array([0, 1, 600, 65535], dtype=np.uint16)
    assert np.array_equal(depth_to_millimetres(raw, np.float32(0.001)), raw)  # float32 0.001 from the SDK
    assert np.array_equal(
        depth_to_millimetres(np.array([0, 6000, 6004, 6006], np.uint16), 0.0001), [0, 600, 600, 601]
    )
    assert np.array_equal(
        depth_to_millimetres(np.array([0, 100, 6553, 6554], np.uint16), 0.01), [0, 1000, 65530, 0]
    )
    assert depth_to_millimetres(raw, 0.00025).dtype == np.uint16
    with pytest.raises(ValueError, match="depth_scale_m"):
        depth_to_millimetres(raw, 0.0)


# ----------------------------------------------------------------------------- playback, geometry
def test_make_cameras_from_configs_plays_recording(box_recording):
    cams = make_cameras_from_configs({"top": RealSenseRGBDCameraConfig(playback_path=box_recording.path)})
    cam = cams["top"]
    assert type(cam) is RealSenseRGBDCamera
    with pytest.raises(DeviceNotConnectedError):
        _ = cam.intrinsics
    cam.connect()
    try:
        rgb, depth = cam.read_rgbd()
        assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
        assert depth.shape == (48, 64, 1) and depth.dtype == np.uint16
        assert (cam.width, cam.height, cam.fps) == (64, 48, 30)
        assert cam.read().shape == (48, 64, 3)  # LeRobot's colour read still works
    finally:
        cam.disconnect()
    assert not cam.is_connected


def test_aligned_depth_reproduces_geometry(box_recording):
    rec = box_recording
    cam = camera(rec.path)
    cam.connect()
    try:
        rgb, depth = cam.read_rgbd()
        intr = cam.intrinsics
        assert cam.depth_intrinsics == intr
        assert cam.depth_scale_m == pytest.approx(0.001)
    finally:
        cam.disconnect()
    expected = rec.color_intrinsics
    assert (intr.width, intr.height, intr.model) == (expected.width, expected.height, "none")
    assert np.allclose(
        [intr.fx, intr.fy, intr.ppx, intr.ppy],
        [expected.fx, expected.fy, expected.ppx, expected.ppy],
        atol=1e-4,
    )
    np.testing.assert_array_equal(rgb, rec.expected_color(0))  # colour is recorded losslessly

    assert np.count_nonzero(depth) / depth.size > 0.99
    true_z = rec.expected_depth_m(0)
    is_box = true_z < 0.7
    inner = interior(is_box)
    z = depth[..., 0] / 1000.0
    assert np.abs(z - true_z)[inner].max() <= 0.001 + 1e-9
    assert set(np.unique(depth[..., 0][inner])) == {600, 800}  # mm, exactly
    points = back_project(depth, intr)
    box_points = points[inner & is_box]
    lo = np.array(BOX.center[:2]) - np.array(BOX.size[:2]) / 2
    hi = np.array(BOX.center[:2]) + np.array(BOX.size[:2]) / 2
    assert len(box_points) > 50
    assert (box_points[:, :2] >= lo - 0.001).all() and (box_points[:, :2] <= hi + 0.001).all()


def test_base_frame_geometry_with_calibration_and_record(tmp_path):
    table = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (90, 90, 90))
    cube = Box((0.05, 0.0, 0.03), (0.08, 0.08, 0.06), (200, 30, 30))
    camera_to_base = look_at(eye=(0.0, -0.45, 0.55), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0))
    rec = write_recording(
        tmp_path / "table.bag",
        [table, cube],
        num_frames=1,
        camera_to_scene=camera_to_base,
        color_intrinsics=intrinsics_from_fov(160, 120, 70.0),
        depth_intrinsics=intrinsics_from_fov(106, 80, 80.0),
    )
    calib = save_camera_calibration(tmp_path / "top.json", camera_to_base, serial_number=rec.serial_number)
    cam = camera(rec.path, calibration_path=calib)
    cam.connect()
    try:
        rgb, depth = cam.read_rgbd()
        record = cam.calibration_record()
    finally:
        cam.disconnect()
    np.testing.assert_allclose(cam.extrinsics, camera_to_base, atol=1e-12)

    points = back_project(depth, cam.intrinsics) @ cam.extrinsics[:3, :3].T + cam.extrinsics[:3, 3]
    on_cube = (rgb == cube.rgb).all(-1)
    inner = interior(on_cube) & (depth[..., 0] > 0)
    q = np.abs(points - np.array(cube.center)) - np.array(cube.size) / 2
    cube_dist = np.abs(np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0))
    dist = np.where(on_cube, cube_dist, np.abs(points[..., 2]))[inner]
    assert on_cube[inner].sum() > 100 and (~on_cube[inner]).sum() > 1000
    assert dist.max() < 0.008 and np.median(dist) < 0.003

    # What every dataset stores: JSON round trip and content.
    record = json.loads(json.dumps(record))
    assert record["camera_type"] == "affordtraj_realsense"
    assert (record["serial_number"], record["name"], record["product_line"], record["firmware_version"]) == (
        rec.serial_number,
        rec.name,
        rec.product_line,
        rec.firmware_version,
    )
    assert (record["width"], record["height"], record["fps"]) == (160, 120, 30)
    assert record["intrinsics"]["fx"] == pytest.approx(rec.color_intrinsics.fx, abs=1e-4)
    assert record["depth_intrinsics"] == record["intrinsics"] and record["depth_aligned_to_color"]
    assert record["depth_sensor_intrinsics"]["width"] == 106
    assert record["depth_scale_m"] == pytest.approx(0.001) and record["depth_unit"] == "mm"
    np.testing.assert_allclose(record["depth_to_color"], rec.depth_to_color, atol=1e-7)
    np.testing.assert_allclose(record["extrinsics"], camera_to_base, atol=1e-12)
    assert record["extrinsics_source"] == str(calib) and record["source"] == "playback"


def test_other_depth_scale_still_millimetres(tmp_path):
    rec = write_recording(tmp_path / "d405.bag", [PLANE, BOX], num_frames=1, depth_scale=0.0001)
    cam = camera(rec.path)
    cam.connect()
    try:
        _, depth = cam.read_rgbd()
        assert cam.depth_scale_m == pytest.approx(0.0001)
        assert cam.calibration_record()["depth_scale_m"] == pytest.approx(0.0001)
    finally:
        cam.disconnect()
    inner = interior(rec.expected_depth_m(0) < 0.7)
    assert set(np.unique(depth[..., 0][inner])) == {600, 800}


def test_unaligned_depth_needs_equal_resolution(tmp_path, box_recording):
    with pytest.raises(ValueError, match="colour resolution"):
        camera(box_recording.path, align_depth_to_color=False).connect()
    rec = write_recording(
        tmp_path / "equal.bag", [PLANE], num_frames=1, depth_intrinsics=intrinsics_from_fov(64, 48, 80.0)
    )
    cam = camera(rec.path, align_depth_to_color=False)
    cam.connect()
    try:
        _, depth = cam.read_rgbd()
        assert cam.depth_intrinsics.fx == pytest.approx(rec.depth_intrinsics.fx, abs=1e-4)
        assert cam.depth_intrinsics != cam.intrinsics
        assert depth.shape == (48, 64, 1)
    finally:
        cam.disconnect()


def test_no_calibration_is_identity_with_warning(box_recording, caplog):
    with caplog.at_level("WARNING"):
        cam = camera(box_recording.path)
    assert "identity" in caplog.text
    np.testing.assert_array_equal(cam.extrinsics, np.eye(4))
    cam.connect()
    try:
        assert cam.calibration_record()["extrinsics_source"] is None
    finally:
        cam.disconnect()


def test_serial_mismatches_rejected(tmp_path, box_recording):
    with pytest.raises(ValueError, match="999"):
        camera(box_recording.path, serial_number_or_name="999").connect()
    other = save_camera_calibration(tmp_path / "other.json", np.eye(4), serial_number="555")
    cam = camera(box_recording.path, calibration_path=other)
    with pytest.raises(ValueError, match="555"):
        cam.connect()
    assert not cam.is_connected


# ----------------------------------------------------------------------------- stepping, timeouts, faults
def test_frame_stepped_playback_order_pairs_and_end(indexed_recording):
    cam = camera(indexed_recording.path, read_timeout_ms=TIMEOUT_MS)
    cam.connect()
    try:
        rgb, depth = cam.read_rgbd()
        assert (rgb[0, 0, 0], depth[0, 0, 0]) == (0, 800)
        # LeRobot robots call read_latest() then read_latest_depth(): one frameset per pair.
        for i in (1, 2):
            assert cam.read_latest()[0, 0, 0] == i
            assert cam.read_latest_depth()[0, 0, 0] == 800 + 10 * i
        assert cam.async_read()[0, 0, 0] == 3
        start = time.perf_counter()
        with pytest.raises(TimeoutError, match=r"ended after 4 framesets"):
            cam.read_rgbd()
        assert time.perf_counter() - start < 5 * TIMEOUT_MS / 1000
    finally:
        cam.disconnect()


def test_real_time_playback_background_reader(tmp_path):
    rec = write_recording(tmp_path / "paced.bag", indexed_scene, num_frames=6, paced=True)
    cam = camera(rec.path, playback_real_time=True, read_timeout_ms=TIMEOUT_MS)
    cam.connect()
    try:
        assert cam.thread is not None and cam.thread.is_alive()
        seen = []
        with pytest.raises(TimeoutError, match="ended"):
            while len(seen) < 20:
                rgb, depth = cam.read_rgbd()
                seen.append((int(rgb[0, 0, 0]), int(depth[0, 0, 0])))
        assert [d - 800 for _, d in seen] == [10 * c for c, _ in seen]  # colour and depth of one frameset
        assert [c for c, _ in seen] == sorted({c for c, _ in seen}) and seen[-1][0] == 5
        with pytest.raises(TimeoutError, match="too old"):
            cam.read_latest(max_age_ms=50)
        thread = cam.thread
    finally:
        cam.disconnect()
    assert not thread.is_alive() and cam.thread is None


def test_missing_and_corrupt_playback_files(tmp_path, box_recording):
    with pytest.raises(FileNotFoundError, match="missing.bag"):
        camera(tmp_path / "missing.bag").connect()
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    truncated = tmp_path / "truncated.bag"
    data = box_recording.path.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    for path in (garbage, truncated):
        cam = camera(path, read_timeout_ms=TIMEOUT_MS)
        with pytest.raises(ValueError, match=path.name) as e:
            cam.connect()
        assert ".bag recording" in str(e.value)
        assert not cam.is_connected


def test_recording_mode_mismatch_is_clear(box_recording):
    cam = camera(box_recording.path, fps=30, width=640, height=480)
    with pytest.raises(ValueError, match="640x480"):
        cam.connect()


def test_empty_recording_times_out_on_connect(tmp_path):
    rec = write_recording(tmp_path / "empty.bag", [PLANE], num_frames=0)
    cam = camera(rec.path, read_timeout_ms=TIMEOUT_MS)
    with pytest.raises(TimeoutError, match="after 0 framesets"):
        cam.connect()
    assert not cam.is_connected
    with pytest.raises(DeviceNotConnectedError):
        cam.read_rgbd()
