"""Pictures of what conditions the policy: the point cloud, the anchor contact c and the trajectory tau.

Drawn with OpenCV (already a dependency) as two orthographic panels, top (x-y) and side (x-z), in
metres; `write_video` turns a list of such frames into an MP4 with PyAV (a LeRobot dependency).
"""

from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

PANEL = 360
MARGIN = 24


def _panel(
    points_2d: np.ndarray,
    colours: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    title: str,
    overlays: list[tuple[np.ndarray, tuple[int, int, int], str]],
) -> np.ndarray:
    img = np.full((PANEL, PANEL, 3), 255, np.uint8)
    scale = (PANEL - 2 * MARGIN) / max(float((hi - lo).max()), 1e-6)

    def px(p):
        return (int(MARGIN + (p[0] - lo[0]) * scale), int(PANEL - MARGIN - (p[1] - lo[1]) * scale))

    for p, c in zip(points_2d, colours, strict=True):
        cv2.circle(img, px(p), 2, tuple(int(v) for v in c[::-1]), -1)
    for pts, colour, kind in overlays:
        if kind == "dot":
            cv2.circle(img, px(pts[0]), 7, colour, -1)
            cv2.circle(img, px(pts[0]), 7, (0, 0, 0), 1)
        else:
            for a, b in pairwise(pts):
                cv2.line(img, px(a), px(b), colour, 2)
            for p in pts:
                cv2.circle(img, px(p), 4, colour, -1)
    cv2.putText(img, title, (8, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def draw_affordance(
    cloud: np.ndarray,
    contact: np.ndarray | None = None,
    trajectory: np.ndarray | None = None,
    reference_trajectory: np.ndarray | None = None,
    title: str = "",
) -> np.ndarray:
    """(H, W, 3) uint8 RGB picture of a cloud (N, 6 or 3) with c (3,) and tau (H, 3) (+ a reference tau).

    Colours: cloud in its own rgb (grey without), c red, tau blue, the reference tau (e.g. ground
    truth) green.
    """
    cloud = np.asarray(cloud, np.float32)
    xyz = cloud[:, :3]
    rgb = (
        (np.clip(cloud[:, 3:6], 0, 1) * 255).astype(np.uint8)
        if cloud.shape[1] >= 6
        else np.full((len(cloud), 3), 128)
    )
    extra = [a.reshape(-1, 3) for a in (contact, trajectory, reference_trajectory) if a is not None]
    everything = np.concatenate([xyz, *extra]) if extra else xyz
    lo, hi = everything.min(0) - 0.01, everything.max(0) + 0.01
    panels = []
    for axes, name in (((0, 1), "top (x-y)"), ((0, 2), "side (x-z)")):
        overlays = []
        if reference_trajectory is not None:
            overlays.append((np.asarray(reference_trajectory)[:, axes], (40, 170, 40), "line"))
        if trajectory is not None:
            overlays.append((np.asarray(trajectory)[:, axes], (200, 80, 20), "line"))
        if contact is not None:
            overlays.append((np.asarray(contact).reshape(1, 3)[:, axes], (30, 30, 220), "dot"))
        panels.append(_panel(xyz[:, axes], rgb, lo[list(axes)], hi[list(axes)], f"{title} {name}", overlays))
    bgr = np.concatenate(panels, axis=1)
    legend = "c: red   tau (policy): blue   tau (reference): green"
    cv2.putText(bgr, legend, (8, PANEL - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_png(image: np.ndarray, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Write RGB uint8 frames (all the same size) to an H.264 (or MPEG-4) MP4 with PyAV."""
    import av

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames[0].shape[:2]
    with av.open(str(path), mode="w") as container:
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = w - w % 2, h - h % 2, "yuv420p"
        for frame in frames:
            video_frame = av.VideoFrame.from_ndarray(
                np.ascontiguousarray(frame[: h - h % 2, : w - w % 2]), format="rgb24"
            )
            container.mux(stream.encode(video_frame))
        container.mux(stream.encode())
    return path
