"""AffordTrajPolicy: training loss, action chunking, history, reset, bad input, every conditioning."""

import pytest
import torch

from lerobot_affordtraj.configuration_affordtraj import CONDITIONING_MODES
from lerobot_affordtraj.constants import OBS_CONTACT_POINT, OBS_POINTCLOUD, OBS_STATE

from .helpers import frame_observation, make_tiny_policy, training_batch


@pytest.mark.parametrize("conditioning", sorted(CONDITIONING_MODES))
@pytest.mark.parametrize("prediction_type", ["epsilon", "sample"])
def test_forward_and_backward_each_conditioning(synthetic_dataset, conditioning, prediction_type):
    policy, pre, _ = make_tiny_policy(
        synthetic_dataset, conditioning=conditioning, prediction_type=prediction_type
    )
    batch = pre(training_batch(synthetic_dataset, policy))
    assert batch[OBS_POINTCLOUD].shape == (4, 2, 64, 6)
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss) and info["loss"] == pytest.approx(loss.item())
    loss.backward()
    grads = [p.grad for p in policy.parameters() if p.requires_grad]
    assert all(g is not None for g in grads), "every parameter of the chosen conditioning must get a gradient"
    spec = CONDITIONING_MODES[conditioning]
    assert (policy.model.static_affordance_encoder is not None) == (spec.static_key is not None)
    assert (policy.model.trajectory_encoder is not None) == (spec.trajectory is not None)
    assert (policy.model.pose_model is not None) == spec.has_pose_model
    assert ("pose_loss" in info) == spec.has_pose_model


def test_training_reduces_both_losses(synthetic_dataset):
    torch.manual_seed(0)
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    batch = pre(training_batch(synthetic_dataset, policy))
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)

    def mean_losses():
        torch.manual_seed(123)
        with torch.no_grad():
            infos = [policy.forward(batch)[1] for _ in range(8)]
        return {k: sum(i[k] for i in infos) / 8 for k in ("action_loss", "pose_loss")}

    before = mean_losses()
    for _ in range(150):
        opt.zero_grad()
        policy.forward(batch)[0].backward()
        opt.step()
    after = mean_losses()
    print(f"losses before {before} after 150 steps {after}")
    assert after["action_loss"] < 0.7 * before["action_loss"]
    assert after["pose_loss"] < before["pose_loss"]  # learning the poses properly: test_pose_trajectory.py


def test_select_action_chunks_16_predicted_8_executed(synthetic_dataset, monkeypatch):
    policy, pre, post = make_tiny_policy(synthetic_dataset)
    assert (policy.config.horizon, policy.config.n_action_steps) == (16, 8)
    calls = []
    original = policy.model.conditional_sample

    def counting(*args, **kwargs):
        out = original(*args, **kwargs)
        calls.append(out.shape)
        return out

    monkeypatch.setattr(policy.model, "conditional_sample", counting)
    policy.reset()
    actions = []
    for i in range(17):
        actions.append(post(policy.select_action(pre(frame_observation(synthetic_dataset, i)))))
    assert [tuple(s) for s in calls] == [(1, 16, 4)] * 3  # steps 0, 8 and 16
    assert all(a.shape == (1, 4) for a in actions)
    # History: the queue holds exactly n_obs_steps observations of the keys the model uses.
    assert set(policy._queues) == {*policy.input_keys, "action"}
    assert all(len(policy._queues[k]) == 2 for k in policy.input_keys)


def test_select_action_and_trajectory_returns_the_chunks_tau(synthetic_dataset):
    """The trajectory comes back with the action (no side channel): one tau per chunk, the same actions as
    `select_action` under the same seed, and None for a conditioning without a trajectory."""
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    frames = [pre(frame_observation(synthetic_dataset, i)) for i in range(10)]
    torch.manual_seed(0)
    plain = [policy.select_action(f) for f in frames]
    policy.reset()
    torch.manual_seed(0)
    traced = [policy.select_action_and_trajectory(f) for f in frames]
    for a, (b, tau) in zip(plain, traced, strict=True):
        torch.testing.assert_close(a, b, atol=0, rtol=0)
        assert tau.shape == (1, policy.config.affordance_horizon, 3) and torch.isfinite(tau).all()
    assert all(traced[i][1] is traced[0][1] for i in range(8)) and traced[8][1] is not traced[0][1]
    dp3, pre3, _ = make_tiny_policy(synthetic_dataset, conditioning="dp3")
    assert dp3.select_action_and_trajectory(pre3(frame_observation(synthetic_dataset, 0)))[1] is None


def test_predict_action_chunk_and_reset(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = pre(frame_observation(synthetic_dataset, 3))
    chunk = policy.predict_action_chunk(obs)
    assert chunk.shape == (1, 8, 4)
    policy.reset()
    assert all(len(q) == 0 for q in policy._queues.values())


def test_select_action_does_not_mutate_input(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = pre(frame_observation(synthetic_dataset, 3))
    keys = set(obs)
    policy.select_action(obs)
    assert set(obs) == keys


def test_nan_point_cloud_at_inference_names_key_and_fix(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 0)
    obs[OBS_POINTCLOUD][5, 1] = float("nan")
    with pytest.raises(ValueError, match=r"'observation\.pointcloud' contains 1 NaN.*prepare_point_cloud"):
        policy.select_action(pre(obs))


def test_wrong_point_cloud_shape_names_key_and_fix(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 0)
    obs[OBS_POINTCLOUD] = obs[OBS_POINTCLOUD][:50]
    with pytest.raises(
        ValueError, match=r"'observation\.pointcloud' has shape \(1, 50, 6\), expected \(B, 64, 6\)"
    ):
        policy.select_action(pre(obs))


@pytest.mark.parametrize(
    "change, match",
    [
        (
            lambda b: b.update({OBS_STATE: b[OBS_STATE][..., :2]}),
            r"'observation\.state' has shape \(1, 2\).*4-value state",
        ),
        (
            lambda b: b.update({OBS_STATE: b[OBS_STATE].double()}),
            r"'observation\.state' is torch\.float64.*float32",
        ),
        (
            lambda b: b.update({OBS_POINTCLOUD: b[OBS_POINTCLOUD].expand(2, -1, -1)}),
            "disagree on the batch size",
        ),
        (
            lambda b: b.update({OBS_POINTCLOUD: b[OBS_POINTCLOUD][..., :3]}),
            r"'observation\.pointcloud' has shape \(1, 64, 3\)",
        ),
    ],
)
def test_bad_inference_inputs_name_the_key(synthetic_dataset, change, match):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    batch = pre(frame_observation(synthetic_dataset, 0))
    change(batch)
    with pytest.raises(ValueError, match=match):
        policy.select_action(batch)


def test_missing_input_at_inference_names_key(synthetic_dataset):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    obs = frame_observation(synthetic_dataset, 0)
    batch = pre(obs)
    del batch[OBS_CONTACT_POINT]
    with pytest.raises(ValueError, match=r"needs 'observation\.contact_point'"):
        policy.select_action(batch)
    # Through the preprocessor the anchor step tries to make it, and says what is missing for that.
    del obs[OBS_CONTACT_POINT]
    with pytest.raises(ValueError, match="memory is empty.*affordtraj-build-memory"):
        pre({**obs, "task": "reach"})


def test_dataset_lacking_required_feature_names_key_and_fix(synthetic_dataset):
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
    from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

    from .helpers import TINY

    features = dataset_to_policy_features(synthetic_dataset.meta.features)
    cfg = AffordTrajConfig(**TINY, conditioning="full")
    cfg.output_features = {"action": features.pop("action")}
    cfg.input_features = {k: v for k, v in features.items() if k != OBS_CONTACT_POINT}
    with pytest.raises(
        ValueError, match=r"needs the input feature 'observation\.contact_point'.*--policy\.conditioning=dp3"
    ):
        AffordTrajPolicy(cfg)


def test_num_points_mismatch_names_fix(synthetic_dataset):
    with pytest.raises(ValueError, match=r"has 64 points but `policy\.num_points` is 512"):
        make_tiny_policy(synthetic_dataset, num_points=512)


def test_affordance_trajectory_is_propagated_from_ground_truth_in_training(synthetic_dataset):
    """Training: tau = T_{t+k} c~ from the dataset's future poses equals the dataset's own tau label."""
    from lerobot_affordtraj.constants import OBS_AFFORDANCE_TRAJECTORY

    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    batch = pre(training_batch(synthetic_dataset, policy))
    policy.train()
    torch.testing.assert_close(
        policy.model.trajectory(batch), batch[OBS_AFFORDANCE_TRAJECTORY][:, -1], atol=1e-5, rtol=0
    )


def test_inference_trajectory_comes_from_the_pose_model_deterministically(synthetic_dataset, monkeypatch):
    policy, pre, _ = make_tiny_policy(synthetic_dataset)
    batch = pre(training_batch(synthetic_dataset, policy))
    calls = []
    original = policy.model.pose_model.sample
    monkeypatch.setattr(
        policy.model.pose_model, "sample", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    policy.eval()
    a, b = policy.model.trajectory(batch), policy.model.trajectory(batch)
    assert len(calls) == 2 and torch.equal(a, b) and a.shape == (4, 4, 3)


@pytest.mark.parametrize("source", ["noised", "predicted"])
def test_training_on_noised_or_predicted_poses(synthetic_dataset, source, monkeypatch):
    from lerobot_affordtraj.constants import OBS_AFFORDANCE_TRAJECTORY

    policy, pre, _ = make_tiny_policy(synthetic_dataset, trajectory_training_source=source)
    batch = pre(training_batch(synthetic_dataset, policy))
    calls = []
    original = policy.model.pose_model.sample
    monkeypatch.setattr(
        policy.model.pose_model, "sample", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    policy.train()
    tau = policy.model.trajectory(batch)
    gt = batch[OBS_AFFORDANCE_TRAJECTORY][:, -1]
    assert not torch.allclose(tau, gt, atol=1e-4)
    assert bool(calls) == (source == "predicted")
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss)


def test_pose_model_options_sample_and_state_velocity(synthetic_dataset, tmp_path):
    """`pose_prediction_type="sample"` and `pose_condition_on_state_velocity` train, fit the velocity's
    scale on the first batches, survive save/load, and give the same deterministic tau after loading."""
    from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

    policy, pre, _ = make_tiny_policy(
        synthetic_dataset, pose_prediction_type="sample", pose_condition_on_state_velocity=True
    )
    pose_model = policy.model.pose_model
    assert pose_model.delta_cond_dim == synthetic_dataset.meta.features[OBS_STATE]["shape"][0]
    batch = pre(training_batch(synthetic_dataset, policy))
    loss, info = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and "pose_loss" in info
    assert not torch.equal(pose_model.delta_scale, torch.ones_like(pose_model.delta_scale))
    policy.eval()
    poses = policy.model.predict_future_poses(batch)
    policy.save_pretrained(tmp_path)
    loaded = AffordTrajPolicy.from_pretrained(tmp_path, strict=True).eval()
    assert loaded.config.pose_condition_on_state_velocity and loaded.config.pose_prediction_type == "sample"
    torch.testing.assert_close(loaded.model.predict_future_poses(batch), poses)


def test_pose_model_trains_at_its_own_learning_rate(synthetic_dataset):
    """`pose_optimizer_lr` puts the pose model's parameters in a second group of LeRobot's optimizer (same
    schedule); None, or a method without a pose model, keeps one group at `optimizer_lr`."""
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.optim.factory import make_optimizer_and_scheduler

    def groups(**overrides):
        policy, _, _ = make_tiny_policy(synthetic_dataset, **overrides)
        cfg = TrainPipelineConfig(dataset=None, policy=policy.config, steps=100)
        cfg.optimizer, cfg.scheduler = (
            policy.config.get_optimizer_preset(),
            policy.config.get_scheduler_preset(),
        )
        optimizer, _ = make_optimizer_and_scheduler(cfg, policy)
        return policy, optimizer.param_groups

    policy, (action, pose) = groups(pose_optimizer_lr=1e-3, optimizer_lr=1e-4)
    assert (action["initial_lr"], pose["initial_lr"]) == (1e-4, 1e-3)
    assert {id(p) for p in pose["params"]} == {id(p) for p in policy.model.pose_model.parameters()}
    assert len(action["params"]) + len(pose["params"]) == len(list(policy.parameters()))
    assert len(groups(pose_optimizer_lr=None)[1]) == 1
    assert len(groups(conditioning="dp3")[1]) == 1
    with pytest.raises(ValueError, match="pose_optimizer_lr"):
        make_tiny_policy(synthetic_dataset, pose_optimizer_lr=0.0)
