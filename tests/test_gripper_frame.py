"""`--policy.pointcloud_frame=gripper`: the action model's point inputs relative to the gripper's position."""

import pytest
import torch

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.constants import (
    OBS_CONTACT_POINT,
    OBS_GRIPPER_POINT,
    OBS_POINTCLOUD,
    OBS_STATE,
)
from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

from .helpers import frame_observation, make_tiny_policy, training_batch

#: The synthetic dataset's state is [ee x, ee y, ee z, gripper].
GRIPPER = {"pointcloud_frame": "gripper", "gripper_state_index": 0}


@pytest.mark.parametrize("conditioning", ["dp3", "full", "afforddp"])
def test_gripper_point_is_the_normalized_state_position_in_training_and_at_inference(
    synthetic_dataset, conditioning
):
    policy, pre, _ = make_tiny_policy(synthetic_dataset, conditioning=conditioning, **GRIPPER)
    raw = training_batch(synthetic_dataset, policy)
    batch = pre(raw)
    geometry = pre.steps[-1]
    expected = geometry.normalize_points(raw[OBS_STATE][..., :3])
    torch.testing.assert_close(batch[OBS_GRIPPER_POINT], expected)
    assert batch[OBS_GRIPPER_POINT].shape == (4, 2, 3)
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss)
    policy.reset()
    action = policy.select_action(pre(frame_observation(synthetic_dataset, 3)))
    assert action.shape == (1, 4) and torch.isfinite(action).all()


def test_moving_cloud_contact_and_gripper_together_leaves_the_conditioning_unchanged(synthetic_dataset):
    """Only positions relative to the gripper reach the point and contact encoders (the state is separate)."""
    policy, pre, _ = make_tiny_policy(synthetic_dataset, conditioning="contact", **GRIPPER)
    policy.eval()
    batch = pre(training_batch(synthetic_dataset, policy))
    shift = torch.tensor([0.3, -0.2, 0.1])
    moved = dict(batch)
    moved[OBS_POINTCLOUD] = torch.cat(
        [batch[OBS_POINTCLOUD][..., :3] + shift, batch[OBS_POINTCLOUD][..., 3:]], -1
    )
    moved[OBS_CONTACT_POINT] = batch[OBS_CONTACT_POINT] + shift
    moved[OBS_GRIPPER_POINT] = batch[OBS_GRIPPER_POINT] + shift
    with torch.no_grad():
        torch.testing.assert_close(
            policy.model.encode_observations(moved), policy.model.encode_observations(batch)
        )
        only_gripper = dict(batch, **{OBS_GRIPPER_POINT: moved[OBS_GRIPPER_POINT]})
        assert not torch.allclose(
            policy.model.encode_observations(only_gripper), policy.model.encode_observations(batch)
        )


def test_world_frame_is_unchanged_and_reads_no_gripper_point(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset, conditioning="dp3")
    batch = pre(training_batch(synthetic_dataset, policy))
    assert OBS_GRIPPER_POINT not in batch and OBS_GRIPPER_POINT not in policy.input_keys


def test_checkpoint_round_trip_keeps_the_frame_and_its_step(synthetic_dataset, tmp_path):
    from lerobot.policies.factory import make_pre_post_processors

    policy, pre, post = make_tiny_policy(synthetic_dataset, conditioning="dp3", **GRIPPER)
    for part in (policy, pre, post):
        part.save_pretrained(tmp_path)
    loaded = AffordTrajPolicy.from_pretrained(tmp_path, strict=True)
    assert loaded.config.pointcloud_frame == "gripper" and loaded.config.gripper_state_index == 0
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    obs = frame_observation(synthetic_dataset, 5)
    noise = torch.randn(1, policy.config.horizon, 4, generator=torch.Generator().manual_seed(0))
    policy.eval()
    policy.reset()
    loaded.reset()
    torch.testing.assert_close(
        post2(loaded.predict_action_chunk(pre2(obs), noise=noise)),
        post(policy.predict_action_chunk(pre(obs), noise=noise)),
    )


def test_bad_gripper_settings_are_refused_naming_the_flag(synthetic_dataset):
    with pytest.raises(ValueError, match="gripper_state_index"):
        AffordTrajConfig(pointcloud_frame="gripper")
    with pytest.raises(ValueError, match="pointcloud_frame"):
        AffordTrajConfig(pointcloud_frame="camera")
    with pytest.raises(ValueError, match=r"gripper_state_index=2 .*'observation.state' has only 4 entries"):
        make_tiny_policy(
            synthetic_dataset, conditioning="dp3", pointcloud_frame="gripper", gripper_state_index=2
        )


def test_state_points_reach_the_state_mlp_relative_to_the_gripper(synthetic_dataset):
    """`gripper_state_points`: those state entries are replaced by their offsets from the gripper."""
    from lerobot_affordtraj.constants import OBS_STATE_POINTS

    policy, pre, _ = make_tiny_policy(
        synthetic_dataset, conditioning="dp3", **GRIPPER, gripper_state_points=(0,)
    )
    batch = pre(training_batch(synthetic_dataset, policy))
    assert batch[OBS_STATE_POINTS].shape == (4, 2, 1, 3)
    origin = policy.model.point_origin(batch)
    state_in = policy.model.state_input(batch, origin)
    # the point is the gripper itself here: zero offset at the current step; the rest of the state stays
    torch.testing.assert_close(state_in[:, -1, :3], torch.zeros(4, 3))
    torch.testing.assert_close(state_in[..., 3:], batch[OBS_STATE][..., 3:])
    expected = batch[OBS_STATE_POINTS][:, 0, 0] - origin
    torch.testing.assert_close(state_in[:, 0, :3], expected)
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    with pytest.raises(ValueError, match="gripper_state_points applies to --policy.pointcloud_frame=gripper"):
        AffordTrajConfig(gripper_state_points=(16,))
    with pytest.raises(ValueError, match=r"gripper_state_points \[16, 17\] overlap"):
        AffordTrajConfig(**GRIPPER, gripper_state_points=(17, 16))
