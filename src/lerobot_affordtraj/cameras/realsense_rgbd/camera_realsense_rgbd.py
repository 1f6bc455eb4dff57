"""`RealSenseRGBDCamera`: LeRobot's RealSense camera with aligned metric depth, intrinsics and extrinsics.

What LeRobot's `RealSenseCamera(use_depth=True)` lacks for a point-cloud policy, added here:

* depth aligned to the colour image (`rs.align`), converted with the device's depth scale to uint16
  millimetres (H, W, 1) (0 = no depth; values beyond 65535 mm become 0, never wrap);
* colour and depth of one frameset handed out together (`read_rgbd`);
* colour intrinsics, depth scale, depth-to-colour extrinsics, device identity and the camera-to-base
  calibration (`calibration_record()`, to store with every dataset);
* playback of a `.bag` recording through the librealsense pipeline, frame-stepped or in real time;
* a clear error for the L515 (no Python 3.12 pyrealsense2 supports it) and timeouts on every read.

Reading model. A live camera (and real-time playback) runs LeRobot's background reader: every read returns
the newest frameset, `read_rgbd`/`read`/`async_read` wait for one newer than the last they returned.
Frame-stepped playback (the default for `playback_path`) has no background reader: reads pull framesets from
the file in order, no throttling, none dropped; each frameset is handed out at most once per stream, so a
`read_latest()` + `read_latest_depth()` pair (what LeRobot's robots do) gets colour and depth of one
frameset and the next pair gets the next one. `read_rgbd` always returns a frameset not returned before.
"""

import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.cameras.camera import Camera
from lerobot.cameras.realsense.camera_realsense import RealSenseCamera
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected
from lerobot.utils.errors import DeviceNotConnectedError

from ..calibration import CameraCalibration, CameraIntrinsics, load_camera_calibration
from .config_realsense_rgbd import CAMERA_TYPE, RealSenseRGBDCameraConfig, check_realsense_supported

try:
    import pyrealsense2 as rs
except ImportError:  # pragma: no cover - pyrealsense2 is part of the robots extra
    rs = None

logger = logging.getLogger(__name__)

INSTALL_HINT = (
    "pip install 'lerobot_policy_affordtraj[robots]'  (pyrealsense2 >= 2.56, < 2.57; Debian: libusb-1.0-0)"
)
MM_PER_M = 1000.0
UINT16_MAX = np.iinfo(np.uint16).max
#: Colour optical frame, OpenCV axes: what depth aligned to colour back-projects into.
CAMERA_FRAME = "colour optical frame, OpenCV axes (x right, y down, z forward), metres"
_COLOR, _DEPTH = "color", "depth"


def depth_to_millimetres(raw: np.ndarray, depth_scale_m: float) -> np.ndarray:
    """z16 depth units -> uint16 millimetres (same shape).

    Args:
        raw: uint16 depth in device units (0 = no depth).
        depth_scale_m: Metres per unit (D4xx 0.001, D405 0.0001).
    Returns:
        uint16 millimetres, rounded; 0 stays 0 and values above 65535 mm become 0 (invalid), never wrap.
    """
    if not np.isfinite(depth_scale_m) or depth_scale_m <= 0:
        raise ValueError(f"depth_scale_m must be a positive number of metres per unit, got {depth_scale_m}.")
    factor = depth_scale_m * MM_PER_M
    if abs(factor - 1.0) < 1e-6:  # 1 mm units (D4xx default; the SDK reports 0.001 as float32)
        return np.array(raw, dtype=np.uint16, copy=True)
    mm = np.rint(np.asarray(raw, dtype=np.float64) * factor)
    mm[mm > UINT16_MAX] = 0
    return mm.astype(np.uint16)


def intrinsics_from_rs(intr: Any) -> CameraIntrinsics:
    """`rs.intrinsics` -> `CameraIntrinsics`."""
    return CameraIntrinsics(
        width=int(intr.width),
        height=int(intr.height),
        fx=float(intr.fx),
        fy=float(intr.fy),
        ppx=float(intr.ppx),
        ppy=float(intr.ppy),
        model=intr.model.name,
        coeffs=tuple(float(c) for c in intr.coeffs),
    )


def extrinsics_to_matrix(extr: Any) -> np.ndarray:
    """`rs.extrinsics` (column-major rotation, metres) -> (4, 4) float64 transform."""
    out = np.eye(4)
    out[:3, :3] = np.asarray(extr.rotation, dtype=np.float64).reshape(3, 3).T
    out[:3, 3] = extr.translation
    return out


class RealSenseRGBDCamera(RealSenseCamera):
    """An Intel RealSense D4xx (or a `.bag` recording of one) as an RGB-D camera for LeRobot.

    Built by LeRobot from `RealSenseRGBDCameraConfig` (`--robot.cameras='{top: {type: affordtraj_realsense,
    serial_number_or_name: "2335...", fps: 30, width: 640, height: 480, calibration_path: top.json}}'`).

    LeRobot's API keeps its meaning: `read()`, `async_read()`, `read_latest()` return the colour image
    (H, W, 3) uint8 RGB; `read_depth()`, `async_read_depth()`, `read_latest_depth()` the depth (H, W, 1)
    uint16 mm, aligned to colour (so LeRobot's robots' `<cam>_depth` features work unchanged). `use_rgb` and
    `use_depth` are always True.

    Added: `read_rgbd()`, `intrinsics`, `depth_intrinsics`, `depth_scale_m`, `extrinsics`, `serial`, `name`,
    `product_line`, `firmware_version`, `calibration_record()`.
    """

    def __init__(self, config: RealSenseRGBDCameraConfig):
        if rs is None:
            raise ImportError(f"RealSenseRGBDCamera needs pyrealsense2: {INSTALL_HINT}")
        # LeRobot's RealSenseCamera.__init__ resolves a camera name on the USB bus at construction; this
        # class defers that to connect() (playback has no bus, and a robot's features need no device), so
        # it sets the attributes LeRobot's methods use itself.
        Camera.__init__(self, config)
        self.config = config
        self.playback_path: Path | None = config.playback_path
        self._frame_stepped = self.playback_path is not None and not config.playback_real_time
        self._step_lock = threading.Lock()
        self._reset_stream_state()
        self._reset_device_info()
        name = config.serial_number_or_name
        self.serial_number: str | None = name if name.isdigit() else None
        self.color_mode = config.color_mode
        self.use_rgb = True
        self.use_depth = True
        self.warmup_s = config.warmup_s
        self.exposure = config.exposure
        self.gain = config.gain
        self.white_balance = config.white_balance
        self.rotation = None
        self.rs_pipeline = None
        self.rs_profile = None
        self.thread: threading.Thread | None = None
        self.stop_event: threading.Event | None = None
        self.frame_lock = threading.Lock()
        self.latest_color_frame: np.ndarray | None = None
        self.latest_depth_frame: np.ndarray | None = None
        self.latest_timestamp: float | None = None
        self.new_frame_event = threading.Event()
        self.capture_width: int | None = None
        self.capture_height: int | None = None
        self._reset_connection_settings()

        self.calibration: CameraCalibration | None = None
        if config.calibration_path is not None:
            self.calibration = load_camera_calibration(config.calibration_path)
        else:
            logger.warning(
                f"{self}: no `calibration_path`: extrinsics are the identity, so points stay in the camera "
                "frame (colour optical frame). Give a camera-to-base calibration file for base-frame points."
            )

    def _reset_stream_state(self) -> None:
        """Forget the open streams (at disconnect); what the device reported is kept, see
        `_reset_device_info`."""
        self._align = None
        self._playback_device = None
        self._current: tuple[np.ndarray, np.ndarray] | None = None
        self._handed: set[str] = set()

    def _reset_device_info(self) -> None:
        """Forget what the last connection reported (at the start of a connection)."""
        self._info: dict[str, str | None] = {}
        self._color_intrinsics: CameraIntrinsics | None = None
        self._depth_intrinsics: CameraIntrinsics | None = None
        self._depth_sensor_intrinsics: CameraIntrinsics | None = None
        self._depth_to_color: np.ndarray | None = None
        self._depth_scale_m: float | None = None
        self._framesets_read = 0

    def __str__(self) -> str:
        if self.playback_path is not None:
            return f"{self.__class__.__name__}({self.playback_path.name})"
        return f"{self.__class__.__name__}({self.serial_number or self.config.serial_number_or_name})"

    # ------------------------------------------------------------------ connection
    @check_if_already_connected
    def connect(self, warmup: bool = True) -> None:
        """Open the camera (or the recording) and wait for the first frameset.

        A live camera goes through LeRobot's connect (warm-up of `warmup_s`, at least 1 s, retries, a USB
        reset before the last try). A recording is checked, opened, and its first frameset awaited
        (none is skipped, `warmup` is ignored).

        Raises:
            FileNotFoundError: `playback_path` does not exist.
            ValueError: The recording cannot be read or lacks a stream, or a serial number does not match.
            UnsupportedRealSenseError: The device is an L515/L535.
            ConnectionError: The device cannot be opened or delivers no frames.
            TimeoutError: A recording delivers no first frameset within `read_timeout_ms`.
        """
        if self.playback_path is None:
            if self.serial_number is None:
                self.serial_number = self._serial_from_name(self.config.serial_number_or_name)
            super().connect(warmup=warmup)
            return
        if not self.playback_path.is_file():
            raise FileNotFoundError(
                f"{self}: `playback_path` {self.playback_path} does not exist: "
                "give the path of a .bag recording."
            )
        self._open_pipeline()
        try:
            if self._frame_stepped:
                self._current = self._step(self.config.read_timeout_ms)
            elif not self.new_frame_event.wait(self.config.read_timeout_ms / 1000.0):
                raise TimeoutError(self._timeout_message(self.config.read_timeout_ms))
        except BaseException:
            self._release_after_failed_setup()
            raise
        logger.info(f"{self} playing {self.playback_path}.")

    def _serial_from_name(self, name: str) -> str:
        try:
            return self._find_serial_number_from_name(name)
        except ValueError as e:
            raise ValueError(
                f"{e}. (An L515 is not listed: no pyrealsense2 for Python 3.12 supports it.)"
            ) from e

    def _configure_rs_pipeline_config(self, rs_config: Any) -> None:
        if self.playback_path is not None:
            rs_config.enable_device_from_file(str(self.playback_path), repeat_playback=False)
        else:
            rs_config.enable_device(self.serial_number)
        fps = self.config.fps or 0
        rs_config.enable_stream(
            rs.stream.color, self.config.width or 0, self.config.height or 0, rs.format.rgb8, fps
        )
        if self.config.depth_width is not None:
            depth_size = (self.config.depth_width, self.config.depth_height)
        elif not self.config.align_depth_to_color:
            depth_size = (self.config.width or 0, self.config.height or 0)
        else:
            depth_size = (0, 0)  # any: the SDK's default depth mode for this colour mode / the recording's
        rs_config.enable_stream(rs.stream.depth, depth_size[0], depth_size[1], rs.format.z16, fps)

    def _open_pipeline(self) -> None:
        self._reset_device_info()
        pipeline = rs.pipeline()
        rs_config = rs.config()
        self._configure_rs_pipeline_config(rs_config)
        try:
            # Resolving opens the device (or the file) without streaming: a camera or stream mode we refuse
            # is refused here, before the pipeline starts (librealsense can abort the process when a
            # playback pipeline is stopped right after it started). Playback speed must be set before
            # frames start flowing.
            resolved = rs_config.resolve(pipeline)
            if self.playback_path is not None:
                resolved.get_device().as_playback().set_real_time(bool(self.config.playback_real_time))
        except RuntimeError as e:
            raise self._open_error(e) from e
        self._check_resolved(resolved)
        try:
            profile = pipeline.start(rs_config)
        except RuntimeError as e:
            raise self._open_error(e) from e
        self.rs_pipeline = pipeline
        self.rs_profile = profile
        try:
            self._configure_capture_settings()
            if self.playback_path is None:
                self._configure_sensor_options()
            if not self._frame_stepped:
                self._start_read_thread()
        except BaseException:
            self._release_after_failed_setup()
            raise

    def _open_error(self, error: RuntimeError) -> Exception:
        cfg = self.config
        color = f"{cfg.width}x{cfg.height}" if cfg.width else "any size"
        depth = f"{cfg.depth_width}x{cfg.depth_height}" if cfg.depth_width else "any size"
        wanted = f"colour {color} rgb8, depth {depth} z16, {f'{cfg.fps} fps' if cfg.fps else 'any fps'}"
        if self.playback_path is not None:
            return ValueError(
                f"{self}: cannot play {self.playback_path} with {wanted}: {error}. The file must "
                "be a complete librealsense .bag recording (written by pyrealsense2 <= 2.56 and "
                "closed properly) with a colour and a depth stream; leave fps/width/height unset "
                "to take the recording's modes."
            )
        return ConnectionError(
            f"Failed to open {self} with {wanted}: {error}. Check the serial number (`lerobot-find-cameras "
            "realsense`), that no other process uses the camera, a USB 3 port, and that the device supports "
            "the requested modes. (An L515 cannot be opened by any pyrealsense2 for Python 3.12.)"
        )

    def _check_resolved(self, profile: Any) -> None:
        """Validate the device identity and the stream modes of a resolved (not yet started) profile."""
        device = profile.get_device()
        keys = {
            "name": rs.camera_info.name,
            "serial_number": rs.camera_info.serial_number,
            "product_line": rs.camera_info.product_line,
            "firmware_version": rs.camera_info.firmware_version,
        }
        self._info = {k: (device.get_info(v) if device.supports(v) else None) for k, v in keys.items()}
        check_realsense_supported(self._info["name"], self._info["product_line"])
        serial = self._info["serial_number"]
        wanted = self.config.serial_number_or_name
        if self.playback_path is not None and wanted and wanted not in (serial, self._info["name"]):
            raise ValueError(
                f"{self}: the recording {self.playback_path} is of camera {self._info['name']} ({serial}), "
                f"not '{wanted}': fix `serial_number_or_name` or leave it empty for playback."
            )
        if self.calibration is not None and self.calibration.serial_number not in (None, serial):
            raise ValueError(
                f"{self}: calibration file {self.calibration.path} is for camera "
                f"{self.calibration.serial_number}, but this camera is {serial}: point `calibration_path` "
                "at this camera's calibration (or recalibrate)."
            )
        color, depth = self._video_streams(profile)
        if not self.config.align_depth_to_color and (depth.width(), depth.height()) != (
            color.width(),
            color.height(),
        ):
            raise ValueError(
                f"{self}: with `align_depth_to_color=False` depth ({depth.width()}x{depth.height()}) "
                f"must have the colour resolution ({color.width()}x{color.height()}): enable "
                "alignment or pick equal modes."
            )

    def _video_streams(self, profile: Any) -> tuple[Any, Any]:
        try:
            color = profile.get_stream(rs.stream.color).as_video_stream_profile()
            depth = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        except RuntimeError as e:
            raise ValueError(f"{self}: needs a colour and a depth stream: {e}.") from e
        return color, depth

    def _configure_capture_settings(self) -> None:
        """Read the stream modes, intrinsics and depth scale of the started pipeline (checked by
        `_check_resolved`)."""
        if self.rs_profile is None:
            raise RuntimeError(f"{self}: rs_profile must be initialized before use.")
        device = self.rs_profile.get_device()
        if self.playback_path is not None:
            self._playback_device = device.as_playback()
        else:
            self.serial_number = self._info["serial_number"]
        color, depth = self._video_streams(self.rs_profile)
        self.fps = int(color.fps())
        self.width, self.height = int(color.width()), int(color.height())
        self.capture_width, self.capture_height = self.width, self.height
        self._color_intrinsics = intrinsics_from_rs(color.get_intrinsics())
        self._depth_sensor_intrinsics = intrinsics_from_rs(depth.get_intrinsics())
        self._depth_to_color = extrinsics_to_matrix(depth.get_extrinsics_to(color))
        self._depth_scale_m = float(device.first_depth_sensor().get_depth_scale())
        if self.config.align_depth_to_color:
            self._align = rs.align(rs.stream.color)
            self._depth_intrinsics = self._color_intrinsics
        else:
            self._depth_intrinsics = self._depth_sensor_intrinsics

    def _cleanup_resources(self) -> None:
        try:
            super()._cleanup_resources()
        finally:
            self._reset_stream_state()

    # ------------------------------------------------------------------ frames
    def _process(self, frames: Any) -> tuple[np.ndarray, np.ndarray]:
        """One frameset -> (colour (H, W, 3) uint8, depth (H, W, 1) uint16 mm), both copies."""
        if self._align is not None:
            frames = self._align.process(frames)
        color = frames.get_color_frame()
        depth = frames.get_depth_frame()
        if not color or not depth:
            raise RuntimeError(f"{self}: frameset without {'colour' if not color else 'depth'}.")
        rgb = np.array(color.get_data(), dtype=np.uint8, copy=True)
        if rgb.shape != (self.height, self.width, 3):
            raise RuntimeError(f"{self}: colour frame {rgb.shape} is not ({self.height}, {self.width}, 3).")
        units = float(depth.get_units()) or self._depth_scale_m
        mm = depth_to_millimetres(np.asanyarray(depth.get_data()), units)
        if mm.shape != (self.height, self.width):
            raise RuntimeError(f"{self}: depth frame {mm.shape} is not ({self.height}, {self.width}).")
        return rgb, mm[..., np.newaxis]

    def _timeout_message(self, timeout_ms: float) -> str:
        msg = f"{self}: no frameset within {timeout_ms:g} ms"
        if self.playback_path is not None:
            ended = self._playback_device is not None and (
                self._playback_device.current_status() == rs.playback_status.stopped
            )
            state = "has ended" if ended else "delivered nothing more"
            return (
                f"{msg}: the recording {self.playback_path} {state} after {self._framesets_read} framesets "
                "(playback does not repeat)."
            )
        return (
            f"{msg}: the camera stopped streaming. Check the USB cable and port (USB 3), "
            "that no other process uses the camera, and that the bandwidth of the "
            "requested modes is available; then reconnect."
        )

    def _step(self, timeout_ms: float) -> tuple[np.ndarray, np.ndarray]:
        """Frame-stepped playback: the next frameset of the file."""
        ok, frames = self.rs_pipeline.try_wait_for_frames(int(timeout_ms))
        if not ok:
            raise TimeoutError(self._timeout_message(timeout_ms))
        out = self._process(frames)
        self._framesets_read += 1
        return out

    def _take(self, streams: tuple[str, ...], timeout_ms: float) -> tuple[np.ndarray, np.ndarray]:
        """Frame-stepped playback: the current frameset, or the next one if
        one of `streams` was handed out."""
        with self._step_lock:
            if self._current is None or self._handed.intersection(streams):
                self._current = self._step(timeout_ms)
                self._handed = set()
            self._handed.update(streams)
            return self._current

    def _read_loop(self) -> None:
        """Background reader (live camera, real-time playback): newest aligned frameset into the buffers.

        Unlike LeRobot's reader it never gives up: failures are logged (1st, then every 10th) and reads
        raise TimeoutError meanwhile, so a camera that comes back resumes without a reconnect.
        """
        stop_event, pipeline = self.stop_event, self.rs_pipeline
        if stop_event is None or pipeline is None:
            raise RuntimeError(f"{self}: the read loop started before the pipeline.")
        failures = 0
        while not stop_event.is_set():
            try:
                ok, frames = pipeline.try_wait_for_frames(int(self.config.read_timeout_ms))
                if not ok:
                    raise TimeoutError(self._timeout_message(self.config.read_timeout_ms))
                rgb, depth = self._process(frames)
            except Exception as e:  # noqa: BLE001  (the reader must outlive any bad frameset)
                if stop_event.is_set():
                    break
                failures += 1
                if failures == 1 or failures % 10 == 0:
                    logger.warning(f"{self} background read failed ({failures} in a row): {e}")
                stop_event.wait(0.05)  # no busy loop when the SDK fails fast (unplugged device)
                continue
            with self.frame_lock:
                if stop_event.is_set():  # a late frame must not refill buffers a disconnect cleared
                    break
                self.latest_color_frame, self.latest_depth_frame = rgb, depth
                self.latest_timestamp = time.perf_counter()
                self._framesets_read += 1
            self.new_frame_event.set()
            failures = 0

    @check_if_not_connected
    def read_rgbd(self, timeout_ms: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Colour and depth of one frameset not returned by `read_rgbd` before.

        Args:
            timeout_ms: Longest wait for it, milliseconds; None: `read_timeout_ms` of the config.
        Returns:
            rgb: (H, W, 3) uint8 RGB.
            depth: (H, W, 1) uint16 millimetres, aligned to `rgb` unless `align_depth_to_color=False`;
                0 = no depth.
        Raises:
            TimeoutError: No such frameset within the timeout (camera stalled, recording ended).
        """
        timeout_ms = self.config.read_timeout_ms if timeout_ms is None else timeout_ms
        if timeout_ms <= 0:
            raise ValueError(f"read_rgbd: timeout_ms must be positive, got {timeout_ms}.")
        if self._frame_stepped:
            return self._take((_COLOR, _DEPTH), timeout_ms)
        if self.thread is None or not self.thread.is_alive():
            raise RuntimeError(f"{self}: the read thread is not running; reconnect the camera.")
        if not self.new_frame_event.wait(timeout_ms / 1000.0):
            raise TimeoutError(self._timeout_message(timeout_ms))
        with self.frame_lock:
            rgb, depth = self.latest_color_frame, self.latest_depth_frame
            self.new_frame_event.clear()
        if rgb is None or depth is None:
            raise RuntimeError(f"{self}: disconnected while reading.")
        return rgb, depth

    @check_if_not_connected
    def read(self, color_mode: Any = None, timeout_ms: int = 0) -> np.ndarray:
        """A new colour frame (H, W, 3) uint8 RGB, waiting up to `read_timeout_ms` (LeRobot's `read`).

        `color_mode` and `timeout_ms` are accepted for LeRobot compatibility and ignored (always RGB).
        """
        if self._frame_stepped:
            return self._take((_COLOR,), self.config.read_timeout_ms)[0]
        self.new_frame_event.clear()
        return self._async_read(timeout_ms=self.config.read_timeout_ms)

    @check_if_not_connected
    def read_depth(self, timeout_ms: int = 0) -> np.ndarray:
        """A new depth frame (H, W, 1) uint16 mm, waiting up to `read_timeout_ms` (`timeout_ms` ignored)."""
        if self._frame_stepped:
            return self._take((_DEPTH,), self.config.read_timeout_ms)[1]
        self.new_frame_event.clear()
        return self._async_read(timeout_ms=self.config.read_timeout_ms, read_depth=True)

    @check_if_not_connected
    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        """LeRobot's `async_read` (colour); frame-stepped playback: the next colour frame."""
        if self._frame_stepped:
            return self._take((_COLOR,), timeout_ms)[0]
        return super().async_read(timeout_ms)

    @check_if_not_connected
    def async_read_depth(self, timeout_ms: float = 200) -> np.ndarray:
        """LeRobot's `async_read_depth` (aligned mm depth); frame-stepped playback: the next depth frame."""
        if self._frame_stepped:
            return self._take((_DEPTH,), timeout_ms)[1]
        return super().async_read_depth(timeout_ms)

    @check_if_not_connected
    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        """LeRobot's `read_latest` (colour); frame-stepped playback: see the module docstring (no age)."""
        if self._frame_stepped:
            return self._take((_COLOR,), self.config.read_timeout_ms)[0]
        return super().read_latest(max_age_ms)

    @check_if_not_connected
    def read_latest_depth(self, max_age_ms: int = 500) -> np.ndarray:
        """LeRobot's `read_latest_depth` (aligned mm depth); frame-stepped
        playback: see the module docstring."""
        if self._frame_stepped:
            return self._take((_DEPTH,), self.config.read_timeout_ms)[1]
        return super().read_latest_depth(max_age_ms)

    # ------------------------------------------------------------------ calibration
    def _connected_value(self, value: Any, what: str) -> Any:
        """`value` as reported by the device at the last connection (kept after disconnect)."""
        if value is None or not self._info:
            raise DeviceNotConnectedError(
                f"{self}: {what} is known once the camera has connected; call connect()."
            )
        return value

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Colour intrinsics: back-project `read_rgbd`'s aligned depth with these."""
        return self._connected_value(self._color_intrinsics, "intrinsics")

    @property
    def depth_intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the returned depth image (= `intrinsics` when aligned, else the depth sensor's)."""
        return self._connected_value(self._depth_intrinsics, "depth_intrinsics")

    @property
    def depth_scale_m(self) -> float:
        """The device's depth unit, metres per z16 unit (returned depth is already converted to mm)."""
        return self._connected_value(self._depth_scale_m, "depth_scale_m")

    @property
    def extrinsics(self) -> np.ndarray:
        """(4, 4) float64 camera (colour optical frame) -> robot base, from
        `calibration_path`; identity without one."""
        return np.eye(4) if self.calibration is None else self.calibration.camera_to_base.copy()

    @property
    def serial(self) -> str | None:
        """Serial number of the device (or of the recorded device); before connect, the configured one."""
        return self._info.get("serial_number") or self.serial_number

    @property
    def name(self) -> str:
        return self._connected_value(self._info.get("name"), "name")

    @property
    def product_line(self) -> str:
        """librealsense product line, e.g. "D400"."""
        return self._connected_value(self._info.get("product_line"), "product_line")

    @property
    def firmware_version(self) -> str | None:
        """Firmware version the device reports (None if it reports none)."""
        self._connected_value(self._info, "firmware_version")
        return self._info.get("firmware_version")

    @check_if_not_connected
    def calibration_record(self) -> dict[str, Any]:
        """JSON-serialisable description of this camera, to store with every recorded dataset.

        Keys: camera_type, name, serial_number, product_line, firmware_version, source ("device" or
        "playback") and playback_path, width, height, fps, intrinsics (colour), depth_intrinsics (of the
        returned depth), depth_sensor_intrinsics, depth_aligned_to_color, depth_to_color (4x4, depth sensor ->
        colour frame), depth_scale_m (device unit), depth_unit ("mm"), depth_dtype ("uint16"), camera_frame,
        extrinsics (4x4 camera -> base) and extrinsics_source (the calibration file, or None for identity).
        """
        return {
            "camera_type": CAMERA_TYPE,
            "name": self._info.get("name"),
            "serial_number": self._info.get("serial_number"),
            "product_line": self._info.get("product_line"),
            "firmware_version": self._info.get("firmware_version"),
            "source": "device" if self.playback_path is None else "playback",
            "playback_path": None if self.playback_path is None else str(self.playback_path),
            "width": int(self.width),
            "height": int(self.height),
            "fps": int(self.fps),
            "intrinsics": self.intrinsics.to_dict(),
            "depth_intrinsics": self.depth_intrinsics.to_dict(),
            "depth_sensor_intrinsics": self._depth_sensor_intrinsics.to_dict(),
            "depth_aligned_to_color": bool(self.config.align_depth_to_color),
            "depth_to_color": self._depth_to_color.tolist(),
            "depth_scale_m": float(self.depth_scale_m),
            "depth_unit": "mm",
            "depth_dtype": "uint16",
            "camera_frame": CAMERA_FRAME,
            "extrinsics": self.extrinsics.tolist(),
            "extrinsics_source": None if self.calibration is None else str(self.calibration.path),
        }
