"""Contact and future-pose labels of one demonstration (simulated or real), defined once.

* The contact label is one object-fixed point: the demonstrator's touching point at the contact step k,
  carried into the object frame there (c̃ = T_k⁻¹ p) and then with the object through the whole
  episode (c_t = T_t c̃). Where the object's surface is known (simulation: its collision mesh),
  c̃ is the surface point nearest T_k⁻¹ p (`nearest_surface_point`), so the label lies on the object
  even when the touching point does not (a TCP between open fingers, a tool tip a millimetre away).
* Future labels at step t are the next H poses / contact points; past the episode's end the last one
  repeats (the object rests).
"""

import numpy as np
import torch

from .se3 import pose_apply, pose_inverse


def _apply(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    return pose_apply(torch.as_tensor(poses, dtype=torch.float64), torch.as_tensor(points, dtype=torch.float64)).numpy()


def to_object_frame(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """T⁻¹ p for (7,) pose(s) and (3,) point(s) (numpy in/out; the maths is `affordance.se3`)."""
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
