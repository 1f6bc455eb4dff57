"""Config of the `affordtraj_realsense` camera type (RealSense RGB-D, depth aligned to colour, in mm).

Light on purpose (no pyrealsense2 import): LeRobot imports configs when it parses the command line.
"""

from dataclasses import dataclass
from pathlib import Path

from lerobot.cameras.configs import CameraConfig, ColorMode, Cv2Rotation

CAMERA_TYPE = "affordtraj_realsense"

#: librealsense product line of the L515 / L535 (support removed from pyrealsense2 in 2.55.1).
L500_PRODUCT_LINE = "L500"
#: Last pyrealsense2 release that drives an L515 (wheels for Python <= 3.11 only).
L515_LAST_PYREALSENSE2 = "2.54.2"
#: Recording formats pyrealsense2 2.56 can play (2.57+ writes `.db3`, which 2.56 cannot read).
PLAYBACK_SUFFIXES = (".bag",)


class UnsupportedRealSenseError(RuntimeError):
    """The camera model cannot be driven by the pyrealsense2 installed with Python 3.12."""


def check_realsense_supported(name: str | None, product_line: str | None = None) -> None:
    """Reject cameras the installed pyrealsense2 (a Python 3.12 wheel, >= 2.55) cannot drive.

    Pure function (no device needed): `name` is a device name such as "Intel RealSense L515" (or a
    serial-number-or-name string from a config), `product_line` librealsense's `camera_info.product_line`
    ("D400", "L500", ...). Either may be None or empty.

    Raises:
        UnsupportedRealSenseError: for the L500 line (L515, L535), with the supported options.
    """
    line = (product_line or "").strip().upper()
    model = (name or "").upper()
    if line == L500_PRODUCT_LINE or "L515" in model or "L535" in model:
        shown = name or f"a {product_line} camera"
        raise UnsupportedRealSenseError(
            f"{shown} (product line {L500_PRODUCT_LINE}) is not supported: librealsense dropped the L500 "
            f"series in 2.55.1 and no pyrealsense2 wheel for Python 3.12 drives it (the last one that does, "
            f"{L515_LAST_PYREALSENSE2}, is built for Python <= 3.11 only). Options: (1) use a D4xx camera "
            f"(D405, D415, D435, D455) with this camera type; (2) run a separate Python 3.11 capture process "
            f"with pyrealsense2=={L515_LAST_PYREALSENSE2} that streams colour, depth and intrinsics to this "
            f"process; (3) build librealsense v{L515_LAST_PYREALSENSE2} and its Python bindings from source "
            "for Python 3.12."
        )


@CameraConfig.register_subclass(CAMERA_TYPE)
@dataclass
class RealSenseRGBDCameraConfig(CameraConfig):
    """An Intel RealSense D4xx RGB-D camera, or a `.bag` recording of one played instead.

    Colour and depth always come from the same frameset; depth is aligned to the colour image (by
    default) and returned as uint16 millimetres, (H, W, 1), 0 = no depth (LeRobot's `depth_unit` "mm").
    The intrinsics, depth scale and camera-to-base extrinsics are exposed by the camera and stored with
    recordings (`RealSenseRGBDCamera.calibration_record()`).

    Args:
        fps: Colour and depth frame rate. With `width` and `height`: all three or none (None lets the SDK
            choose, or takes the recording's).
        width: Colour image width, pixels (also the width of the aligned depth image).
        height: Colour image height, pixels.
        serial_number_or_name: Serial number (digits) or unique device name of the camera, e.g.
            "233522074606" or "Intel RealSense D455". Required unless `playback_path` is set; with a
            playback file, a non-empty value must match the recording's serial number or name.
        playback_path: A `.bag` recording (pyrealsense2 2.56 reads `.bag`, not the `.db3` files of 2.57+)
            played through the librealsense pipeline instead of a device, once (no repeat). By default
            playback is frame-stepped (`playback_real_time=False`): no real-time throttling, no frame is
            dropped, every frameset is handed out once per stream, in order, and a read after the last one
            raises TimeoutError. `warmup_s` does not apply to playback (no frame is skipped).
        playback_real_time: Play the recording at its recorded pace, through the same background reader as
            a live camera (frames the caller does not read in time are dropped, as with a device).
        calibration_path: JSON file with the camera-to-robot-base extrinsics of this camera (format in
            `lerobot_affordtraj.cameras.calibration`). None: the extrinsics are the identity (points stay in
            the camera frame) and a warning is logged.
        align_depth_to_color: Align depth to the colour image with `rs.align` (depth pixel (v, u) then
            matches colour pixel (v, u) and back-projects with the colour intrinsics). False returns depth
            as the depth sensor sees it; the depth resolution must then equal the colour resolution.
        depth_width: Depth stream width, pixels; with `depth_height`, both or none. None: the SDK's choice
            (or the recording's) when aligned, the colour resolution otherwise.
        depth_height: Depth stream height, pixels.
        warmup_s: Seconds of frames read and discarded by `connect()` on a live camera (auto-exposure
            settles); LeRobot's RealSense reader reads at least 1 s.
        read_timeout_ms: How long a read waits for a frameset before raising TimeoutError, milliseconds
            (also the background reader's wait on the device).
        exposure: Manual colour exposure (disables auto-exposure); None leaves it unchanged.
        gain: Manual colour gain (disables auto-exposure); None leaves it unchanged.
        white_balance: Manual colour white balance (disables auto white balance); None leaves it unchanged.
    """

    serial_number_or_name: str = ""
    playback_path: Path | None = None
    playback_real_time: bool = False
    calibration_path: Path | None = None
    align_depth_to_color: bool = True
    depth_width: int | None = None
    depth_height: int | None = None
    warmup_s: float = 1.0
    read_timeout_ms: int = 1000
    exposure: int | None = None
    gain: int | None = None
    white_balance: int | None = None

    # LeRobot's robots and RealSense reader read these; this camera type always delivers RGB + depth.
    @property
    def use_rgb(self) -> bool:
        return True

    @property
    def use_depth(self) -> bool:
        return True

    @property
    def color_mode(self) -> ColorMode:
        return ColorMode.RGB

    @property
    def rotation(self) -> Cv2Rotation:
        return Cv2Rotation.NO_ROTATION

    def __post_init__(self) -> None:
        self.serial_number_or_name = str(self.serial_number_or_name or "").strip()
        if self.playback_path is not None:
            self.playback_path = Path(self.playback_path)
            if self.playback_path.suffix.lower() not in PLAYBACK_SUFFIXES:
                raise ValueError(
                    f"`playback_path` must be a librealsense recording ending in {PLAYBACK_SUFFIXES}, got "
                    f"'{self.playback_path}' (pyrealsense2 2.56 cannot read the .db3 files of 2.57+: record "
                    "with pyrealsense2 <= 2.56)."
                )
        elif not self.serial_number_or_name:
            raise ValueError(
                "Set `serial_number_or_name` (the camera's serial number or unique "
                "name; `lerobot-find-cameras realsense` lists them) or `playback_path` "
                "(a .bag recording to play instead)."
            )
        if self.calibration_path is not None:
            self.calibration_path = Path(self.calibration_path)
        check_realsense_supported(self.serial_number_or_name)

        values = (self.fps, self.width, self.height)
        if any(v is not None for v in values) and any(v is None for v in values):
            raise ValueError(
                f"`fps`, `width` and `height` must be set together or not at all, got fps={self.fps}, "
                f"width={self.width}, height={self.height}."
            )
        for name in ("fps", "width", "height", "depth_width", "depth_height"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ValueError(f"`{name}` must be a positive integer, got {value}.")
        if (self.depth_width is None) != (self.depth_height is None):
            raise ValueError(
                "`depth_width` and `depth_height` must be set together, got "
                f"{self.depth_width}x{self.depth_height}."
            )
        if (
            not self.align_depth_to_color
            and self.depth_width is not None
            and ((self.depth_width, self.depth_height) != (self.width, self.height))
        ):
            raise ValueError(
                "With `align_depth_to_color=False` depth must have the colour resolution "
                f"{self.width}x{self.height}, got depth {self.depth_width}x{self.depth_height}: "
                "align, or drop depth_width/height."
            )
        if self.warmup_s < 0:
            raise ValueError(f"`warmup_s` must be >= 0 seconds, got {self.warmup_s}.")
        if self.read_timeout_ms <= 0:
            raise ValueError(
                f"`read_timeout_ms` must be a positive number of milliseconds, got {self.read_timeout_ms}."
            )
