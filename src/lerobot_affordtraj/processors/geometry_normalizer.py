"""`affordtraj_geometry_normalizer`: one similarity transform for every xyz quantity (cloud, contact points,
trajectories, pose translations), taken from the point cloud's stats.

Why geometry has its own normalizer
-----------------------------------
The contact point, the object centre and the affordance trajectory are points in the point cloud's
frame; the policy must see them in the *same* normalized coordinates as the cloud, so that "the
contact point lies on this part of the cloud" survives normalization. MIN_MAX-ing each key with its
own stats (what LeRobot's normalizer would do) gives every key a different scale and offset. So all
xyz quantities go through one similarity transform taken from the point cloud's stats: centred per
axis on the middle of the cloud's x/y/z range, divided by one scale (half the largest axis range), so
the cloud lies in [-1, 1]. One scale for the three axes (not MIN_MAX per axis) keeps rigid motions
rigid: the translation of a pose is normalized like a point and its quaternion is left as it is, and
then composing, inverting and applying the normalized poses (propagation, eq:src_in_tgt) gives
exactly the normalized result of doing it in metres. rgb is MIN_MAX-ed per channel. The bounds are taken
once from the dataset stats and saved in the step's safetensors, so fine-tuning on a new dataset
keeps the coordinates the network learned in (LeRobot's train script overrides only the standard
normalizer's stats).
"""

from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    ProcessorStepRegistry,
)
from torch import Tensor

from ..constants import OBS_POINTCLOUD, POINT_KEYS, POSE_KEYS

GEOMETRY_NORMALIZER_NAME = "affordtraj_geometry_normalizer"


@ProcessorStepRegistry.register(name=GEOMETRY_NORMALIZER_NAME)
@dataclass
class AffordTrajGeometryNormalizerStep(ObservationProcessorStep):
    """Normalizes the point cloud and every point/pose key in one shared frame (see module docstring).

    Also adds the batch dimension to unbatched geometric keys (LeRobot's `to_batch` step only knows
    state and image keys).

    Attributes:
        feature_shapes: Key -> unbatched shape, for the geometric keys present in the policy inputs.
        cloud_min, cloud_max: (6,) per-channel bounds of "observation.pointcloud" (state tensors).
        eps: Floor for a zero range.
    """

    feature_shapes: dict[str, list[int]] = field(default_factory=dict)
    cloud_min: Tensor | None = None
    cloud_max: Tensor | None = None
    eps: float = 1e-8

    @classmethod
    def from_stats(
        cls, features: dict[str, PolicyFeature], stats: dict[str, dict[str, Any]] | None
    ) -> "AffordTrajGeometryNormalizerStep":
        geometric = {OBS_POINTCLOUD, *POINT_KEYS, *POSE_KEYS}
        shapes = {k: list(ft.shape) for k, ft in features.items() if k in geometric}
        step = cls(feature_shapes=shapes)
        if stats and OBS_POINTCLOUD in stats:
            step.cloud_min = torch.as_tensor(stats[OBS_POINTCLOUD]["min"], dtype=torch.float32).reshape(-1)
            step.cloud_max = torch.as_tensor(stats[OBS_POINTCLOUD]["max"], dtype=torch.float32).reshape(-1)
            if step.cloud_min.shape != (6,):
                raise ValueError(
                    f"Stats of '{OBS_POINTCLOUD}' must be per channel, shape (6,); got "
                    f"{tuple(step.cloud_min.shape)}. Recompute the dataset stats."
                )
        return step

    def _scale(self, x: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
        lo = lo.to(device=x.device, dtype=x.dtype)
        rng = (hi.to(device=x.device, dtype=x.dtype) - lo).clamp_min(self.eps)
        return 2 * (x - lo) / rng - 1

    def xyz_centre_and_scale(self) -> tuple[Tensor, Tensor]:
        """The similarity normalizing xyz: x_norm = (x - centre) / scale (scale: one scalar)."""
        lo, hi = self.cloud_min[:3], self.cloud_max[:3]
        return (lo + hi) / 2, ((hi - lo).max() / 2).clamp_min(self.eps)

    def normalize_points(self, x: Tensor) -> Tensor:
        """(..., 3) points in metres -> normalized coordinates."""
        centre, scale = self.xyz_centre_and_scale()
        return (x - centre.to(device=x.device, dtype=x.dtype)) / scale.to(device=x.device, dtype=x.dtype)

    def unnormalize_points(self, x: Tensor) -> Tensor:
        """(..., 3) normalized points -> metres (the inverse of `normalize_points`)."""
        centre, scale = self.xyz_centre_and_scale()
        return x * scale.to(device=x.device, dtype=x.dtype) + centre.to(device=x.device, dtype=x.dtype)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        present = [k for k in self.feature_shapes if k in observation]
        if not present:
            return observation
        if self.cloud_min is None or self.cloud_max is None:
            raise ValueError(
                f"{GEOMETRY_NORMALIZER_NAME} has no '{OBS_POINTCLOUD}' stats. Build the processors with "
                "dataset stats (make_pre_post_processors(config, dataset_stats=dataset.meta.stats)) or load "
                "them from a checkpoint (pretrained_path=...)."
            )
        out = dict(observation)
        for key in present:
            x = torch.as_tensor(out[key])
            if x.ndim == len(self.feature_shapes[key]):
                x = x.unsqueeze(0)
            if key == OBS_POINTCLOUD:
                x = torch.cat(
                    [
                        self.normalize_points(x[..., :3]),
                        self._scale(x[..., 3:], self.cloud_min[3:], self.cloud_max[3:]),
                    ],
                    -1,
                )
            else:  # points, or poses whose translation is normalized like a point
                x = torch.cat([self.normalize_points(x[..., :3]), x[..., 3:]], dim=-1)
            out[key] = x
        return out

    def get_config(self) -> dict[str, Any]:
        return {"feature_shapes": self.feature_shapes, "eps": self.eps}

    def state_dict(self) -> dict[str, Tensor]:
        if self.cloud_min is None:
            return {}
        return {"cloud_min": self.cloud_min.cpu(), "cloud_max": self.cloud_max.cpu()}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        if state:
            self.cloud_min = state["cloud_min"].to(torch.float32)
            self.cloud_max = state["cloud_max"].to(torch.float32)

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features
