"""Contact transfer: dense correspondence between the source (memory) crop and the target crop, then
back-projection of the matched target pixel with the target depth and intrinsics -> c^tgt in R^3.

Backends behind one `match(src_crop, src_pixel, tgt_crop, tgt_mask) -> tgt_pixel` interface:
* `SiftRansacMatcher`: weight-free (OpenCV SIFT, ratio test, RANSAC similarity transform).
* `DinoV2Matcher`: DINOv2 patch features (transformers, local weights), nearest patch by cosine.
Pixels are (u, v) = (column, row) floats.
"""

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ..constants import MATCHERS


@dataclass(frozen=True)
class CropBox:
    """Square crop of an image: pixel (u, v) in the crop <-> (u0 + u * scale, v0 + v * scale) in the image."""

    u0: float
    v0: float
    scale: float

    def to_image(self, pixel) -> np.ndarray:
        return np.array([self.u0 + pixel[0] * self.scale, self.v0 + pixel[1] * self.scale])

    def to_crop(self, pixel) -> np.ndarray:
        return np.array([(pixel[0] - self.u0) / self.scale, (pixel[1] - self.v0) / self.scale])


def crop_object(image: np.ndarray, mask: np.ndarray, size: int = 128, margin: float = 0.15):
    """Square crop around the mask's bounding box, resized to (size, size).

    Returns:
        (crop (size, size, 3) uint8, crop_mask (size, size) bool, CropBox).
    Raises:
        ValueError: empty mask.
    """
    if mask.shape != image.shape[:2]:
        raise ValueError(f"mask shape {mask.shape} differs from the image's {image.shape[:2]}.")
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        raise ValueError("empty object mask: segmentation found no pixel of the object, nothing to crop.")
    cu, cv = (cols.min() + cols.max()) / 2, (rows.min() + rows.max()) / 2
    side = max(cols.max() - cols.min(), rows.max() - rows.min()) + 1
    side = max(side * (1 + 2 * margin), 8.0)
    box = CropBox(cu - side / 2, cv - side / 2, side / size)
    affine = np.array([[1 / box.scale, 0, -box.u0 / box.scale], [0, 1 / box.scale, -box.v0 / box.scale]])
    crop = cv2.warpAffine(
        image, affine, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    crop_mask = cv2.warpAffine(mask.astype(np.uint8), affine, (size, size), flags=cv2.INTER_NEAREST) > 0
    return crop, crop_mask, box


def back_project(
    pixel,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    cam_to_world: np.ndarray | None = None,
    search_radius: int = 3,
) -> np.ndarray:
    """3-D point of an image pixel from metric depth (OpenCV camera convention).

    Args:
        pixel: (u, v) in the full image.
        depth: (H, W) depth in metres; 0 / NaN = no return.
        intrinsics: (3, 3) K.
        cam_to_world: (4, 4) camera-to-world transform; None returns camera coordinates.
        search_radius: with no depth at the pixel, take the nearest valid depth within this radius.
    Raises:
        ValueError: no valid depth near the pixel, or the pixel is outside the image.
    """
    h, w = depth.shape
    u, v = float(pixel[0]), float(pixel[1])
    iu, iv = round(u), round(v)
    if not (0 <= iu < w and 0 <= iv < h):
        raise ValueError(f"matched pixel ({u:.1f}, {v:.1f}) lies outside the {w}x{h} depth image.")
    z = depth[iv, iu]
    if not (np.isfinite(z) and z > 0):
        lo_v, hi_v, lo_u, hi_u = (
            max(iv - search_radius, 0),
            iv + search_radius + 1,
            max(iu - search_radius, 0),
            iu + search_radius + 1,
        )
        window = depth[lo_v:hi_v, lo_u:hi_u]
        valid = np.isfinite(window) & (window > 0)
        if not valid.any():
            raise ValueError(
                f"zero/invalid depth at the matched pixel ({iu}, {iv}) and within {search_radius} px of it: "
                "the depth camera has no return there (check depth alignment and range)."
            )
        vv, uu = np.nonzero(valid)
        nearest = np.argmin((vv + lo_v - iv) ** 2 + (uu + lo_u - iu) ** 2)
        z = window[vv[nearest], uu[nearest]]
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    point = np.array([(u - cx) * z / fx, (v - cy) * z / fy, z, 1.0])
    if cam_to_world is not None:
        point = cam_to_world @ point
    return point[:3]


def back_project_pixels(
    pixels: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, cam_to_world: np.ndarray | None = None
) -> np.ndarray:
    """(M, 3) points of the integer pixels (M, 2) = (u, v) that have valid depth (others are dropped)."""
    pixels = np.asarray(pixels, np.int64).reshape(-1, 2)
    z = depth[pixels[:, 1], pixels[:, 0]].astype(np.float64)
    keep = np.isfinite(z) & (z > 0)
    u, v, z = pixels[keep, 0].astype(np.float64), pixels[keep, 1].astype(np.float64), z[keep]
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    points = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z, np.ones_like(z)], 1)
    if cam_to_world is not None:
        points = points @ np.asarray(cam_to_world, np.float64).T
    return points[:, :3]


class SiftRansacMatcher:
    """Weight-free correspondence: SIFT features, Lowe ratio test, RANSAC similarity transform.

    Args:
        ratio: Lowe's ratio-test threshold.
        min_inliers: Fewer RANSAC inliers raise ValueError.
        ransac_threshold: Reprojection threshold in pixels.
    """

    name = "sift_ransac"

    def __init__(self, ratio: float = 0.75, min_inliers: int = 6, ransac_threshold: float = 3.0):
        self.ratio, self.min_inliers, self.ransac_threshold = ratio, min_inliers, ransac_threshold
        self.sift = cv2.SIFT_create()

    def match(self, src_crop, src_pixel, tgt_crop, tgt_mask=None, src_mask=None) -> np.ndarray:
        gray = lambda im: cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)
        m_src = None if src_mask is None else src_mask.astype(np.uint8)
        m_tgt = None if tgt_mask is None else tgt_mask.astype(np.uint8)
        kp1, d1 = self.sift.detectAndCompute(gray(src_crop), m_src)
        kp2, d2 = self.sift.detectAndCompute(gray(tgt_crop), m_tgt)
        if d1 is None or d2 is None or len(kp1) < 2 or len(kp2) < 2:
            raise ValueError(
                "contact transfer: too few SIFT features on the object (textureless or tiny crop)."
            )
        pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
        good = [m for m, n in (p for p in pairs if len(p) == 2) if m.distance < self.ratio * n.distance]
        if len(good) < self.min_inliers:
            raise ValueError(
                f"contact transfer: {len(good)} SIFT matches pass the ratio test (< {self.min_inliers})."
            )
        src = np.float32([kp1[m.queryIdx].pt for m in good])
        dst = np.float32([kp2[m.trainIdx].pt for m in good])
        transform, inliers = cv2.estimateAffinePartial2D(
            src, dst, method=cv2.RANSAC, ransacReprojThreshold=self.ransac_threshold
        )
        if transform is None or int(inliers.sum()) < self.min_inliers:
            raise ValueError("contact transfer: RANSAC found no consistent transform between the crops.")
        return transform @ np.array([src_pixel[0], src_pixel[1], 1.0])


class DinoV2Matcher:
    """Dense correspondence with DINOv2 patch features (transformers `Dinov2Model`, local weights).

    The source contact pixel's patch feature is compared (cosine) with every target patch (inside the
    target mask when given); the best patch's centre is the match.
    """

    name = "dinov2"
    MEAN = np.array([0.485, 0.456, 0.406])
    STD = np.array([0.229, 0.224, 0.225])

    def __init__(self, model_dir: str | Path, device: str = "cpu"):
        try:
            from transformers import Dinov2Model
        except ImportError as e:  # pragma: no cover
            raise ImportError(
                "The DINOv2 backend needs transformers: pip install 'lerobot_policy_affordtraj[perception]'"
            ) from e
        model_dir = Path(model_dir)
        if not (model_dir / "config.json").is_file():
            raise FileNotFoundError(f"No DINOv2 model in {model_dir} (config.json missing).")
        self.model = Dinov2Model.from_pretrained(model_dir, local_files_only=True).to(device).eval()
        self.patch = int(self.model.config.patch_size)
        self.side = int(self.model.config.image_size)
        self.device = device

    @torch.no_grad()
    def _features(self, crop: np.ndarray) -> torch.Tensor:
        img = (
            cv2.resize(crop, (self.side, self.side), interpolation=cv2.INTER_LINEAR).astype(np.float32)
            / 255.0
        )
        x = (
            torch.from_numpy(((img - self.MEAN) / self.STD).astype(np.float32))
            .permute(2, 0, 1)[None]
            .to(self.device)
        )
        tokens = self.model(pixel_values=x).last_hidden_state[0, 1:]  # drop [CLS]
        n = self.side // self.patch
        return torch.nn.functional.normalize(tokens[-n * n :].reshape(n, n, -1), dim=-1).cpu()

    def match(self, src_crop, src_pixel, tgt_crop, tgt_mask=None, src_mask=None) -> np.ndarray:
        fs, ft = self._features(src_crop), self._features(tgt_crop)
        n = fs.shape[0]
        s = src_crop.shape[0] / n  # crop pixels per patch
        pi = min(int(src_pixel[1] / s), n - 1), min(int(src_pixel[0] / s), n - 1)
        sims = ft @ fs[pi]
        if tgt_mask is not None:
            small = cv2.resize(tgt_mask.astype(np.uint8), (n, n), interpolation=cv2.INTER_NEAREST) > 0
            if small.any():
                sims = torch.where(torch.from_numpy(small), sims, torch.full_like(sims, -2.0))
        r, c = divmod(int(torch.argmax(sims)), n)
        t = tgt_crop.shape[0] / n
        return np.array([(c + 0.5) * t, (r + 0.5) * t])


def make_matcher(name: str, model_dir: str | Path | None = None, device: str = "cpu"):
    if name == "sift_ransac":
        return SiftRansacMatcher()
    if name == "dinov2":
        if model_dir is None:
            raise ValueError("The 'dinov2' matcher needs `model_dir`, a local DINOv2 checkpoint directory.")
        return DinoV2Matcher(model_dir, device)
    raise ValueError(f"Unknown matcher {name!r}: use one of {MATCHERS}.")
