"""Contact and future-pose labels of one demonstration (simulated or real), defined once.

* The contact label is one object-fixed point: the demonstrator's touching point at the contact step k,
  carried into the object frame there (c̃ = T_k⁻¹ p) and then with the object through the whole
  episode (c_t = T_t c̃). Where the object's surface is known (simulation: its collision mesh),
  c̃ is the surface point nearest T_k⁻¹ p (`nearest_surface_point`), so the label lies on the object
  even when the touching point does not (a TCP between open fingers, a tool tip a millimetre away).
* Future labels at step t are the next H poses / contact points; past the episode's end the last one
  repeats (the object rests).
* The target frame of a single-object task is the object's first-frame pose.

`label_frames` and `memory_frame` write the dataset frames both converters (ManiSkill demos,
`affordtraj-enrich` on real recordings) store, so the two cannot drift apart.
"""

import numpy as np
import torch

from ..constants import (
    ACTION,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_CENTER,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_TARGET_POSE,
    CameraKeys,
)
from ..geometry.se3 import pose_apply, pose_inverse


def _apply(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    return pose_apply(
        torch.as_tensor(poses, dtype=torch.float64), torch.as_tensor(points, dtype=torch.float64)
    ).numpy()


def to_object_frame(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """T⁻¹ p for (7,) pose(s) and (3,) point(s) (numpy in/out; the maths is `geometry.se3`)."""
    return pose_apply(
        pose_inverse(torch.as_tensor(np.asarray(pose), dtype=torch.float64)),
        torch.as_tensor(np.asarray(point), dtype=torch.float64),
    ).numpy()


def from_object_frame(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """T p for (7,) pose(s) and (3,) point(s)."""
    return _apply(np.asarray(pose), np.asarray(point))


def nearest_surface_point(triangles: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The point of a triangle surface nearest `point`: (F, 3, 3) triangles, (3,) point → (3,), same frame.

    Brute force over all faces (the objects here have tens to hundreds of faces; no spatial index needed).
    """
    triangles = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    if len(triangles) == 0:
        raise ValueError("nearest_surface_point: the surface has no triangles.")
    from trimesh.triangles import closest_point

    point = np.asarray(point, dtype=np.float64).reshape(3)
    candidates = closest_point(triangles, np.tile(point, (len(triangles), 1)))
    return candidates[np.argmin(np.linalg.norm(candidates - point, axis=1))]


def object_fixed_contacts(
    poses: np.ndarray, contact_world: np.ndarray, k: int, surface: np.ndarray | None = None
) -> np.ndarray:
    """(T, 7) object poses, the (3,) touching point at step k → (T, 3) contact label of every step.

    `surface`: the object's (F, 3, 3) triangles in its own frame; when given, the label is the surface
    point nearest the touching point (module docstring).
    """
    poses = np.asarray(poses, dtype=np.float64)
    if not 0 <= k < len(poses):
        raise ValueError(f"contact step {k} is outside the episode's {len(poses)} steps.")
    c_obj = to_object_frame(poses[k], contact_world)
    if surface is not None:
        c_obj = nearest_surface_point(surface, c_obj)
    return from_object_frame(poses, np.tile(c_obj, (len(poses), 1)))


def future_indices(t: int, length: int, horizon: int) -> np.ndarray:
    """Indices t+1 .. t+H, clipped to the last step."""
    return np.minimum(np.arange(t + 1, t + 1 + horizon), length - 1)


def label_frames(
    pointclouds, states, object_poses, object_centers, actions, contacts, horizon: int, target_poses=None
) -> list[dict[str, np.ndarray]]:
    """The labelled dataset frames of one episode (float32), T of each: clouds (T, N, 6), states (T, S),
    object poses (T, 7), object centres (T, 3), actions (T, A), the contact label (T, 3)
    (`object_fixed_contacts`), and the target poses (T, 7), None for a single-object task (first pose)."""
    poses = np.asarray(object_poses, dtype=np.float64)
    length = len(poses)
    targets = np.repeat(poses[:1], length, 0) if target_poses is None else np.asarray(target_poses)
    contacts = np.asarray(contacts)
    f32 = np.float32
    frames = []
    for t in range(length):
        future = future_indices(t, length, horizon)
        frames.append(
            {
                OBS_POINTCLOUD: np.asarray(pointclouds[t], f32),
                OBS_STATE: np.asarray(states[t], f32),
                OBS_OBJECT_POSE: poses[t].astype(f32),
                OBS_INITIAL_OBJECT_POSE: poses[0].astype(f32),
                OBS_TARGET_POSE: np.asarray(targets[t], f32),
                OBS_OBJECT_CENTER: np.asarray(object_centers[t], f32),
                OBS_CONTACT_POINT: contacts[t].astype(f32),
                OBS_OBJECT_POSE_TRAJECTORY: poses[future].astype(f32),
                OBS_AFFORDANCE_TRAJECTORY: contacts[future].astype(f32),
                ACTION: np.asarray(actions[t], f32),
            }
        )
    return frames


def memory_frame(
    camera: str, rgb, depth_mm, segmentation, intrinsics, cam_to_world, contact, object_pose, task: str
) -> dict:
    """One affordance-memory dataset frame (an episode's first): the camera's colour (H, W, 3) uint8, depth
    (H, W, 1) uint16 millimetres (`dataset_features.depth_to_millimetres`), segmentation (H, W), intrinsics
    (3, 3), extrinsics (4, 4), and the episode's contact label (3,) and object pose (7,) then."""
    keys = CameraKeys(camera)
    return {
        keys.image: rgb,
        keys.image_depth: depth_mm,
        keys.segmentation: np.asarray(segmentation, np.float32),
        keys.intrinsics: np.asarray(intrinsics, np.float32),
        keys.cam_to_world: np.asarray(cam_to_world, np.float32),
        OBS_CONTACT_POINT: np.asarray(contact, np.float32),
        OBS_OBJECT_POSE: np.asarray(object_pose, np.float32),
        "task": task,
    }
