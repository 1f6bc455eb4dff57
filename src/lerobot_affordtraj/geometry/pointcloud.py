"""Point-cloud preparation: the one function dataset conversion and inference both call.

raw points -> drop invalid (non-finite, masked out) -> crop to a workspace box -> keep segmentation
ids (optional) -> farthest point sampling to exactly N points (no zero padding).
"""

import logging
from collections.abc import Sequence

import numpy as np
import torch

from ..progress import sparse_warning_level  # a leaf module (logging only)

logger = logging.getLogger(__name__)
#: Clouds of this process that had fewer valid points than asked for (each warned about sparsely).
_RESAMPLED_CLOUDS = 0


class EmptyCloudError(ValueError):
    """No point of a frame survives the filters (validity, workspace crop, segmentation): there is no
    cloud."""


def farthest_point_sample(xyz: np.ndarray, n: int, start_index: int = 0) -> np.ndarray:
    """Indices (n,) of a farthest point sample of `xyz` (M, 3), M >= n, starting at `start_index`.

    Uses the `fpsample` library (Rust, exact FPS) when installed, else `farthest_point_sample_torch`.
    Both are deterministic for a given start index.
    """
    if xyz.shape[0] < n:
        raise ValueError(f"farthest_point_sample needs at least n={n} points, got {xyz.shape[0]}.")
    try:
        import fpsample
    except ImportError:  # pragma: no cover - exercised by the torch test directly
        return farthest_point_sample_torch(
            torch.from_numpy(np.ascontiguousarray(xyz)), n, start_index
        ).numpy()
    pts = np.ascontiguousarray(xyz, dtype=np.float32)
    return np.asarray(fpsample.fps_sampling(pts, n, start_idx=start_index), dtype=np.int64)


def farthest_point_sample_torch(xyz: torch.Tensor, n: int, start_index: int = 0) -> torch.Tensor:
    """Exact farthest point sampling in torch, vectorised over points: (M, 3) -> (n,) int64 indices."""
    m = xyz.shape[0]
    if m < n:
        raise ValueError(f"farthest_point_sample_torch needs at least n={n} points, got {m}.")
    xyz = xyz.to(torch.float32)
    indices = torch.empty(n, dtype=torch.long)
    min_dist = torch.full((m,), float("inf"))
    current = start_index
    for i in range(n):
        indices[i] = current
        min_dist = torch.minimum(min_dist, ((xyz - xyz[current]) ** 2).sum(-1))
        current = int(torch.argmax(min_dist))
    return indices


def prepare_point_cloud(
    xyz: np.ndarray,
    rgb: np.ndarray | None,
    num_points: int,
    *,
    workspace_min: Sequence[float] | None = None,
    workspace_max: Sequence[float] | None = None,
    valid_mask: np.ndarray | None = None,
    segmentation: np.ndarray | None = None,
    keep_segmentation_ids: Sequence[int] | None = None,
    segment_quota: dict[int, int] | None = None,
    seed: int = 0,
) -> np.ndarray:
    """Turn a raw cloud into the policy's fixed-size (num_points, 6) [x y z r g b] float32 cloud
    (6 = `constants.POINT_DIM`).

    Args:
        xyz: (M, 3) points (any leading shape is flattened), in the frame the policy works in.
        rgb: (M, 3) colours, uint8 in [0, 255] or float in [0, 1]; None gives zeros.
        num_points: N, the number of output points.
        workspace_min, workspace_max: (3,) corners of an axis-aligned crop box (inclusive).
        valid_mask: (M,) bool, False for points to drop (e.g. ManiSkill's w == 0, zero depth).
        segmentation: (M,) integer ids per point.
        keep_segmentation_ids: keep only points whose id is in this list (needs `segmentation`).
        segment_quota: {id: k}: up to k points of segment `id` are sampled (FPS) from that segment alone
            before the rest of the cloud fills the remaining points. Farthest point sampling spreads
            points by space, so a small object next to large surfaces would otherwise get very few;
            the quota keeps it resolved (e.g. the manipulated cube in ManiSkill). Needs `segmentation`.
        seed: Seed of the resampling used when fewer than N valid points remain.
    Returns:
        (N, 6) float32. With M' >= N valid points: a farthest point sample (deterministic). With
        0 < M' < N: all of them plus points drawn again with replacement (a warning is logged).
    Raises:
        ValueError: on wrong shapes, or when no valid point remains (naming which filter removed them).
    """
    if int(num_points) < 1:
        raise ValueError(f"prepare_point_cloud: num_points={num_points} must be >= 1.")
    xyz = np.asarray(xyz, dtype=np.float32)
    if xyz.shape[-1] != 3:
        raise ValueError("prepare_point_cloud: `xyz` must have a last dimension of 3.")
    xyz = xyz.reshape(-1, 3)
    m = xyz.shape[0]
    if rgb is None:
        colours = np.zeros((m, 3), dtype=np.float32)
    else:
        rgb = np.asarray(rgb)
        if rgb.reshape(-1, 3).shape[0] != m:
            raise ValueError(
                f"prepare_point_cloud: `rgb` has {rgb.reshape(-1, 3).shape[0]} rows, `xyz` has {m}."
            )
        colours = rgb.reshape(-1, 3).astype(np.float32)
        if np.issubdtype(rgb.dtype, np.integer):
            colours /= 255.0
        elif colours.size and (np.nanmin(colours) < 0.0 or np.nanmax(colours) > 1.0):
            raise ValueError(
                f"prepare_point_cloud: float `rgb` must lie in [0, 1], got [{np.nanmin(colours):.3g}, "
                f"{np.nanmax(colours):.3g}]: pass 0..255 colours as uint8 (or divide them by 255)."
            )
    keep = np.isfinite(xyz).all(axis=1) & np.isfinite(colours).all(axis=1)
    stages = [("non-finite values", int(keep.sum()))]
    if valid_mask is not None:
        valid_mask = np.asarray(valid_mask, dtype=bool).reshape(-1)
        if valid_mask.shape[0] != m:
            raise ValueError(
                f"prepare_point_cloud: `valid_mask` has {valid_mask.shape[0]} entries, `xyz` has {m}."
            )
        keep &= valid_mask
        stages.append(("valid_mask", int(keep.sum())))
    if (workspace_min is None) != (workspace_max is None):
        raise ValueError("prepare_point_cloud: give both `workspace_min` and `workspace_max`, or neither.")
    if workspace_min is not None:
        lo = np.asarray(workspace_min, dtype=np.float32)
        hi = np.asarray(workspace_max, dtype=np.float32)
        if lo.shape != (3,) or hi.shape != (3,) or np.any(lo > hi):
            raise ValueError(f"prepare_point_cloud: bad workspace box min={lo.tolist()} max={hi.tolist()}.")
        with np.errstate(invalid="ignore"):
            keep &= np.all((xyz >= lo) & (xyz <= hi), axis=1)
        stages.append(("workspace crop", int(keep.sum())))
    if keep_segmentation_ids is not None:
        if segmentation is None:
            raise ValueError("prepare_point_cloud: `keep_segmentation_ids` needs `segmentation`.")
        seg = np.asarray(segmentation).reshape(-1)
        if seg.shape[0] != m:
            raise ValueError(
                f"prepare_point_cloud: `segmentation` has {seg.shape[0]} entries, `xyz` has {m}."
            )
        keep &= np.isin(seg, np.asarray(list(keep_segmentation_ids)))
        stages.append(("segmentation ids", int(keep.sum())))

    idx = np.flatnonzero(keep)
    if idx.size == 0:
        trail = ", ".join(f"after {name}: {count}" for name, count in stages)
        raise EmptyCloudError(
            f"prepare_point_cloud: no valid point left out of {m} ({trail}). Check the camera/depth input, "
            "the workspace box and the segmentation ids."
        )
    points = np.concatenate([xyz[idx], colours[idx]], axis=1)
    if segment_quota and idx.size >= num_points:
        if segmentation is None:
            raise ValueError("prepare_point_cloud: `segment_quota` needs `segmentation`.")
        seg_kept = np.asarray(segmentation).reshape(-1)[idx]
        reserved = []
        for seg_id, quota in segment_quota.items():
            members = np.flatnonzero(seg_kept == seg_id)
            take = min(int(quota), members.size)
            if take > 0:
                reserved.append(members[farthest_point_sample(points[members, :3], take)])
        reserved = np.concatenate(reserved) if reserved else np.zeros(0, np.int64)
        if reserved.size > num_points:
            raise ValueError(
                f"prepare_point_cloud: segment quotas ({reserved.size}) exceed num_points={num_points}."
            )
        rest = np.setdiff1d(np.arange(idx.size), reserved)
        fill = (
            rest[farthest_point_sample(points[rest, :3], num_points - reserved.size)]
            if num_points > reserved.size
            else rest[:0]
        )
        chosen = np.concatenate([reserved, fill])
    elif idx.size >= num_points:
        chosen = farthest_point_sample(points[:, :3], num_points)
    else:
        global _RESAMPLED_CLOUDS
        _RESAMPLED_CLOUDS += 1
        logger.log(
            sparse_warning_level(_RESAMPLED_CLOUDS),
            "prepare_point_cloud: only %d valid points for num_points=%d; resampling with replacement "
            "(%d such clouds in this process, warned at the 1st, 10th, 100th ...).",
            idx.size,
            num_points,
            _RESAMPLED_CLOUDS,
        )
        rng = np.random.default_rng(seed)
        extra = rng.integers(0, idx.size, size=num_points - idx.size)
        chosen = np.concatenate([np.arange(idx.size), extra])
    return points[chosen].astype(np.float32)


def depth_to_points(depth: np.ndarray, intrinsics: np.ndarray, cam_to_world: np.ndarray | None = None):
    """Back-project every pixel of a metric depth image (OpenCV camera axes).

    Args:
        depth: (H, W) or (H, W, 1) depth in metres; 0 / non-finite = no return.
        intrinsics: (3, 3) K.
        cam_to_world: (4, 4) camera-to-frame transform; None keeps camera coordinates.
    Returns:
        (xyz (H*W, 3) float32, valid (H*W,) bool). Pixel (u, v) is row v * W + u.
    """
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise ValueError(f"depth_to_points: `depth` must be (H, W) or (H, W, 1), got {depth.shape}.")
    k = np.asarray(intrinsics, dtype=np.float64)
    if k.shape != (3, 3):
        raise ValueError(f"depth_to_points: `intrinsics` must be (3, 3), got {k.shape}.")
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    z = depth
    valid = (np.isfinite(z) & (z > 0)).reshape(-1)
    z = np.where(np.isfinite(z), z, 0)
    xyz = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z], axis=-1).reshape(-1, 3)
    if cam_to_world is not None:
        t = np.asarray(cam_to_world, dtype=np.float64)
        if t.shape != (4, 4):
            raise ValueError(f"depth_to_points: `cam_to_world` must be (4, 4), got {t.shape}.")
        xyz = xyz @ t[:3, :3].T + t[:3, 3]
    return xyz.astype(np.float32), valid
