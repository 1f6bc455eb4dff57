"""The static anchor contact point c of an episode, from one RGB-D view: retrieval + transfer.

`estimate_anchor` runs once per episode (the preprocessor's `affordtraj_anchor` step calls it at each
episode start): crop the target object, embed the crop, retrieve the nearest memory entry of the task
(cosine, `AffordanceMemory.retrieve`), transfer its contact pixel to the target crop by dense
correspondence, back-project the matched pixel with the target depth -> c^tgt (world), and return it
in the object frame, c~ = (T^obj_W)^{-1} c^tgt, so the step can carry it with the tracked pose.

`memory_entry_from_view` is the inverse used to build the memory from a demonstration frame.

Modes:
* "perception" (default wherever RGB-D exists): as above.
* "privileged" (simulation): retrieval as above, then c~ is the retrieved demo's own object-frame
  contact (ground-truth object poses make the object frames agree; no correspondence, no depth).
  Without a camera image it takes the task's medoid entry (the most typical demonstrated contact).

Fallback: when correspondence or depth fails (too few features, no depth at the matched pixel, a contact
that does not lie on the object's back-projected points) and `transfer_fallback="memory_contact"`, the
retrieved entry's object-frame contact is used and `Anchor.fallback_reason` says why (the preprocessor
step logs it); when the object shows no pixel at all (occluded at the episode start), there is nothing to
retrieve with and the task's medoid entry is used. With "error" the failure is raised.
"""

from dataclasses import dataclass

import numpy as np
import torch

from ..constants import CameraKeys
from ..geometry.camera import RGBDView, stored_depth_to_metres
from ..geometry.se3 import pose_apply, pose_inverse
from .memory import AffordanceMemory

#: Plausible median depth of a tabletop RGB-D view, metres: outside it the depth is in another unit (a
#: millimetre image under the metres key reads as hundreds of "metres"; metres under the millimetre key as
#: fractions of a millimetre).
PLAUSIBLE_DEPTH_M = (0.02, 20.0)
#: A transferred contact farther than this from every back-projected point of the target object's mask is
#: not on the object (a match off the object, depth from the background): the transfer is not used.
MAX_CONTACT_TO_OBJECT_M = 0.02

ANCHOR_MODES = ("perception", "privileged")
TRANSFER_FALLBACKS = ("memory_contact", "error")


@dataclass
class Anchor:
    """An episode's anchor: c~ in the object frame and how it was obtained (logged, tested)."""

    contact_in_object: np.ndarray  # (3,)
    entry: int  # retrieved memory row
    similarity: float
    method: str  # "transfer" | "memory_contact" | "medoid"
    fallback_reason: str | None = None  # why transfer (or retrieval) fell back, if it did


def project(point_world: np.ndarray, intrinsics: np.ndarray, cam_to_world: np.ndarray) -> np.ndarray:
    """(u, v) pixel of a world point (OpenCV pinhole)."""
    p = np.linalg.inv(np.asarray(cam_to_world, np.float64)) @ np.append(point_world, 1.0)
    if p[2] <= 0:
        raise ValueError("the contact point is behind the camera: check the camera extrinsics.")
    k = np.asarray(intrinsics, np.float64)
    return np.array([k[0, 0] * p[0] / p[2] + k[0, 2], k[1, 1] * p[1] / p[2] + k[1, 2]])


def memory_entry_from_view(view: RGBDView, contact_world, object_pose, encoder, crop_size: int = 128) -> dict:
    """The memory fields (contact, embedding, pose, crop, contact_pixel) of one demonstration view.

    Args:
        view: the camera view at the chosen demonstration frame.
        contact_world: (3,) the demo's contact point at that frame, world frame.
        object_pose: (7,) the object's world pose at that frame.
        encoder: an `ImageEncoder`.
    """
    from .transfer import crop_object  # OpenCV: imported only when used (the plugin import stays light)

    crop, crop_mask, box = crop_object(view.rgb, view.mask, size=crop_size)
    pose = torch.as_tensor(np.asarray(object_pose), dtype=torch.float32)
    contact = torch.as_tensor(np.asarray(contact_world), dtype=torch.float32)
    pixel = box.to_crop(project(np.asarray(contact_world, np.float64), view.intrinsics, view.cam_to_world))
    return {
        "contact": pose_apply(pose_inverse(pose), contact).numpy(),
        "embedding": encoder.encode(crop[None], crop_mask[None])[0],
        "pose": pose.numpy(),
        "crop": crop,
        "contact_pixel": pixel,
    }


def medoid_entry(memory: AffordanceMemory, task: str) -> int:
    """Row of the task's entry whose object-frame contact is closest to all the others'."""
    memory.check_task(task)
    rows = torch.nonzero(memory.task_index == memory.tasks.index(task)).reshape(-1)
    contacts = memory.contact[rows]
    return int(rows[torch.cdist(contacts, contacts).sum(1).argmin()])


def distance_to_object(point_world: np.ndarray, view: RGBDView) -> float:
    """Metres from `point_world` to the nearest back-projected pixel of the view's object mask (inf without
    any valid depth on the mask)."""
    from .transfer import back_project_pixels

    vv, uu = np.nonzero(view.mask)
    points = back_project_pixels(np.stack([uu, vv], 1), view.depth, view.intrinsics, view.cam_to_world)
    if len(points) == 0:
        return float("inf")
    return float(np.linalg.norm(points - np.asarray(point_world)[None], axis=1).min())


def estimate_anchor(
    memory: AffordanceMemory,
    task: str,
    object_pose: np.ndarray,
    view: RGBDView | None,
    encoder=None,
    matcher=None,
    mode: str = "perception",
    transfer_fallback: str = "memory_contact",
) -> Anchor:
    """The episode's anchor c~ (object frame) from the current object pose and one view (module doc).

    An empty object mask (the object occluded at the episode start) leaves nothing to retrieve with: the
    task's medoid entry is used, with `fallback_reason` set (with transfer_fallback="error" it raises).

    Raises:
        ValueError: empty memory / unknown task, no view in perception mode, and (with
            transfer_fallback="error") an empty object mask, correspondence or depth failures.
    """
    from .transfer import back_project, crop_object

    if mode not in ANCHOR_MODES:
        raise ValueError(f"anchor mode {mode!r} is not one of {ANCHOR_MODES}.")
    memory.check_task(task)
    if view is None:
        if mode == "perception":
            raise ValueError(
                "anchor mode 'perception' needs an RGB-D view of the target object (image, depth, mask, "
                "intrinsics, extrinsics) at the episode start; pass the camera or use mode 'privileged'."
            )
        entry = medoid_entry(memory, task)
        return Anchor(memory.contact[entry].numpy(), entry, float("nan"), "medoid")
    if not np.any(view.mask):
        # Nothing to retrieve with (the object occluded, e.g. behind the gripper, or out of the view).
        if transfer_fallback == "error":
            raise ValueError(
                "empty object mask: the target object shows no pixel in the anchor camera's segmentation "
                "(occluded or out of view, or the wrong target segmentation ids / camera)."
            )
        reason = "empty object mask: the target object is occluded or out of the anchor camera's view"
        entry = medoid_entry(memory, task)
        return Anchor(memory.contact[entry].numpy(), entry, float("nan"), "medoid", fallback_reason=reason)
    crop_size = int(memory.crop.shape[1]) if len(memory) else 128
    crop, crop_mask, box = crop_object(view.rgb, view.mask, size=crop_size)
    entry, similarity = memory.retrieve(task, encoder.encode(crop[None], crop_mask[None])[0])
    if mode == "privileged":
        return Anchor(memory.contact[entry].numpy(), entry, similarity, "memory_contact")
    try:
        if view.depth is None:
            raise ValueError("no depth image: the matched pixel cannot be back-projected.")
        src_crop = memory.crop[entry].numpy()
        matched = matcher.match(src_crop, memory.contact_pixel[entry].numpy(), crop, crop_mask)
        c_world = back_project(box.to_image(matched), view.depth, view.intrinsics, view.cam_to_world)
        gap = distance_to_object(c_world, view)
        if gap > MAX_CONTACT_TO_OBJECT_M:
            raise ValueError(
                f"the transferred contact lies {100 * gap:.1f} cm from the target object's points "
                f"(more than {100 * MAX_CONTACT_TO_OBJECT_M:.0f} cm): not on the object."
            )
    except ValueError as err:
        if transfer_fallback == "error":
            raise
        # The caller logs it (the preprocessor step: first time and at 10, 100, ... with a count).
        return Anchor(
            memory.contact[entry].numpy(), entry, similarity, "memory_contact", fallback_reason=str(err)
        )
    pose = torch.as_tensor(np.asarray(object_pose), dtype=torch.float32)
    c_obj = pose_apply(pose_inverse(pose), torch.as_tensor(c_world, dtype=torch.float32)).numpy()
    return Anchor(c_obj, entry, similarity, "transfer")


def batched(x: torch.Tensor, unbatched_ndim: int) -> torch.Tensor:
    """Add a leading batch dimension when `x` has the unbatched number of dimensions."""
    return x.unsqueeze(0) if x.ndim == unbatched_ndim else x


def check_depth_units(depth_m: np.ndarray, key: str, keys: CameraKeys) -> None:
    """Refuse a depth image whose median valid value (read as metres) is no tabletop distance: the wrong unit.

    Raises:
        ValueError: naming the key, the median and where each unit belongs.
    """
    valid = depth_m[np.isfinite(depth_m) & (depth_m > 0)]
    if valid.size == 0:
        return
    median = float(np.median(valid))
    lo, hi = PLAUSIBLE_DEPTH_M
    if median > hi:
        raise ValueError(
            f"'{key}' has a median depth of {median:.1f} m: that is millimetres read as metres. Pass "
            f"millimetre depth as '{keys.image_depth}' (LeRobot's convention; converted here), or metres "
            f"as '{keys.depth}'."
        )
    if median < lo:
        raise ValueError(
            f"'{key}' has a median depth of {median * 1000:.2f} mm: that is metres read as millimetres. "
            f"Pass metres as '{keys.depth}', or millimetres as '{keys.image_depth}'."
        )


def rgbd_view(
    obs: dict,
    camera: str,
    index: int = 0,
    target_segmentation_ids=None,
    need_depth: bool = True,
    intrinsics=None,
    cam_to_world=None,
) -> RGBDView:
    """The `RGBDView` of camera `camera`, batch element `index`, from an observation dict (LeRobot
    layout, batched or not: see `constants.CameraKeys`). Static `intrinsics` / `cam_to_world` are used
    when the observation carries none.

    Raises:
        ValueError: a key is missing (named), or there is neither a mask nor segmentation + ids.
    """
    keys = CameraKeys(camera)

    def get(key: str, unbatched_ndim: int, required: bool = True):
        if key not in obs:
            if required:
                raise ValueError(f"the anchor estimate (camera {camera!r}) needs '{key}' in the observation.")
            return None
        return batched(torch.as_tensor(obs[key]), unbatched_ndim)[index].cpu()

    image = get(keys.image, 3)
    if image.shape[0] == 3 and image.shape[-1] != 3:  # (3, H, W) float in [0, 1], LeRobot's layout
        image = (image.permute(1, 2, 0).float() * 255).round()
    rgb = image.clamp(0, 255).to(torch.uint8).numpy()
    if keys.mask in obs:
        mask = get(keys.mask, 2).numpy() > 0.5
    elif keys.segmentation in obs and target_segmentation_ids:
        seg = get(keys.segmentation, 2).numpy().round().astype(np.int64)
        mask = np.isin(seg, list(target_segmentation_ids))
    else:
        raise ValueError(
            f"the anchor estimate needs the target object's mask: '{keys.mask}', or '{keys.segmentation}' "
            "with the target's segmentation ids (--policy.anchor_target_segmentation_ids)."
        )
    # Metres (the processors' key, and memory datasets written before depth followed LeRobot's convention),
    # else LeRobot's stored depth in millimetres ((1, H, W) from a dataset, (H, W, 1) from a robot).
    depth, stored_mm = obs.get(keys.depth), False
    if depth is None and keys.image_depth in obs:
        depth, stored_mm = obs[keys.image_depth], True
    if depth is not None:
        depth = torch.as_tensor(depth)
        if depth.ndim >= 3 and depth.shape[-1] == 1:
            depth = depth[..., 0]
        elif depth.ndim >= 3 and depth.shape[-3] == 1 and depth.shape[-2:] == rgb.shape[:2]:
            depth = depth[..., 0, :, :]
        depth = batched(depth, 2)[index].cpu().float().numpy()
        depth = stored_depth_to_metres(depth) if stored_mm else depth
        check_depth_units(depth, keys.image_depth if stored_mm else keys.depth, keys)
    elif need_depth:
        raise ValueError(
            f"contact transfer needs '{keys.depth}' (metres) or '{keys.image_depth}' (LeRobot's depth, "
            "millimetres), aligned to the colour image."
        )
    k = get(keys.intrinsics, 2, required=intrinsics is None)
    t = get(keys.cam_to_world, 2, required=cam_to_world is None)
    k = np.asarray(intrinsics if k is None else k.numpy(), np.float64)
    t = np.asarray(cam_to_world if t is None else t.numpy(), np.float64)
    return RGBDView(rgb=rgb, mask=mask, depth=depth, intrinsics=k, cam_to_world=t)
