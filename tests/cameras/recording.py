"""Synthetic RealSense recordings for tests: a ray-cast scene written to a `.bag` by the real SDK.

`write_recording` builds an `rs.software_device` that looks like a D4xx (a "Stereo Module" with a z16 depth
stream, an "RGB Camera" with an rgb8 colour stream, a `depth_units` option, registered depth-to-colour
extrinsics), records it with `rs.recorder` (pyrealsense2 2.56 writes `.bag`) and feeds it frames rendered
from a scene of planes and axis-aligned boxes. Any camera that plays the file through the librealsense
pipeline (`RealSenseRGBDCamera(playback_path=...)`, LeRobot's `RealSenseCamera`) sees those frames.

Frames: the scene is given in a "scene" frame (e.g. a robot base) and the colour camera's optical frame
(OpenCV axes: x right, y down, z forward) sits at `camera_to_scene`. The depth camera is offset by
`depth_to_color_translation` (p_color = p_depth + t), so aligning depth to colour has work to do.

Example, a 4 cm cube moving along x on a table 0.8 m below a downward-looking camera::

    table = Plane(point=(0, 0, 0), normal=(0, 0, 1), rgb=(90, 90, 90))
    def scene(i):
        return [table, Box(center=(0.02 * i, 0, 0.02), size=(0.04, 0.04, 0.04), rgb=(200, 30, 30))]
    camera_to_scene = look_at(eye=(0, 0, 0.8), target=(0, 0, 0), up=(0, 1, 0))
    rec = write_recording(tmp_path / "cube.bag", scene, num_frames=5, camera_to_scene=camera_to_scene)
    rec.expected_depth_m(2)   # ground-truth colour-camera depth of frame 2

librealsense's syncer always emits the first frame of each stream alone, and the pipeline drops such an
incomplete frameset; `write_recording` therefore writes one lead-in frameset (a copy of frame 0) first,
so that playback yields exactly frames 0 .. num_frames-1. The colour frame of scene frame i has frame
number i + 1.
"""

import gc
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_affordtraj.cameras.calibration import CameraIntrinsics


@dataclass(frozen=True)
class Plane:
    """An infinite plane through `point` with normal `normal` (scene frame, metres), solid colour."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    rgb: tuple[int, int, int] = (128, 128, 128)


@dataclass(frozen=True)
class Box:
    """A box axis-aligned with the scene frame: `center` and full edge lengths `size` (metres)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rgb: tuple[int, int, int] = (200, 40, 40)


Primitive = Plane | Box
Scene = Sequence[Primitive] | Callable[[int], Sequence[Primitive]]


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) camera-to-scene pose of an OpenCV camera at `eye` looking at `target` (y down ~ -`up`)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: `up` is parallel to the viewing direction; pick another `up`.")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def intrinsics_from_fov(width: int, height: int, hfov_deg: float, model: str = "none") -> CameraIntrinsics:
    """Square-pixel intrinsics with the principal point at the image centre."""
    f = (width / 2) / np.tan(np.deg2rad(hfov_deg) / 2)
    return CameraIntrinsics(width, height, float(f), float(f), (width - 1) / 2, (height - 1) / 2, model)


def render(primitives: Sequence[Primitive], intrinsics: CameraIntrinsics, camera_to_scene: np.ndarray):
    """Ray-cast the scene from a pinhole camera (no distortion), one ray per pixel centre.

    Returns:
        depth_m: (H, W) float64 depth along the camera z axis, metres; 0 where no primitive is hit.
        rgb: (H, W, 3) uint8 colour of the nearest primitive; 0 where none is hit.
    """
    h, w = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays_cam = np.stack(
        [(u - intrinsics.ppx) / intrinsics.fx, (v - intrinsics.ppy) / intrinsics.fy, np.ones_like(u)], axis=-1
    )  # z = 1: the ray parameter is the camera depth
    rot, origin = camera_to_scene[:3, :3], camera_to_scene[:3, 3]
    d = rays_cam @ rot.T
    best = np.full((h, w), np.inf)
    rgb = np.zeros((h, w, 3), np.uint8)
    for prim in primitives:
        if isinstance(prim, Plane):
            n = np.asarray(prim.normal, dtype=np.float64)
            denom = d @ n
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(np.abs(denom) > 1e-12, ((np.asarray(prim.point) - origin) @ n) / denom, np.inf)
        elif isinstance(prim, Box):
            lo = np.asarray(prim.center) - np.asarray(prim.size) / 2
            hi = np.asarray(prim.center) + np.asarray(prim.size) / 2
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / d
                t1, t2 = (lo - origin) * inv, (hi - origin) * inv
            t1 = np.nan_to_num(t1, nan=-np.inf)
            t2 = np.nan_to_num(t2, nan=np.inf)
            t_near = np.minimum(t1, t2).max(-1)
            t_far = np.maximum(t1, t2).min(-1)
            t = np.where((t_far >= t_near) & (t_near > 0), t_near, np.inf)
        else:
            raise TypeError(f"unknown scene primitive {prim!r}: use Plane or Box.")
        t = np.where(t > 0, t, np.inf)
        closer = t < best
        best[closer] = t[closer]
        rgb[closer] = prim.rgb
    depth = np.where(np.isfinite(best), best, 0.0)
    return depth, rgb


def encode_depth(depth_m: np.ndarray, depth_scale: float) -> np.ndarray:
    """Metres -> z16 units (uint16); 0 stays 0 and values beyond the z16 range become 0 (no depth)."""
    units = np.rint(depth_m / depth_scale)
    units[(units > np.iinfo(np.uint16).max) | (units < 0)] = 0
    return units.astype(np.uint16)


@dataclass
class Recording:
    """What `write_recording` wrote: the file and everything needed to predict what plays back."""

    path: Path
    scene: Scene
    num_frames: int
    fps: int
    color_intrinsics: CameraIntrinsics
    depth_intrinsics: CameraIntrinsics
    depth_scale: float
    depth_to_color: np.ndarray
    camera_to_scene: np.ndarray
    serial_number: str
    name: str
    product_line: str
    firmware_version: str

    def primitives(self, index: int) -> Sequence[Primitive]:
        return self.scene(index) if callable(self.scene) else self.scene

    def expected_depth_m(self, index: int) -> np.ndarray:
        """(H, W) ground-truth depth of frame `index` seen from the colour camera (what aligned depth
        should approximate), metres."""
        return render(self.primitives(index), self.color_intrinsics, self.camera_to_scene)[0]

    def expected_color(self, index: int) -> np.ndarray:
        """(H, W, 3) uint8 colour image of frame `index`, exactly as recorded."""
        return render(self.primitives(index), self.color_intrinsics, self.camera_to_scene)[1]


def _rs_intrinsics(rs, intr: CameraIntrinsics):
    out = rs.intrinsics()
    out.width, out.height = intr.width, intr.height
    out.fx, out.fy, out.ppx, out.ppy = intr.fx, intr.fy, intr.ppx, intr.ppy
    out.model = getattr(rs.distortion, intr.model)
    out.coeffs = list(intr.coeffs)
    return out


def write_recording(
    path: str | Path,
    scene: Scene,
    *,
    num_frames: int = 3,
    fps: int = 30,
    color_intrinsics: CameraIntrinsics | None = None,
    depth_intrinsics: CameraIntrinsics | None = None,
    depth_scale: float = 0.001,
    depth_to_color_translation: tuple[float, float, float] = (0.015, 0.0, 0.0),
    camera_to_scene: np.ndarray | None = None,
    serial_number: str = "123456789012",
    name: str = "Intel RealSense D455",
    product_line: str = "D400",
    firmware_version: str = "5.16.0.1",
    paced: bool = False,
) -> Recording:
    """Write a `.bag` recording of `scene` as seen by a synthetic D4xx.

    Args:
        path: Output `.bag` path; must not exist yet.
        scene: Primitives (static scene) or a function frame index -> primitives (moving objects).
        num_frames: Framesets that play back (a lead-in frameset is written before them, see module doc).
        fps: Stream rate of both streams.
        color_intrinsics: Colour stream intrinsics; default 64x48, 70 deg horizontal field of view.
        depth_intrinsics: Depth stream intrinsics; default 48x36, 80 deg (a different resolution and focal
            length, so alignment resamples).
        depth_scale: Metres per z16 unit (D4xx: 0.001, D405: 0.0001), stored as the `depth_units` option
            and on every depth frame.
        depth_to_color_translation: Depth-to-colour extrinsics translation, metres (rotation identity).
        camera_to_scene: (4, 4) pose of the colour camera in the scene frame; default identity.
        serial_number, name, product_line, firmware_version: The device's `camera_info`.
        paced: Inject frames at `fps` in real time. Needed for real-time playback, whose pacing follows the
            times frames were recorded at; frame-stepped playback does not care.
    """
    import pyrealsense2 as rs

    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} exists: write_recording never overwrites a recording.")
    color_intrinsics = color_intrinsics or intrinsics_from_fov(64, 48, 70.0)
    depth_intrinsics = depth_intrinsics or intrinsics_from_fov(48, 36, 80.0)
    camera_to_scene = np.eye(4) if camera_to_scene is None else np.asarray(camera_to_scene, dtype=np.float64)
    depth_to_color = np.eye(4)
    depth_to_color[:3, 3] = depth_to_color_translation
    depth_to_scene = camera_to_scene @ depth_to_color

    device = rs.software_device()
    for key, value in (
        (rs.camera_info.name, name),
        (rs.camera_info.serial_number, serial_number),
        (rs.camera_info.product_line, product_line),
        (rs.camera_info.firmware_version, firmware_version),
    ):
        device.register_info(key, value)
    depth_sensor = device.add_sensor("Stereo Module")
    color_sensor = device.add_sensor("RGB Camera")

    def stream(kind, fmt, bpp, uid, intr):
        vs = rs.video_stream()
        vs.type, vs.fmt, vs.bpp, vs.index, vs.uid = kind, fmt, bpp, 0, uid
        vs.width, vs.height, vs.fps = intr.width, intr.height, fps
        vs.intrinsics = _rs_intrinsics(rs, intr)
        return vs

    depth_profile = depth_sensor.add_video_stream(
        stream(rs.stream.depth, rs.format.z16, 2, 0, depth_intrinsics), True
    )
    color_profile = color_sensor.add_video_stream(
        stream(rs.stream.color, rs.format.rgb8, 3, 1, color_intrinsics), True
    )
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_scale)
    extrinsics = rs.extrinsics()
    extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]  # the default is all zeros
    extrinsics.translation = [float(v) for v in depth_to_color_translation]
    depth_profile.register_extrinsics_to(color_profile, extrinsics)

    recorder = rs.recorder(str(path), device)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(lambda frame: None)
    color_sensor.start(lambda frame: None)

    def inject(sensor, profile, pixels, bpp, frame_number, timestamp_ms, depth_units=None):
        frame = rs.software_video_frame()
        frame.pixels = np.ascontiguousarray(pixels)
        frame.bpp = bpp
        frame.stride = pixels.shape[1] * bpp
        frame.timestamp = timestamp_ms
        frame.domain = rs.timestamp_domain.hardware_clock
        frame.frame_number = frame_number
        frame.profile = profile.as_video_stream_profile()
        if depth_units is not None:
            frame.depth_units = depth_units
        sensor.on_video_frame(frame)

    scene_fn = scene if callable(scene) else (lambda _i: scene)
    start = time.perf_counter()
    try:
        for k in range(num_frames + 1):  # k = 0 is the lead-in frameset (scene frame 0)
            index = max(k - 1, 0)
            if paced:
                delay = start + k / fps - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            primitives = scene_fn(index)
            depth_m = render(primitives, depth_intrinsics, depth_to_scene)[0]
            rgb = render(primitives, color_intrinsics, camera_to_scene)[1]
            timestamp_ms = k * 1000.0 / fps
            inject(
                depth_sensor,
                depth_profile,
                encode_depth(depth_m, depth_scale),
                2,
                k,
                timestamp_ms,
                depth_scale,
            )
            inject(color_sensor, color_profile, rgb, 3, k, timestamp_ms)
    finally:
        depth_sensor.stop()
        color_sensor.stop()
        depth_sensor.close()
        color_sensor.close()
        del recorder, depth_sensor, color_sensor, depth_profile, color_profile, device
        gc.collect()  # the recorder finalises the .bag when it is destroyed

    return Recording(
        path=path,
        scene=scene,
        num_frames=num_frames,
        fps=fps,
        color_intrinsics=color_intrinsics,
        depth_intrinsics=depth_intrinsics,
        depth_scale=depth_scale,
        depth_to_color=depth_to_color,
        camera_to_scene=camera_to_scene,
        serial_number=serial_number,
        name=name,
        product_line=product_line,
        firmware_version=firmware_version,
    )
