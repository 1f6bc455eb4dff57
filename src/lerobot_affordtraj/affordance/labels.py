"""Contact and future-pose labels of one demonstration (simulated or real), defined once.

* The contact label is one object-fixed point: the demonstrator's touching point at the contact step k,
  carried into the object frame there (c̃ = T_k⁻¹ p) and then with the object through the whole
  episode (c_t = T_t c̃).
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


def object_fixed_contacts(poses: np.ndarray, contact_world: np.ndarray, k: int) -> np.ndarray:
    """(T, 7) object poses, the (3,) touching point at step k → (T, 3) contact label of every step."""
    poses = np.asarray(poses, dtype=np.float64)
    if not 0 <= k < len(poses):
        raise ValueError(f"contact step {k} is outside the episode's {len(poses)} steps.")
    c_obj = to_object_frame(poses[k], contact_world)
    return from_object_frame(poses, np.tile(c_obj, (len(poses), 1)))


def future_indices(t: int, length: int, horizon: int) -> np.ndarray:
    """Indices t+1 .. t+H, clipped to the last step."""
    return np.minimum(np.arange(t + 1, t + 1 + horizon), length - 1)
