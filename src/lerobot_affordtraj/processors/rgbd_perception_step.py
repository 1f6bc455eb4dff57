"""`affordtraj_rgbd_perception`: the preprocessor step that turns a real arm's camera frames into the
policy's geometric observations during `lerobot-rollout`.

`lerobot-rollout` hands the policy only camera frames and `.pos`/`.vel` floats. This step, placed before
`affordtraj_anchor`, reads `observation.images.<cam>` ((B, 3, H, W) float in [0, 1], or uint8) and
`observation.images.<cam>_depth` ((B, 1, H, W) millimetres, LeRobot's depth convention) and writes, per
env, with the *same* `perception.rgbd_perception.RgbdPerception` the dataset enrichment used:

    observation.pointcloud      (B, N, 6)    observation.object_pose   (B, 7)
    observation.object_center   (B, 3)       observation.target_pose   (B, 7)  with a target prompt
    observation.<cam>_depth     (B, H, W) m  observation.<cam>_mask    (B, H, W) first-frame object mask
    observation.<cam>_intrinsics (B, 3, 3)   observation.<cam>_cam_to_world (B, 4, 4)

(the last four are what the anchor step's perception mode reads to retrieve and transfer the contact).
Its settings — camera calibration, prompt, backends, crop, N — come from the enriched dataset's
`meta/affordtraj_enrich.json` (`--policy.rgbd_perception_path`) and are stored in the step's JSON config,
so the checkpoint alone reproduces the training data's processing. `reset()` (called by `lerobot-rollout`
between episodes) forgets the tracked object. Observations that already carry `observation.pointcloud`
(training batches) pass through untouched.
"""

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import TransitionKey
from lerobot.processor import ProcessorStep, ProcessorStepRegistry

from ..constants import OBS_OBJECT_CENTER, OBS_OBJECT_POSE, OBS_POINTCLOUD, OBS_TARGET_POSE, CameraKeys
from ..geometry.camera import stored_depth_to_metres

if TYPE_CHECKING:
    from ..perception.rgbd_perception import PerceptionSettings

RGBD_PERCEPTION_STEP_NAME = "affordtraj_rgbd_perception"


def load_perception_settings(path: str | Path) -> "PerceptionSettings":
    """The `perception` block of an enriched dataset's `meta/affordtraj_enrich.json` (or of that file's
    dir)."""
    from ..checkpoint_files import read_json
    from ..perception.rgbd_perception import PerceptionSettings

    path = Path(path)
    if path.is_dir():
        path = path / "meta" / "affordtraj_enrich.json"
    if not path.exists():
        raise FileNotFoundError(
            f"{path} not found: --policy.rgbd_perception_path must name the affordtraj_enrich.json that "
            "affordtraj-enrich wrote (or the enriched dataset's root)."
        )
    block = read_json(path, "enrichment record").get("perception")
    try:
        return PerceptionSettings(**block)
    except TypeError as e:
        raise ValueError(
            f"{path}: its `perception` block is not the settings affordtraj-enrich writes ({e}); "
            "re-run affordtraj-enrich, or point --policy.rgbd_perception_path at the file it wrote."
        ) from None


@ProcessorStepRegistry.register(name=RGBD_PERCEPTION_STEP_NAME)
@dataclass
class AffordTrajRgbdPerceptionStep(ProcessorStep):
    """Camera frames → point cloud and tracked object pose at rollout (module docstring).

    Attributes:
        settings: `perception.rgbd_perception.PerceptionSettings` (camera, prompt, backends, crop, N,
            calibration); a dict when read from the step's JSON.
    """

    settings: "PerceptionSettings | dict" = field(default_factory=dict)
    _envs: list = field(default_factory=list, init=False, repr=False)

    def __post_init__(self):
        from ..perception.rgbd_perception import PerceptionSettings

        if not self.settings:
            raise ValueError(
                f"{RGBD_PERCEPTION_STEP_NAME}: `settings` are empty; build it from affordtraj_enrich.json."
            )
        if isinstance(self.settings, dict):  # the step's JSON in a checkpoint
            self.settings = PerceptionSettings(**self.settings)
        self._keys = CameraKeys(self.settings.camera)
        # env 0's perception, built now: fails at construction (bad backend/calibration), not mid-rollout
        self._env(0)

    def get_config(self) -> dict[str, Any]:
        return {"settings": asdict(self.settings)}

    def reset(self) -> None:
        for env in self._envs:
            for perception in env:
                perception.reset()

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.setdefault(PipelineFeatureType.OBSERVATION, {})
        n = self.settings.num_points
        obs.setdefault(OBS_POINTCLOUD, PolicyFeature(type=FeatureType.STATE, shape=(n, 6)))
        obs.setdefault(OBS_OBJECT_POSE, PolicyFeature(type=FeatureType.STATE, shape=(7,)))
        obs.setdefault(OBS_OBJECT_CENTER, PolicyFeature(type=FeatureType.STATE, shape=(3,)))
        return features

    def _env(self, b: int) -> list:
        while len(self._envs) <= b:
            s = self.settings
            self._envs.append([s.perception()] + ([s.perception(s.target_prompt)] if s.target_prompt else []))
        return self._envs[b]

    def __call__(self, transition):
        obs = transition.get(TransitionKey.OBSERVATION)
        if obs is None or OBS_POINTCLOUD in obs:
            return transition
        keys = self._keys
        depth_key = keys.image_depth
        for key in (keys.image, depth_key):
            if key not in obs:
                raise ValueError(
                    f"{RGBD_PERCEPTION_STEP_NAME}: the observation has no {key!r} (keys: {sorted(obs)}). "
                    f"The robot must have an RGB-D camera named {self.settings.camera!r} (colour and "
                    "`_depth`), as when recording."
                )
        images, depths = obs[keys.image], obs[depth_key]
        batch = images.shape[0]
        out: dict[str, list] = {k: [] for k in ("cloud", "pose", "target", "depth", "mask")}
        for b in range(batch):
            rgb = _to_rgb_uint8(images[b])
            depth_m = stored_depth_to_metres(torch.as_tensor(depths[b]), rgb.shape[:2])
            perception = self._env(b)
            seen = perception[0](rgb, depth_m)
            out["cloud"].append(seen["pointcloud"])
            out["pose"].append(seen["object_pose"])
            out["mask"].append(perception[0].first_mask)
            out["depth"].append(depth_m)
            if len(perception) > 1:
                out["target"].append(perception[1](rgb, depth_m)["object_pose"])
        camera = self._env(0)[0].camera
        obs = dict(obs)
        stack = lambda xs: torch.as_tensor(np.stack(xs), dtype=torch.float32)
        obs[OBS_POINTCLOUD] = stack(out["cloud"])
        obs[OBS_OBJECT_POSE] = stack(out["pose"])
        obs[OBS_OBJECT_CENTER] = obs[OBS_OBJECT_POSE][:, :3].clone()
        if out["target"]:
            obs[OBS_TARGET_POSE] = stack(out["target"])
        obs[keys.depth] = stack(out["depth"])
        obs[keys.mask] = torch.as_tensor(np.stack(out["mask"]))
        obs[keys.intrinsics] = torch.as_tensor(camera.intrinsics, dtype=torch.float32).expand(batch, 3, 3)
        obs[keys.cam_to_world] = torch.as_tensor(camera.cam_to_world, dtype=torch.float32).expand(batch, 4, 4)
        new = dict(transition)
        new[TransitionKey.OBSERVATION] = obs
        return new


def _to_rgb_uint8(image) -> np.ndarray:
    """(3, H, W) float [0, 1] or (H, W, 3) uint8 → (H, W, 3) uint8."""
    arr = torch.as_tensor(image)
    if arr.ndim == 3 and arr.shape[0] == 3 and arr.shape[-1] != 3:
        arr = arr.permute(1, 2, 0)
    if arr.dtype == torch.uint8:
        return arr.numpy()
    return (arr.to(torch.float32).clamp(0, 1) * 255.0).round().to(torch.uint8).numpy()
