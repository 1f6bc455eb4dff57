"""Pre/post-processors of the `affordtraj` policy.

Preprocessor: rename -> to_batch -> `affordtraj_anchor` (contact point + target frame at inference,
from the affordance memory; pass-through when the data carries them) -> device -> (with
`pointcloud_frame="gripper"`: `affordtraj_gripper_point`, the gripper's position from the raw state) ->
LeRobot normalizer
(state; action in training) -> `affordtraj_geometry_normalizer` (point cloud, contact points,
trajectories, poses).
Postprocessor: LeRobot unnormalizer (action) -> device (cpu).

The steps themselves live in `processors/` (one module each).
"""

from typing import Any

import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
)
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines

from .configuration_affordtraj import AffordTrajConfig
from .constants import OBS_CONTACT_POINT, OBS_GRIPPER_POINT, OBS_STATE, OBS_STATE_POINTS
from .processors.anchor_step import AffordTrajAnchorStep
from .processors.geometry_normalizer import AffordTrajGeometryNormalizerStep
from .processors.gripper_point import AffordTrajGripperPointStep


def make_anchor_step(config: AffordTrajConfig) -> AffordTrajAnchorStep:
    """The `affordtraj_anchor` step for `config`, with the memory file loaded when one is named."""
    spec = config.conditioning_spec
    step = AffordTrajAnchorStep(
        produce_contact=OBS_CONTACT_POINT in (spec.static_key, spec.anchor_key),
        produce_target_pose=spec.has_pose_model,
        produce_initial_pose=spec.static_held,
        produce_replay=spec.trajectory == "replay",
        replay_horizon=config.affordance_horizon,
        settings=config.anchor,
    )
    if config.affordance_memory_path:
        from .affordance.memory import load_memory

        memory = load_memory(config.affordance_memory_path)
        if memory.encoder != config.anchor.image_encoder:
            raise ValueError(
                f"{config.affordance_memory_path} was built with image encoder {memory.encoder!r}; set "
                f"--policy.anchor.image_encoder={memory.encoder} or rebuild the memory."
            )
        step.set_memory(memory)
    return step


def make_affordtraj_pre_post_processors(
    config: AffordTrajConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Build the affordtraj pre/post-processors (LeRobot's standard steps + the geometry normalizer).

    Args:
        config: The policy config (its input/output features must be set).
        dataset_stats: Dataset statistics; "observation.state" and "action" are MIN_MAX-normalized
            by LeRobot's normalizer, the geometry by `affordtraj_geometry_normalizer`.
    """
    steps = make_default_policy_processor_steps(config, dataset_stats)
    # LeRobot's normalizer: state only among the observations (the action is always normalized).
    steps.normalize.normalize_observation_keys = {OBS_STATE}
    features = dict(config.input_features or {})
    gripper = []
    if config.pointcloud_frame == "gripper":  # the gripper's position, from the raw state, as a point
        gripper = [
            AffordTrajGripperPointStep(
                state_index=config.gripper_state_index, point_indices=config.gripper_state_points
            )
        ]
        features[OBS_GRIPPER_POINT] = PolicyFeature(type=FeatureType.STATE, shape=(3,))
        if config.gripper_state_points:
            shape = (len(config.gripper_state_points), 3)
            features[OBS_STATE_POINTS] = PolicyFeature(type=FeatureType.STATE, shape=shape)
    geometry = AffordTrajGeometryNormalizerStep.from_stats(features, dataset_stats)
    perception = []
    if config.rgbd_perception_path:
        from .processors.rgbd_perception_step import AffordTrajRgbdPerceptionStep, load_perception_settings

        perception = [
            AffordTrajRgbdPerceptionStep(settings=load_perception_settings(config.rgbd_perception_path))
        ]
    return make_policy_processor_pipelines(
        input_steps=[
            steps.rename_observations,
            steps.add_batch_dim,
            *perception,
            make_anchor_step(config),
            steps.to_device,
            *gripper,
            steps.normalize,
            geometry,
        ],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )
