"""AffordTrajPolicy: a thin LeRobot `PreTrainedPolicy` (queues, chunking, checks) over `AffordTrajModel`.

`AffordTrajModel` is a pure `nn.Module`: a DP3 point-cloud diffusion policy whose FiLM conditioning is
[point feature, state feature, static affordance feature, trajectory feature] for each observation
step, flattened over the `n_obs_steps` steps. Which affordance features exist is set by
`config.conditioning` (dp3 / center / contact / traj / spot / afforddp / full).
"""

from collections import deque

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.policies.utils import populate_queues
from torch import Tensor, nn

from .configuration_affordtraj import LEGACY_FIELD_VALUES, AffordTrajConfig
from .constants import (
    ACTION,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_GRIPPER_POINT,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_STATE_POINTS,
    OBS_TARGET_POSE,
    POSE_DIM,
)
from .geometry.se3 import perturb_poses, pose_apply, pose_compose, pose_in_frame, pose_inverse, propagate
from .nn.encoders import AffordTrajPointCloudEncoder, AffordTrajTrajectoryEncoder, make_mlp
from .nn.pose_trajectory import RESIDUAL_DIM, PoseTrajectoryDiffusion
from .nn.unet import UnetSpec, make_conditional_unet


def make_noise_scheduler(config: AffordTrajConfig):
    """diffusers' DDIM scheduler (training noise and inference sampling share one schedule)."""
    from diffusers.schedulers.scheduling_ddim import DDIMScheduler

    return DDIMScheduler(
        num_train_timesteps=config.num_train_timesteps,
        beta_start=config.beta_start,
        beta_end=config.beta_end,
        beta_schedule=config.beta_schedule,
        clip_sample=config.clip_sample,
        clip_sample_range=config.clip_sample_range,
        prediction_type=config.prediction_type,
    )


class AffordTrajPolicy(PreTrainedPolicy):
    """AffordTrajDP (and its baselines, by `config.conditioning`) as a LeRobot policy."""

    config_class = AffordTrajConfig
    name = "affordtraj"

    def __init__(self, config: AffordTrajConfig, dataset_stats=None, **kwargs):
        """
        Args:
            config: Policy configuration; its `input_features` must already be set (LeRobot's
                `make_policy` does this from the dataset or env).
            dataset_stats: The dataset statistics LeRobot's factory passes. Normalization lives in the
                processors; the pose model takes from them only the size of the normalized unit in
                metres (for its history-noise augmentation, given in mm; kept in the checkpoint).
        """
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = AffordTrajModel(config)
        if self.model.pose_model is not None and dataset_stats and OBS_POINTCLOUD in dataset_stats:
            from .processors.geometry_normalizer import AffordTrajGeometryNormalizerStep

            geometry = AffordTrajGeometryNormalizerStep.from_stats(config.input_features, dataset_stats)
            self.model.pose_model.metres_per_unit.fill_(float(geometry.xyz_centre_and_scale()[1]))
        self.reset()

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config=None, **kwargs):
        """LeRobot's loader, after `checkpoint_files.check_checkpoint_dir` has checked a local directory: a
        missing directory, a malformed `config.json`, another policy type or a truncated safetensors file is
        reported by its path instead of as a Hub lookup or a raw library error. A field the checkpoint's
        `config.json` predates gets the value it was trained with (`LEGACY_FIELD_VALUES`), also over a
        `config` parsed with today's defaults (`lerobot-eval --policy.path` parses before loading)."""
        from lerobot.configs import PreTrainedConfig

        from .checkpoint_files import HUB_KWARGS, check_checkpoint_dir, saved_config_fields

        check_checkpoint_dir(pretrained_name_or_path, need_config=config is None)
        hub = {k: v for k, v in kwargs.items() if k in HUB_KWARGS}
        if config is None:
            config = PreTrainedConfig.from_pretrained(pretrained_name_or_path, **hub)
        # Fields the checkpoint predates take the values it was trained with, not today's defaults.
        saved = saved_config_fields(pretrained_name_or_path, **hub)
        for name, value in LEGACY_FIELD_VALUES.items():
            if name not in saved:
                setattr(config, name, value)
        policy = super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)
        pose_model = policy.model.pose_model
        if pose_model is not None:  # the weights know how their pose model was trained (older checkpoints)
            policy.config.pose_rotation_reference = pose_model.rotation_reference
            policy.config.pose_prediction_type = pose_model.prediction_type
        return policy

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """LeRobot's card hook (`push_model_to_hub`): our card (`model_card.py`) instead of the generic one,
        so a pushed checkpoint says how to install the plugin that loads it and what it was trained on."""
        from .model_card import build_model_card

        card = build_model_card(self.config, dataset_repo_id, license=license, tags=tags, train_cfg=cfg)
        card.validate()  # the Hub's metadata validator, as LeRobot's own hook does (a request to the Hub)
        return card

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The observation keys the model reads (and keeps a history of)."""
        return tuple(self.config.required_inputs())

    def get_optim_params(self):
        """All parameters at `optimizer_lr`; with a pose model and `pose_optimizer_lr` set, the pose model's
        in a second group at that rate (same optimizer, same schedule)."""
        pose_model, lr = self.model.pose_model, self.config.pose_optimizer_lr
        if pose_model is None or lr is None or lr == self.config.optimizer_lr:
            return self.model.parameters()
        pose_ids = {id(p) for p in pose_model.parameters()}
        return [
            {"params": [p for p in self.model.parameters() if id(p) not in pose_ids]},
            {"params": list(pose_model.parameters()), "lr": lr},
        ]

    def reset(self):
        """Clear the observation history and the queued actions (call at every episode start)."""
        self._queues = {key: deque(maxlen=self.config.n_obs_steps) for key in self.input_keys}
        self._queues[ACTION] = deque(maxlen=self.config.n_action_steps)
        self._chunk_trajectory: Tensor | None = None

    def _push_observation(self, batch: dict[str, Tensor]) -> None:
        check_inputs(self.config, batch, time_dim=False)
        populate_queues(self._queues, {key: batch[key] for key in self.input_keys})

    def _predict_from_history(self, noise: Tensor | None) -> tuple[Tensor, Tensor | None]:
        stacked = {key: torch.stack(list(self._queues[key]), dim=1) for key in self.input_keys}
        return self.model.generate_actions_and_trajectory(stacked, noise=noise)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """Add one observation to the history and predict the next `n_action_steps` actions.

        Args:
            batch: Normalized observation of one time step, each key (B, ...), e.g.
                "observation.pointcloud" (B, N, 6), "observation.state" (B, S).
            noise: Optional initial diffusion noise (B, horizon, A), for reproducible samples.
        Returns:
            (B, n_action_steps, A) normalized actions.
        """
        self.eval()
        self._push_observation(batch)
        return self._predict_from_history(noise)[0]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """Return the next action (B, A), predicting a new chunk of `n_action_steps` when the queue is empty.

        The model samples `horizon` actions from the last `n_obs_steps` observations and the first
        `n_action_steps` of them (starting at the current step) are executed before it samples again.
        """
        return self.select_action_and_trajectory(batch, noise)[0]

    @torch.no_grad()
    def select_action_and_trajectory(
        self, batch: dict[str, Tensor], noise: Tensor | None = None
    ) -> tuple[Tensor, Tensor | None]:
        """`select_action`, with the trajectory the current chunk was sampled from: (B, H, 3) tau in
        normalized point-cloud coordinates (the geometry step's `unnormalize_points` gives metres), or None
        for conditionings without one. For pictures and logs (`affordtraj-show`)."""
        self.eval()
        self._push_observation(batch)
        if len(self._queues[ACTION]) == 0:
            actions, self._chunk_trajectory = self._predict_from_history(noise)
            self._queues[ACTION].extend(actions.transpose(0, 1))
        return self._queues[ACTION].popleft(), self._chunk_trajectory

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Training loss on a batch with time dims: obs (B, n_obs_steps, ...), action (B, horizon, A)."""
        check_inputs(self.config, batch, time_dim=True)
        loss, info = self.model.compute_loss(batch)
        return loss, {"loss": loss.item(), **info}


def check_inputs(config: AffordTrajConfig, batch: dict[str, Tensor], time_dim: bool) -> None:
    """Raise a ValueError naming the key and the fix for a missing, misshapen or non-finite input.

    Args:
        time_dim: True for training batches (B, n_obs_steps, ...), False for one step (B, ...).
    """
    lead = 2 if time_dim else 1
    lead_text = "(B, n_obs_steps, " if time_dim else "(B, "
    required = config.required_inputs(training=time_dim)
    state_ft = (config.input_features or {}).get(OBS_STATE)
    if state_ft is not None:
        required[OBS_STATE] = tuple(state_ft.shape)
    batch_sizes = {}
    for key, expected in required.items():
        if key not in batch:
            raise ValueError(
                f"The `affordtraj` policy (conditioning={config.conditioning!r}) needs '{key}' in its input, "
                f"but got only {sorted(k for k in batch if k.startswith('observation.'))}. Run the policy's "
                "preprocessor (make_pre_post_processors) on observations that include it."
            )
        value = batch[key]
        if not torch.is_tensor(value) or value.dtype != torch.float32:
            got = value.dtype if torch.is_tensor(value) else type(value).__name__
            raise ValueError(
                f"'{key}' is {got}; the policy computes in float32: pass float32 tensors (e.g. `.float()`), "
                "as the policy's preprocessor does for dataset and env observations."
            )
        shape = tuple(value.shape)
        ok = len(shape) == lead + len(expected) and all(
            e is None or s == e for s, e in zip(shape[lead:], expected, strict=True)
        )
        if not ok:
            want = lead_text + ", ".join("*" if e is None else str(e) for e in expected) + ")"
            hint = (
                " Point clouds must be resampled to exactly num_points rows with "
                "`lerobot_affordtraj.geometry.pointcloud.prepare_point_cloud`."
                if key == OBS_POINTCLOUD
                else ""
            )
            if key == OBS_STATE and state_ft is not None:
                hint = f" The policy was configured with the dataset's {state_ft.shape[0]}-value state."
            raise ValueError(f"'{key}' has shape {shape}, expected {want}.{hint}")
        batch_sizes[key] = shape[0]
        if not torch.isfinite(value).all():
            bad = int((~torch.isfinite(value)).sum())
            hint = (
                " Drop invalid points (NaN depth, missing returns) with "
                "`lerobot_affordtraj.geometry.pointcloud.prepare_point_cloud` before calling the policy."
                if key == OBS_POINTCLOUD
                else " Fix the sensor/perception step that produces it."
            )
            raise ValueError(f"'{key}' contains {bad} NaN/inf values.{hint}")
    if len(set(batch_sizes.values())) > 1:
        raise ValueError(f"the inputs disagree on the batch size: {batch_sizes}; every key needs the same B.")


class AffordTrajModel(nn.Module):
    """Observation encoders + FiLM-conditioned 1D U-Net denoiser + DDIM (pure torch, no LeRobot plumbing)."""

    def __init__(self, config: AffordTrajConfig):
        super().__init__()
        self.config = config
        spec = config.conditioning_spec
        state_dim = config.input_features[OBS_STATE].shape[0]
        action_dim = config.action_feature.shape[0]

        pc_in = 6 if config.pointcloud_use_rgb else 3
        self.pointcloud_encoder = AffordTrajPointCloudEncoder(
            pc_in, tuple(config.pointcloud_encoder_dims), config.pointcloud_feature_dim
        )
        self.state_encoder = make_mlp(state_dim, tuple(config.state_mlp_dims))
        per_step = config.pointcloud_feature_dim + config.state_mlp_dims[-1]

        self.static_affordance_encoder = None
        if spec.static_key is not None:
            self.static_affordance_encoder = make_mlp(
                3, (config.static_affordance_hidden_dim, config.static_affordance_feature_dim)
            )
            per_step += config.static_affordance_feature_dim

        self.trajectory_encoder = None
        self.pose_model = None
        traj_dim = 0
        if spec.has_pose_model:
            self.pose_model = PoseTrajectoryDiffusion(
                history=config.n_obs_steps,
                horizon=config.affordance_horizon,
                denoiser=config.pose_denoiser,
                rotation_reference=config.pose_rotation_reference,
                prediction_type=config.pose_prediction_type,
                down_dims=tuple(config.pose_down_dims),
                step_embed_dim=config.pose_step_embed_dim,
                kernel_size=config.kernel_size,
                n_groups=config.n_groups,
                mlp_hidden_dim=config.pose_mlp_hidden_dim,
                mlp_num_blocks=config.pose_mlp_num_blocks,
                extra_cond_dim=(config.n_obs_steps * state_dim + POSE_DIM)
                if config.pose_condition_on_state
                else 0,
                delta_cond_dim=state_dim if config.pose_condition_on_state_velocity else 0,
                velocity_divisor=config.pose_velocity_divisor,
                num_train_timesteps=config.num_train_timesteps,
                num_inference_steps=config.pose_num_inference_steps,
                beta_schedule=config.beta_schedule,
                beta_start=config.beta_start,
                beta_end=config.beta_end,
                clip_sample_range=config.pose_clip_sample_range,
                scale_fit_batches=config.pose_scale_fit_batches,
                history_noise_mm=config.pose_history_noise_mm,
                history_noise_deg=config.pose_history_noise_deg,
                history_noise_prob=config.pose_history_noise_prob,
                exact_history_scale=config.pose_exact_history_scale,
            )
        if spec.trajectory is not None:
            self.trajectory_encoder = AffordTrajTrajectoryEncoder(
                in_dim=spec.trajectory_dim,
                length=config.affordance_horizon,
                d_model=config.trajectory_d_model,
                num_layers=config.trajectory_num_layers,
                num_heads=config.trajectory_num_heads,
                ff_dim=config.trajectory_ff_dim,
                dropout=config.trajectory_dropout,
            )
            traj_dim = config.trajectory_d_model

        # Per-step features for each observation step, plus one trajectory feature for the current step.
        self.global_cond_dim = per_step * config.n_obs_steps + traj_dim
        self.unet = make_conditional_unet(
            UnetSpec(
                input_dim=action_dim,
                down_dims=tuple(config.down_dims),
                kernel_size=config.kernel_size,
                n_groups=config.n_groups,
                diffusion_step_embed_dim=config.diffusion_step_embed_dim,
                use_film_scale_modulation=config.use_film_scale_modulation,
            ),
            global_cond_dim=self.global_cond_dim,
        )
        self.noise_scheduler = make_noise_scheduler(config)

    def encode_observations(self, batch: dict[str, Tensor], trajectory: Tensor | None = None) -> Tensor:
        """Global conditioning (B, global_cond_dim) from normalized observations with time dims.

        Args:
            batch: "observation.pointcloud" (B, T, N, 6), "observation.state" (B, T, S), per
                conditioning "…contact_point"/"…object_center" (B, T, 3), "…object_pose" and
                "…target_pose" (B, T, 7), in training "…object_pose_trajectory" (B, T, H, 7); AffordDP
                "…initial_object_pose" (B, T, 7) and "…affordance_trajectory" (B, T, H, 3).
            trajectory: The conditioning trajectory (B, H, D) when the caller already has it
                (`generate_actions_and_trajectory`); None computes it (`trajectory`).
        """
        points = batch[OBS_POINTCLOUD]
        b = points.shape[0]
        if not self.config.pointcloud_use_rgb:
            points = points[..., :3]
        # (B, 3) the origin of the action model's point inputs: the gripper now, or the point-cloud frame's.
        origin = self.point_origin(batch)
        if origin is not None:
            points = torch.cat([points[..., :3] - origin[:, None, None], points[..., 3:]], dim=-1)
        features = [
            self.pointcloud_encoder(points.flatten(0, 1)),
            self.state_encoder(self.state_input(batch, origin).flatten(0, 1)),
        ]
        if self.static_affordance_encoder is not None:
            static = self.static_point(batch)
            if origin is not None:
                static = static - origin[:, None]
            features.append(self.static_affordance_encoder(static.flatten(0, 1)))
        # (B*T, D) rows are ordered (b, t): one row per batch element holds its T steps in order.
        cond = torch.cat(features, dim=-1).reshape(b, -1)
        if self.trajectory_encoder is not None:
            trajectory = self.trajectory(batch) if trajectory is None else trajectory
            if origin is not None and self.config.conditioning_spec.trajectory != "pose":
                trajectory = trajectory - origin[:, None]  # points (tau, replay); SPOT's poses stay
            cond = torch.cat([cond, self.trajectory_encoder(trajectory)], dim=-1)
        return cond

    def state_input(self, batch: dict[str, Tensor], origin: Tensor | None) -> Tensor:
        """(B, T, S) what the state MLP reads: the normalized state, where `gripper_state_points` names points
        in it their offsets from the gripper (normalized cloud units) instead."""
        state = batch[OBS_STATE]
        indices = self.config.gripper_state_points
        if origin is None or not indices:
            return state
        offsets = batch[OBS_STATE_POINTS] - origin[:, None, None]  # (B, T, K, 3)
        parts, last = [], 0
        for k, i in enumerate(indices):
            parts += [state[..., last:i], offsets[..., k, :]]
            last = i + 3
        return torch.cat([*parts, state[..., last:]], dim=-1)

    def point_origin(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B, 3) the gripper's current position (normalized) with `pointcloud_frame="gripper"`, else None.

        One origin per sample, the current step's, for every observation step and the trajectory: the
        cloud's motion between the steps stays visible."""
        if self.config.pointcloud_frame != "gripper":
            return None
        return batch[OBS_GRIPPER_POINT][:, -1]

    def static_point(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, T, 3) the static affordance point: as observed, or (`static_held`, AffordDP) held where it
        was at the episode's first frame, T_0 T_t^-1 p_t (the same in training and at inference)."""
        spec = self.config.conditioning_spec
        point = batch[spec.static_key]
        if not spec.static_held:
            return point
        in_object = pose_apply(pose_inverse(batch[OBS_OBJECT_POSE]), point)
        return pose_apply(batch[OBS_INITIAL_OBJECT_POSE], in_object)

    def pose_history(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """(frame (B, 7), history (B, T, 7)): the target frame now and the object poses in it
        (eq:src_in_tgt)."""
        frame = batch[OBS_TARGET_POSE][:, -1]
        return frame, pose_in_frame(frame.unsqueeze(1), batch[OBS_OBJECT_POSE])

    def pose_extra_condition(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B, T * S + 7) robot-state history and current object pose, when `pose_condition_on_state`."""
        if not self.config.pose_condition_on_state:
            return None
        return torch.cat([batch[OBS_STATE].flatten(1), batch[OBS_OBJECT_POSE][:, -1]], dim=-1)

    def pose_delta_condition(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B, S) the normalized robot state's last increment (the gripper's velocity, which the object
        follows once touched), when `pose_condition_on_state_velocity`."""
        if not self.config.pose_condition_on_state_velocity:
            return None
        state = batch[OBS_STATE]
        return state[:, -1] - state[:, -2]

    def predict_future_poses(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, H, 7) future object poses T_{t+1..t+H} from the pose model, in the point-cloud frame.

        The initial DDIM noise is fixed (`pose_initial_noise`), so the result is a deterministic function
        of the observations (the history in `batch`, time dims (B, n_obs_steps, ...)).
        """
        frame, history = self.pose_history(batch)
        shape = (history.shape[0], self.config.affordance_horizon, RESIDUAL_DIM)
        if self.config.pose_initial_noise == "zero":
            noise = torch.zeros(shape)
        else:
            noise = torch.randn(
                shape, generator=torch.Generator(device="cpu").manual_seed(self.config.pose_noise_seed)
            )
        sample = self.pose_model.sample(
            history,
            noise=noise,
            extra_cond=self.pose_extra_condition(batch),
            noisy_history=self.config.pose_tracked_history,
            delta_cond=self.pose_delta_condition(batch),
        )
        return pose_compose(frame.unsqueeze(1), sample)

    def future_poses(self, batch: dict[str, Tensor]) -> Tensor:
        """(B, H, 7) future object poses T_{t+1..t+H} in the point-cloud frame.

        From the pose model in eval mode; in training from the dataset's ground truth, noised or
        predicted as `config.trajectory_training_source` says.
        """
        source = self.config.trajectory_training_source if self.training else "predicted"
        if source == "predicted":
            return self.predict_future_poses(batch)
        future = batch[OBS_OBJECT_POSE_TRAJECTORY][:, -1]
        if source == "noised":
            future = perturb_poses(
                future, self.config.trajectory_noise_translation, self.config.trajectory_noise_rotation_deg
            )
        return future

    def trajectory(self, batch: dict[str, Tensor]) -> Tensor:
        """The trajectory the trajectory encoder sees: poses (B, H, 7) or tau (B, H, 3)."""
        if self.config.conditioning_spec.trajectory == "replay":
            return batch[OBS_AFFORDANCE_TRAJECTORY][:, -1]
        future = self.future_poses(batch)
        if self.config.conditioning_spec.trajectory == "pose":
            return future
        # The anchor (contact point, or the centre for +Traj) is fixed on the object: carry it from the
        # current pose to each future one.
        anchor = batch[self.config.conditioning_spec.anchor_key][:, -1]
        return propagate(future, pose_apply(pose_inverse(batch[OBS_OBJECT_POSE][:, -1]), anchor))

    def conditional_sample(
        self, global_cond: Tensor, noise: Tensor | None = None, generator: torch.Generator | None = None
    ) -> Tensor:
        """DDIM sampling of a normalized action sequence (B, horizon, A) given (B, global_cond_dim)."""
        action_dim = self.config.action_feature.shape[0]
        shape = (global_cond.shape[0], self.config.horizon, action_dim)
        if noise is None:
            sample = torch.randn(
                shape, device=global_cond.device, dtype=global_cond.dtype, generator=generator
            )
        else:
            if tuple(noise.shape) != shape:
                raise ValueError(f"`noise` has shape {tuple(noise.shape)}, expected {shape}.")
            sample = noise.to(device=global_cond.device, dtype=global_cond.dtype)
        self.noise_scheduler.set_timesteps(self.config.num_inference_steps)
        for t in self.noise_scheduler.timesteps:
            timestep = torch.full((shape[0],), int(t), dtype=torch.long, device=sample.device)
            model_output = self.unet(sample, timestep, global_cond=global_cond)
            sample = self.noise_scheduler.step(model_output, t, sample, generator=generator).prev_sample
        return sample

    def generate_actions(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        """(B, n_action_steps, A) normalized actions from observations with time dims (B, n_obs_steps,
        ...)."""
        return self.generate_actions_and_trajectory(batch, noise)[0]

    def generate_actions_and_trajectory(
        self, batch: dict[str, Tensor], noise: Tensor | None = None
    ) -> tuple[Tensor, Tensor | None]:
        """The actions of `generate_actions` and the trajectory they were conditioned on: (B, H, 3) tau
        (normalized point-cloud coordinates; (B, H, D) for other trajectory conditionings), None without
        one."""
        trajectory = self.trajectory(batch) if self.trajectory_encoder is not None else None
        actions = self.conditional_sample(self.encode_observations(batch, trajectory), noise=noise)
        start = self.config.n_obs_steps - 1
        return actions[:, start : start + self.config.n_action_steps], trajectory

    def compute_loss(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, float]]:
        """Denoising loss: MSE to the noise ("epsilon") or to the clean actions ("sample"), plus the
        weighted pose-trajectory loss (eq:traj_loss) when the conditioning uses a trajectory.

        Args:
            batch: observations (B, n_obs_steps, ...), "action" (B, horizon, A) and, if padding is
                masked, "action_is_pad" (B, horizon).
        """
        trajectory = batch[ACTION]
        if trajectory.shape[1] != self.config.horizon:
            raise ValueError(
                f"'{ACTION}' has {trajectory.shape[1]} steps, expected horizon={self.config.horizon}."
            )
        global_cond = self.encode_observations(batch)
        noise = torch.randn_like(trajectory)
        timesteps = torch.randint(
            0, self.config.num_train_timesteps, (trajectory.shape[0],), device=trajectory.device
        ).long()
        noisy = self.noise_scheduler.add_noise(trajectory, noise, timesteps)
        pred = self.unet(noisy, timesteps, global_cond=global_cond)
        target = noise if self.config.prediction_type == "epsilon" else trajectory
        loss = nn.functional.mse_loss(pred, target, reduction="none")
        if self.config.do_mask_loss_for_padding:
            loss = loss * (~_is_pad(batch, "do_mask_loss_for_padding")).unsqueeze(-1)
        keep = self.action_sample_mask(batch)
        if keep is None:
            action_loss = loss.mean()
        else:  # the mean over the samples LeRobot's sampler would have given the action model
            action_loss = (loss.mean(dim=(1, 2)) * keep).sum() / keep.sum().clamp_min(1)
        info = {"action_loss": action_loss.item()}
        if self.pose_model is None:
            return action_loss, info
        frame, history = self.pose_history(batch)
        future = pose_in_frame(frame.unsqueeze(1), batch[OBS_OBJECT_POSE_TRAJECTORY][:, -1])
        pose_loss = self.pose_model.compute_loss(
            history,
            future,
            future_mask=self.future_pose_mask(batch),
            extra_cond=self.pose_extra_condition(batch),
            repeats=self.config.pose_loss_repeats,
            delta_cond=self.pose_delta_condition(batch),
        )
        info["pose_loss"] = pose_loss.item()
        return action_loss + self.config.pose_loss_weight * pose_loss, info

    def action_sample_mask(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B,) float, 1 for samples the action loss uses: None when the sampler already dropped the
        last `action_drop_n_last_frames` start frames of each episode, else those are masked here.

        A start frame t is among an episode's last d frames iff frame t + d does not exist, i.e. the
        action at delta +d (position n_obs_steps - 1 + d of the action window) is padding.
        """
        d = self.config.action_drop_n_last_frames
        if self.config.drop_n_last_frames >= d:
            return None
        pad = _is_pad(batch, "the action-loss mask (drop_n_last_frames < action_drop_n_last_frames)")
        return (~pad[:, self.config.n_obs_steps - 1 + d]).to(batch[ACTION].dtype)

    def future_pose_mask(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B, H) bool, True where the future pose T_{t+k} exists (frame t + k is inside the episode).

        The dataset repeats the last pose past an episode's end; those entries are not real motion
        and are excluded from the pose loss. Read from `action_is_pad` (delta +k of the action window);
        None (all valid) for batches without it.
        """
        if "action_is_pad" not in batch:
            return None
        start = self.config.n_obs_steps
        return ~batch["action_is_pad"][:, start : start + self.config.affordance_horizon]


def _is_pad(batch: dict[str, Tensor], why: str) -> Tensor:
    if "action_is_pad" not in batch:
        raise ValueError(
            f"{why} needs 'action_is_pad' in the batch (LeRobotDataset adds it with delta timestamps)."
        )
    return batch["action_is_pad"]
