"""Which samples each loss sees: the pose loss every frame (futures past an episode's end masked), the
action loss exactly the samples LeRobot's sampler gives it with drop_n_last_frames = 7."""

import pytest
import torch

from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.constants import ACTION

from .helpers import make_tiny_policy, training_batch

LENGTH = 24  # the synthetic fixture's episode length
# Frames 0, 16, 17, 20, 23 of episode 0 and 3, 22 of episode 1.
INDICES = (0, 16, 17, 20, 23, LENGTH + 3, LENGTH + 22)


def _frame(i: int) -> int:
    return i % LENGTH


@pytest.mark.parametrize(
    ("conditioning", "explicit", "expected"),
    [
        ("full", None, 0),
        ("traj", None, 0),
        ("spot", None, 0),
        ("dp3", None, 7),
        ("contact", None, 7),
        ("full", 7, 7),
        ("dp3", 3, 3),
    ],
)
def test_sampler_drop_resolves_per_mode(conditioning, explicit, expected):
    cfg = AffordTrajConfig(conditioning=conditioning, drop_n_last_frames=explicit, device="cpu")
    assert cfg.drop_n_last_frames == expected and cfg.action_drop_n_last_frames == 7


def test_horizon_too_short_for_the_masks_is_refused():
    with pytest.raises(ValueError, match="horizon"):
        AffordTrajConfig(horizon=8, down_dims=(16, 32), n_action_steps=4, device="cpu")


def test_masks_follow_episode_ends(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    batch = pre(training_batch(synthetic_dataset, policy, indices=INDICES))
    keep = policy.model.action_sample_mask(batch)
    # LeRobot's EpisodeAwareSampler(drop_n_last_frames=7) keeps start frames f < L - 7.
    assert keep.tolist() == [float(_frame(i) < LENGTH - 7) for i in INDICES]
    future = policy.model.future_pose_mask(batch)
    expected = [[_frame(i) + k < LENGTH for k in range(1, 5)] for i in INDICES]
    assert future.tolist() == expected


def test_action_loss_ignores_dropped_samples_and_pose_loss_uses_them(synthetic_dataset):
    # "sample" prediction: the action loss compares with the actions themselves, so a change of the kept
    # samples' actions shows plainly (with "epsilon" it only moves the noisy input, by chance little).
    torch.manual_seed(0)
    policy, pre, _ = make_tiny_policy(synthetic_dataset, prediction_type="sample")
    batch = pre(training_batch(synthetic_dataset, policy, indices=INDICES))
    dropped = torch.tensor([_frame(i) >= LENGTH - 7 for i in INDICES])
    pose_model = policy.model.pose_model
    pose_model.scale_batches_seen.fill_(pose_model.scale_fit_batches)  # scales frozen: calls comparable
    pose_model.rotation_reference_code.fill_(1)  # and "auto"'s choice made ("hold")

    def losses(b):
        torch.manual_seed(7)
        return policy.model.compute_loss(b)[1]

    base = losses(batch)
    changed = dict(batch)
    changed[ACTION] = batch[ACTION].clone()
    changed[ACTION][dropped] += 0.5  # a dropped sample's actions must not reach the action loss
    assert losses(changed)["action_loss"] == pytest.approx(base["action_loss"], rel=1e-6)
    kept = dict(batch)
    kept[ACTION] = batch[ACTION].clone()
    kept[ACTION][~dropped] += 0.5
    assert losses(kept)["action_loss"] != pytest.approx(base["action_loss"], rel=1e-3)

    # The last frames' futures reach the pose loss (the first valid future of frame 20 is frame 21).
    from lerobot_affordtraj.constants import OBS_OBJECT_POSE_TRAJECTORY

    moved = dict(batch)
    moved[OBS_OBJECT_POSE_TRAJECTORY] = batch[OBS_OBJECT_POSE_TRAJECTORY].clone()
    moved[OBS_OBJECT_POSE_TRAJECTORY][3, -1, :3, :3] += 1.0  # frame 20, k = 1..3 (frames 21-23)
    assert losses(moved)["pose_loss"] != pytest.approx(base["pose_loss"], rel=1e-3)
    # ... but a future past the end (frame 23, k = 1 is frame 24) does not.
    padded = dict(batch)
    padded[OBS_OBJECT_POSE_TRAJECTORY] = batch[OBS_OBJECT_POSE_TRAJECTORY].clone()
    padded[OBS_OBJECT_POSE_TRAJECTORY][4, -1, :, 0] += 0.1
    assert losses(padded)["pose_loss"] == pytest.approx(base["pose_loss"], rel=1e-6)
