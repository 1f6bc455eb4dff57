"""`affordtraj_gripper_point`: the gripper's position, read from the raw state, as a point input.

With `--policy.pointcloud_frame=gripper` the action model sees the cloud and every point input relative to
the gripper (`AffordTrajModel.encode_observations`). It needs the gripper's position in the same normalized
coordinates as the cloud, so this step copies the three state entries `state_index .. state_index + 2`
(x y z in metres, point-cloud frame: the TCP position of ManiSkill's state) into
`observation.gripper_point` before LeRobot's normalizer touches the state; the geometry normalizer then
normalizes it like every other point. `point_indices` names further xyz points the state holds (PickCube's
goal), copied into `observation.state_points` (..., K, 3) the same way: the model hands them to the state MLP
relative to the gripper. Runs identically on training batches (B, T, S) and on single steps.
"""

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs.types import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import ObservationProcessorStep, ProcessorStepRegistry

from ..constants import OBS_GRIPPER_POINT, OBS_STATE, OBS_STATE_POINTS

GRIPPER_POINT_NAME = "affordtraj_gripper_point"


@ProcessorStepRegistry.register(name=GRIPPER_POINT_NAME)
@dataclass
class AffordTrajGripperPointStep(ObservationProcessorStep):
    """Writes `observation.gripper_point` (..., 3) = `observation.state[..., state_index : state_index + 3]`.

    Attributes:
        state_index: Index of the gripper's x in the state (ManiSkill: 9, after the 9 joint positions).
        point_indices: Indices of the x of other points in the state (each followed by y and z).
    """

    state_index: int = 0
    point_indices: tuple[int, ...] = ()

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        if OBS_STATE not in observation:
            return observation
        state = torch.as_tensor(observation[OBS_STATE])
        for index in (self.state_index, *self.point_indices):
            if state.shape[-1] < index + 3:
                raise ValueError(
                    f"{GRIPPER_POINT_NAME}: '{OBS_STATE}' has {state.shape[-1]} entries, so it holds no "
                    f"point at index {index} (x y z at {index}..{index + 2}); fix "
                    "--policy.gripper_state_index or --policy.gripper_state_points."
                )
        out = dict(observation)
        out[OBS_GRIPPER_POINT] = state[..., self.state_index : self.state_index + 3].clone()
        if self.point_indices:
            out[OBS_STATE_POINTS] = torch.stack([state[..., i : i + 3] for i in self.point_indices], dim=-2)
        return out

    def get_config(self) -> dict[str, Any]:
        return {"state_index": self.state_index, "point_indices": list(self.point_indices)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        observation = dict(features.get(PipelineFeatureType.OBSERVATION, {}))
        observation[OBS_GRIPPER_POINT] = PolicyFeature(type=FeatureType.STATE, shape=(3,))
        if self.point_indices:
            observation[OBS_STATE_POINTS] = PolicyFeature(
                type=FeatureType.STATE, shape=(len(self.point_indices), 3)
            )
        return {**features, PipelineFeatureType.OBSERVATION: observation}
