"""Configuration of the `affordtraj` policy (AffordTrajDP and its baselines as one policy)."""

from dataclasses import dataclass, field, fields

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.configs.types import PolicyFeature
from lerobot.optim import AdamConfig, DiffuserSchedulerConfig

from .constants import (
    DERIVED_KEYS,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_GRIPPER_POINT,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_CENTER,
    OBS_OBJECT_POSE,
    OBS_OBJECT_POSE_TRAJECTORY,
    OBS_POINTCLOUD,
    OBS_STATE,
    OBS_STATE_POINTS,
    OBS_TARGET_POSE,
    POINT_DIM,
    POLICY_TYPE,
    POSE_DIM,
)
from .processors.anchor_step import AnchorSettings

#: Architecture presets. A preset only fills fields left at ``None``; explicit values always win.
#: "paper" is the seed's "Implementation details"; "small" is sized for CPU training.
PRESETS: dict[str, dict] = {
    "paper": {"down_dims": (512, 1024, 2048), "diffusion_step_embed_dim": 128},
    "small": {"down_dims": (64, 128, 256), "diffusion_step_embed_dim": 64},
}


TRAJECTORY_SOURCES = ("ground_truth", "noised", "predicted")
#: Where the action model's point inputs are expressed (`pointcloud_frame`).
POINTCLOUD_FRAMES = ("world", "gripper")
POSE_DENOISERS = ("mlp", "unet")
POSE_ROTATION_REFERENCES = ("auto", "hold", "velocity")


@dataclass(frozen=True)
class ConditioningSpec:
    """What one conditioning mode feeds the action U-Net besides the point cloud and the state.

    Attributes:
        static_key: (3,) point encoded by the static-affordance MLP, or None.
        trajectory: None; "pose" for the future object poses T_{t+1..t+H} (H, 7); "affordance" for
            the propagated point tau = [T_{t+k} c~] (H, 3) — both from the pose-trajectory model at
            inference and from the dataset's future poses in training —; "replay" for the retrieved
            demo's contact trajectory (H, 3) as the anchor step replays it (AffordDP: no pose model; in
            training the dataset's `observation.affordance_trajectory`, the demo's own).
        anchor_key: (3,) point that "affordance" carries along the future poses (c~ = T_t^-1 of it).
        static_held: The static point is held where it was at the episode's first frame,
            T_0 T_t^-1 p_t (AffordDP's one-shot transfer), instead of following the tracked object.
    """

    static_key: str | None
    trajectory: str | None = None
    anchor_key: str | None = None
    static_held: bool = False

    def __post_init__(self):
        if (self.trajectory == "affordance") != (self.anchor_key is not None):
            raise ValueError("an 'affordance' trajectory needs an anchor_key, and only it has one.")
        if self.static_held and self.static_key is None:
            raise ValueError("static_held needs a static_key.")

    @property
    def trajectory_dim(self) -> int:
        return {None: 0, "pose": POSE_DIM, "affordance": 3, "replay": 3}[self.trajectory]

    @property
    def has_pose_model(self) -> bool:
        """Whether the trajectory comes from the policy's own pose-trajectory model."""
        return self.trajectory in ("pose", "affordance")


#: The paper's baselines and ablations as configurations of one policy.
CONDITIONING_MODES: dict[str, ConditioningSpec] = {
    # DP3: point cloud + state only.
    "dp3": ConditioningSpec(None),
    # +Center: the object centre point through the static-affordance MLP.
    "center": ConditioningSpec(OBS_OBJECT_CENTER),
    # +Contact (static contact, as in AffordDP without its replayed trajectory): the contact point.
    "contact": ConditioningSpec(OBS_CONTACT_POINT),
    # +Traj (the paper's DP3+Trajectory ablation): the object centre carried along the predicted poses,
    # no contact semantics.
    "traj": ConditioningSpec(None, "affordance", OBS_OBJECT_CENTER),
    # SPOT: the predicted future object poses themselves (in the target frame), no contact.
    "spot": ConditioningSpec(None, "pose"),
    # AffordDP: the contact point held at its first-frame position and the retrieved demo's contact
    # trajectory, transferred once at the first frame and replayed by episode step (fixed for the episode).
    "afforddp": ConditioningSpec(OBS_CONTACT_POINT, "replay", static_held=True),
    # AffordTrajDP: anchor contact point c and its propagation tau through the predicted poses.
    "full": ConditioningSpec(OBS_CONTACT_POINT, "affordance", OBS_CONTACT_POINT),
}
#: What the action model's U-Net predicts: the noise (the paper's equations) or the clean sequence (DP3).
PREDICTION_TYPES = ("epsilon", "sample")
#: Values of the fields added after the first released checkpoints, as those checkpoints were trained with.
#: A checkpoint whose `config.json` lacks a field gets this value when loaded, not today's default (which
#: may build another network: the state-velocity condition widens the pose denoiser's input).
LEGACY_FIELD_VALUES: dict[str, object] = {
    "pose_prediction_type": "epsilon",
    "pose_condition_on_state_velocity": False,
    "pose_loss_repeats": 4,
    "pose_optimizer_lr": None,
    "pose_exact_history_scale": False,
    "pose_rotation_reference": "velocity",
    "pointcloud_frame": "world",
    "gripper_state_index": None,
    "gripper_state_points": (),
}
#: The paper's name of each conditioning (tables, model cards).
METHOD_NAMES = {
    "dp3": "DP3",
    "center": "+Center",
    "contact": "+Contact",
    "traj": "+Traj",
    "spot": "SPOT",
    "afforddp": "AffordDP",
    "full": "AffordTrajDP",
}


@PreTrainedConfig.register_subclass(POLICY_TYPE)
@dataclass
class AffordTrajConfig(PreTrainedConfig):
    """Configuration class for AffordTrajPolicy.

    Defaults follow the AffordTrajDP paper's implementation details (action U-Net [512, 1024, 2048],
    128-dim step embedding, 2 observation steps, horizon 16, 8 executed actions, 100 training steps
    of a squared-cosine schedule, 10 DDIM steps). `--policy.preset=small` selects a CPU-sized U-Net.

    Inputs (dataset features; keys in `lerobot_affordtraj.constants`):
        - "observation.pointcloud" (N, 6) [x y z r g b] is required.
        - "observation.state" (S,) is required.
        - Depending on `conditioning`: "observation.contact_point" (3,), "observation.object_center"
          (3,); for "traj", "spot" and "full" also "observation.object_pose" (7,), "observation.target_pose"
          (7,) and, in training, "observation.object_pose_trajectory" (H, 7) (ground-truth future poses);
          for "afforddp" "observation.object_pose", "observation.initial_object_pose" (7,) and
          "observation.affordance_trajectory" (H, 3) (the dataset's in training, the anchor step's replay
          at inference).
        Other `observation.*` features of the dataset are ignored by the model.
    Output: "action" (A,).

    Args:
        n_obs_steps: Number of environment steps worth of observations passed to the policy (the
            current step and the ones before it).
        horizon: Number of actions predicted by one diffusion sample (must be a multiple of
            2 ** (len(down_dims) - 1), the U-Net's downsampling factor).
        n_action_steps: Number of predicted actions executed before the policy predicts again.
        normalization_mapping: Maps a FeatureType name to a NormalizationMode. Only `observation.state`
            and `action` go through LeRobot's normalizer with it; the point cloud and every
            geometric key are normalized together by the `affordtraj_geometry_normalizer` step (see
            `processor_affordtraj.py`), so contact points stay consistent with the cloud.
        drop_n_last_frames: Frames at the end of each episode that LeRobot's training sampler never
            uses as start frames. None (default): 0 when the policy has a pose model, whose loss needs
            every frame (objects often move in an episode's last frames), else
            `action_drop_n_last_frames`.
        action_drop_n_last_frames: Start frames at the end of each episode whose samples the *action*
            loss ignores (horizon - n_action_steps - n_obs_steps + 1 = 7, LeRobot's diffusion policy's
            `drop_n_last_frames`). Where the sampler keeps them, the action loss masks them itself (from
            `action_is_pad`), so the action model sees the same samples either way.
        preset: Architecture preset, "paper" or "small"; fills `down_dims` and
            `diffusion_step_embed_dim` where they are None.
        conditioning: What conditions the action model besides point cloud and state: "dp3" (none),
            "center" (object centre point), "contact" (semantic contact point), "traj" (the object
            centre carried along the predicted poses: the paper's DP3+Trajectory), "spot" (the
            predicted future object poses, SPOT), "afforddp" (the contact point held at the first
            frame + the retrieved demo's replayed contact trajectory, AffordDP), "full" (contact point +
            affordance trajectory, AffordTrajDP). `CONDITIONING_MODES` says what each sees.
        num_points: Number of points N per cloud. None: taken from the dataset feature; if set, the
            dataset must match it.
        affordance_horizon: H, the number of future steps in the trajectory features (paper: 4).
        pointcloud_frame: Where the action model sees the cloud and its point inputs (contact point, object
            centre, affordance trajectory): "world" (the point-cloud frame, DP3's) or "gripper" (the same
            axes and scale, the origin moved to the gripper's current position, read from the state at
            `gripper_state_index`). With delta end-effector actions "gripper" makes the action a function
            of where the object is relative to the gripper, which holds across placements; in the world
            frame 30 demos cover the placements too sparsely and the model memorises them
            (docs/benchmark.md, "Learning the grasp"). The pose model is unchanged (it works in the target
            object's frame).
        gripper_state_index: Index of the gripper's (TCP's) x in `observation.state`, followed by y and z
            (metres, point-cloud frame); ManiSkill's state: 9 (after the 9 joint positions). Needed by
            `pointcloud_frame="gripper"`.
        gripper_state_points: Indices of the x of further points in `observation.state` (each followed by y
            and z; metres, point-cloud frame), e.g. PickCube's goal at 16. With `pointcloud_frame="gripper"`
            the state MLP gets them relative to the gripper (in the cloud's normalized units) instead of as
            absolute entries: the offset the demonstrator acts on, not a position that names the demo.
        pointcloud_use_rgb: Feed [x y z r g b] to the point encoder instead of xyz only (DP3 default:
            xyz only).
        pointcloud_encoder_dims: Widths of the per-point MLP (each Linear + LayerNorm + ReLU).
        pointcloud_feature_dim: Output width of the point encoder (Linear + LayerNorm after max-pool).
        state_mlp_dims: Widths of the state MLP; the last one is its output width.
        static_affordance_hidden_dim: Hidden width of the 2-layer static-affordance MLP.
        static_affordance_feature_dim: Output width of the static-affordance MLP.
        trajectory_d_model: Width of the trajectory Transformer (and of its [CLS] output feature).
        trajectory_num_layers: Number of pre-norm Transformer encoder layers.
        trajectory_num_heads: Number of attention heads.
        trajectory_ff_dim: Feed-forward width of each Transformer layer.
        trajectory_dropout: Dropout inside the Transformer.
        trajectory_training_source: Where the training-time trajectory comes from: "ground_truth"
            (the dataset's future poses), "noised" (those plus Gaussian noise, to make the action model
            robust to pose-prediction errors) or "predicted" (sampled from the pose model being trained,
            as at inference; slow: a 50-step DDIM per batch).
        trajectory_noise_translation: Std of the translation noise of "noised", in normalized units.
        trajectory_noise_rotation_deg: Std of the rotation noise (degrees, random axis) of "noised".
        pose_denoiser: Denoiser of the pose-trajectory model: "mlp" (a residual MLP over the flattened
            H x 6 sequence; cheap at H = 4) or "unet" (the paper's FiLM 1D U-Net).
        pose_rotation_reference: What the pose model's rotation residual is measured from: "hold" (the
            last orientation held: pushed or poked objects mostly keep it), "velocity" (the last angular
            velocity continued, as the translation always is: objects carried by the gripper turn
            smoothly), or "auto" (the one of the two whose rotation error is smaller on the exact
            histories of the first `pose_scale_fit_batches` training batches; logged, and stored with
            the weights). Checkpoints saved before this option used "velocity" and keep it when loaded;
            a loaded checkpoint's config names the reference its weights use (docs/pose_model.md).
        pose_prediction_type: What the pose denoiser predicts: "epsilon" (the injected noise, the paper's
            loss) or "sample" (the clean scaled residual; no 1/sqrt(alpha_bar) amplification of its error
            at high noise; the default, measured better on four tasks). Checkpoints saved before this
            option predicted the noise and keep it when loaded (docs/pose_model.md).
        pose_down_dims: Channel widths of the pose-trajectory U-Net ("unet").
        pose_step_embed_dim: Step-embedding width of the pose-trajectory denoiser.
        pose_mlp_hidden_dim: Width of the pose MLP's residual blocks ("mlp").
        pose_mlp_num_blocks: Number of the pose MLP's residual blocks ("mlp").
        pose_num_inference_steps: DDIM steps of the pose-trajectory model.
        pose_condition_on_state: Also condition the pose model on the robot-state history and the
            object's current pose in the point-cloud frame, so it can foresee the onset of motion (the
            gripper reaching the object), which the pose history alone cannot. A step beyond the
            paper; False reproduces it.
        pose_condition_on_state_velocity: Also condition the pose model on the robot state's last
            increment, scaled to unit RMS on the first training batches: the gripper's velocity, which
            a touched object follows; as a difference of two normalized states it is too small for the
            network to read precisely. Needs n_obs_steps >= 2 (docs/pose_model.md). A step beyond the
            paper, like `pose_condition_on_state`; checkpoints saved before this option load without it.
        pose_velocity_divisor: The object's last increment enters the pose model's condition in units
            of its k = 1 residual scale times this factor (1: as before the option). Larger values make
            the prediction a smoother function of the object's speed, which generalizes better to
            held-out demos where the speeds differ (docs/pose_model.md, "The velocity input").
        pose_clip_sample_range: Clip of the pose model's x0 estimate at each DDIM step (its residuals
            have unit RMS on the training data).
        pose_scale_fit_batches: Training batches whose residual RMS fixes the pose model's scales.
        pose_history_noise_mm: Training augmentation of the pose model: per-axis std (mm) of the
            translation noise put on a sample's pose history (what a 6-D tracker adds at inference).
        pose_history_noise_deg: Std (deg, random axis) of the rotation noise of that augmentation.
        pose_history_noise_prob: Fraction of training samples whose history is noised (0: off). The pose
            model is told which samples are noised, and at inference whether the poses are tracked
            (`pose_tracked_history`).
        pose_exact_history_scale: Exact and noised pose histories get residual scales of their own. With
            one shared scale the tracker noise sets it, and an exact history's sub-millimetre correction is
            a few hundredths of a unit; with its own it is a unit-size target. Needs
            history noise (without it every history is exact and the one scale is theirs). False: one
            scale, as every checkpoint before the option (docs/pose_model.md).
        pose_tracked_history: At inference the object poses come from a 6-D tracker with noise like the
            augmentation's (real arms, perception) rather than exact (simulation's ground truth).
        pose_initial_noise: Initial DDIM noise of the pose model at inference: "zero" (the centre of
            the latent Gaussian: a central, not a random, sample of the future) or "seeded" (a fixed
            draw from `pose_noise_seed`). Either way tau is a deterministic function of the history.
        pose_loss_repeats: Diffusion steps and noises drawn per training sample for the pose loss (the
            pose model's inputs are tiny, so this is a cheap larger batch; 4 before the pose-model sweep).
        pose_loss_weight: Weight of the pose-trajectory loss added to the action loss (both models
            train in the same `lerobot-train` run).
        pose_noise_seed: Seed of the pose model's initial DDIM noise at inference with
            `pose_initial_noise="seeded"`.
        pose_optimizer_lr: Learning rate of the pose model's parameters (a second parameter group of the
            same optimizer and schedule). None: `optimizer_lr`, as checkpoints saved before this option
            were trained. At the action model's 1e-4 the small pose MLP is under-trained in a 2400-step run
            (docs/pose_model.md).
        affordance_memory_path: Affordance memory file written by `affordtraj-build-memory`; it is loaded
            into the `affordtraj_anchor` preprocessor step when the processors are built, so the checkpoint
            carries it (step safetensors). None: no memory (inference then needs contact points from the
            observation, or fails with a clear error).
        anchor_mode, anchor_camera, anchor_target_segmentation_ids, anchor_image_encoder,
        anchor_image_encoder_path, anchor_matcher, anchor_matcher_path, anchor_transfer_fallback, anchor_task:
            How the `affordtraj_anchor` step places the contact at inference: `AnchorSettings.<name>`
            (processors/anchor_step.py, which documents and validates each), e.g. "perception" or
            "privileged" mode, the RGB-D camera, the retrieval encoder, the matcher, the fallback of a failed
            transfer. `AffordTrajConfig.anchor` hands them to the step as one `AnchorSettings`.
        rgbd_perception_path: Real arms: the `meta/affordtraj_enrich.json` of the dataset `affordtraj-enrich`
            wrote (or that dataset's root). Adds the `affordtraj_rgbd_perception` preprocessor step, which
            at rollout makes the point cloud and the tracked object pose from the robot's RGB-D frames with
            the enrichment's exact settings (stored in the step's config). None: no such step (simulation,
            or datasets whose observations already carry the cloud).
        down_dims: Channel widths of the action U-Net stages (None: from `preset`).
        kernel_size: Convolution kernel size of the U-Net.
        n_groups: GroupNorm groups in the U-Net blocks.
        diffusion_step_embed_dim: Width of the diffusion-step embedding (None: from `preset`).
        use_film_scale_modulation: FiLM with scale and bias (True) or bias only (False), applied in
            every down, mid and up block.
        num_train_timesteps: Number of diffusion steps of the training schedule.
        beta_schedule: diffusers beta schedule name ("squaredcos_cap_v2" = squared cosine).
        beta_start: First beta (used by linear schedules; kept for the record with squared cosine).
        beta_end: Last beta (likewise).
        prediction_type: "epsilon" (predict the noise, the paper's equations; default) or "sample"
            (predict the clean action sequence, as DP3 does).
        clip_sample: Clip the predicted clean sample to [-clip_sample_range, clip_sample_range] at each
            DDIM step (actions are MIN_MAX-normalized to [-1, 1]).
        clip_sample_range: See `clip_sample`.
        num_inference_steps: DDIM steps at inference.
        do_mask_loss_for_padding: Exclude actions padded past the episode end from the loss.
        optimizer_lr: AdamW learning rate.
        optimizer_betas: AdamW betas.
        optimizer_eps: AdamW epsilon.
        optimizer_weight_decay: AdamW weight decay.
        scheduler_name: diffusers learning-rate schedule name.
        scheduler_warmup_steps: Learning-rate warm-up steps.
    """

    # Inputs / output structure.
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MIN_MAX,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )
    drop_n_last_frames: int | None = None
    action_drop_n_last_frames: int = 7

    # The plugin must not push unless asked (LeRobot's base default is True).
    push_to_hub: bool = False

    # Preset and conditioning.
    preset: str = "paper"
    conditioning: str = "full"

    # Observation encoders.
    num_points: int | None = None
    affordance_horizon: int = 4
    pointcloud_frame: str = "world"
    gripper_state_index: int | None = None
    gripper_state_points: tuple[int, ...] = ()
    pointcloud_use_rgb: bool = False
    pointcloud_encoder_dims: tuple[int, ...] = (64, 128, 256)
    pointcloud_feature_dim: int = 64
    state_mlp_dims: tuple[int, ...] = (64, 64)
    static_affordance_hidden_dim: int = 256
    static_affordance_feature_dim: int = 64
    trajectory_d_model: int = 64
    trajectory_num_layers: int = 2
    trajectory_num_heads: int = 2
    trajectory_ff_dim: int = 256
    trajectory_dropout: float = 0.1
    trajectory_training_source: str = "ground_truth"
    trajectory_noise_translation: float = 0.01
    trajectory_noise_rotation_deg: float = 2.0

    # Pose-trajectory diffusion model ("traj", "spot" and "full").
    pose_denoiser: str = "mlp"
    pose_rotation_reference: str = "auto"
    pose_prediction_type: str = "sample"
    pose_down_dims: tuple[int, ...] = (64, 128, 256)
    pose_step_embed_dim: int = 64
    pose_mlp_hidden_dim: int = 256
    pose_mlp_num_blocks: int = 3
    pose_num_inference_steps: int = 10
    pose_condition_on_state: bool = True
    pose_condition_on_state_velocity: bool = True
    pose_velocity_divisor: float = 1.0
    pose_clip_sample_range: float = 5.0
    pose_scale_fit_batches: int = 20
    pose_history_noise_mm: float = 2.0
    pose_history_noise_deg: float = 1.0
    pose_history_noise_prob: float = 0.5
    pose_exact_history_scale: bool = True
    pose_tracked_history: bool = False
    pose_initial_noise: str = "zero"
    pose_loss_weight: float = 1.0
    pose_loss_repeats: int = 16
    pose_noise_seed: int = 0
    pose_optimizer_lr: float | None = 1e-3

    # Anchor contact point at inference (the `affordtraj_anchor` preprocessor step).
    affordance_memory_path: str | None = None
    anchor_mode: str = "perception"
    anchor_camera: str | None = None
    anchor_target_segmentation_ids: tuple[int, ...] | None = None
    anchor_image_encoder: str = "color_shape"
    anchor_image_encoder_path: str | None = None
    anchor_matcher: str = "sift_ransac"
    anchor_matcher_path: str | None = None
    anchor_transfer_fallback: str = "memory_contact"
    anchor_task: str | None = None
    # Real arms: RGB-D perception at rollout (the `affordtraj_rgbd_perception` preprocessor step).
    rgbd_perception_path: str | None = None

    # Action U-Net.
    down_dims: tuple[int, ...] | None = None
    kernel_size: int = 5
    n_groups: int = 8
    diffusion_step_embed_dim: int | None = None
    use_film_scale_modulation: bool = True

    # Noise schedule.
    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    beta_start: float = 0.0001
    beta_end: float = 0.02
    prediction_type: str = "epsilon"
    clip_sample: bool = True
    clip_sample_range: float = 1.0
    num_inference_steps: int = 10

    # Loss.
    do_mask_loss_for_padding: bool = False

    # Training presets.
    optimizer_lr: float = 1e-4
    optimizer_betas: tuple[float, float] = (0.95, 0.999)
    optimizer_eps: float = 1e-8
    optimizer_weight_decay: float = 1e-6
    scheduler_name: str = "cosine"
    scheduler_warmup_steps: int = 500

    def __post_init__(self):
        super().__post_init__()
        if self.preset not in PRESETS:
            raise ValueError(f"`preset` must be one of {sorted(PRESETS)}, got {self.preset!r}.")
        for name, value in PRESETS[self.preset].items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        self.down_dims = tuple(self.down_dims)
        if self.conditioning not in CONDITIONING_MODES:
            raise ValueError(
                f"`conditioning` must be one of {sorted(CONDITIONING_MODES)}, got {self.conditioning!r}."
            )
        if self.prediction_type not in PREDICTION_TYPES:
            raise ValueError(
                f"`prediction_type` must be 'epsilon' or 'sample', got {self.prediction_type!r}."
            )
        # The U-Net halves the sequence once per stage but the last (len(down_dims) - 1 times).
        factor = 2 ** (len(self.down_dims) - 1)
        if self.horizon % factor != 0:
            raise ValueError(
                f"`horizon` ({self.horizon}) must be a multiple of 2 ** (len(down_dims) - 1) "
                f"(= {factor}, down_dims={self.down_dims})."
            )
        if not 1 <= self.n_action_steps <= self.horizon - self.n_obs_steps + 1:
            raise ValueError(
                f"`n_action_steps` ({self.n_action_steps}) must be in [1, horizon - n_obs_steps + 1] "
                f"= [1, {self.horizon - self.n_obs_steps + 1}]."
            )
        if not 1 <= self.num_inference_steps <= self.num_train_timesteps:
            raise ValueError(
                f"`num_inference_steps` ({self.num_inference_steps}) must be in [1, num_train_timesteps]."
            )
        if self.pointcloud_frame not in POINTCLOUD_FRAMES:
            raise ValueError(
                f"`pointcloud_frame` must be one of {POINTCLOUD_FRAMES}, got {self.pointcloud_frame!r}."
            )
        if self.pointcloud_frame == "gripper" and (
            self.gripper_state_index is None or self.gripper_state_index < 0
        ):
            raise ValueError(
                "--policy.pointcloud_frame=gripper needs --policy.gripper_state_index: the index of the "
                "gripper's x in observation.state (ManiSkill: 9), got "
                f"{self.gripper_state_index}."
            )
        self.gripper_state_points = tuple(sorted(int(i) for i in self.gripper_state_points))
        if any(b - a < 3 for a, b in zip(self.gripper_state_points, self.gripper_state_points[1:])):
            raise ValueError(
                f"--policy.gripper_state_points {list(self.gripper_state_points)} overlap: each names the x "
                "of its own x y z."
            )
        if self.gripper_state_points and self.pointcloud_frame != "gripper":
            raise ValueError(
                "--policy.gripper_state_points applies to --policy.pointcloud_frame=gripper only; got "
                f"pointcloud_frame={self.pointcloud_frame!r}."
            )
        if any(i < 0 for i in self.gripper_state_points):
            raise ValueError(
                f"--policy.gripper_state_points must be >= 0, got {list(self.gripper_state_points)}."
            )
        self.anchor  # noqa: B018  (`AnchorSettings` validates the anchor_* fields)
        if self.trajectory_training_source not in TRAJECTORY_SOURCES:
            raise ValueError(
                f"`trajectory_training_source` must be one of {TRAJECTORY_SOURCES}, "
                f"got {self.trajectory_training_source!r}."
            )
        if self.conditioning_spec.has_pose_model:
            if self.n_obs_steps < 2:
                raise ValueError("conditioning with a trajectory needs n_obs_steps >= 2 (the pose history).")
            if self.pose_denoiser == "unet" and self.affordance_horizon % (
                2 ** (len(self.pose_down_dims) - 1)
            ):
                raise ValueError(
                    f"`affordance_horizon` ({self.affordance_horizon}) must be a multiple of "
                    f"2 ** (len(pose_down_dims) - 1) = {2 ** (len(self.pose_down_dims) - 1)}."
                )
        if self.pose_optimizer_lr is not None and not self.pose_optimizer_lr > 0:
            raise ValueError(
                f"`pose_optimizer_lr` must be > 0 (or None: `optimizer_lr`), got {self.pose_optimizer_lr}."
            )
        if not self.pose_velocity_divisor > 0:
            raise ValueError(
                f"`pose_velocity_divisor` must be > 0 (1: the velocity at the k = 1 residual scale), got "
                f"{self.pose_velocity_divisor}."
            )
        if self.pose_loss_repeats < 1 or self.pose_scale_fit_batches < 1:
            raise ValueError("`pose_loss_repeats` and `pose_scale_fit_batches` must be >= 1.")
        if self.pose_initial_noise not in ("zero", "seeded"):
            raise ValueError(
                f"`pose_initial_noise` must be 'zero' or 'seeded', got {self.pose_initial_noise!r}."
            )
        if (
            not 0 <= self.pose_history_noise_prob <= 1
            or self.pose_history_noise_mm < 0
            or self.pose_history_noise_deg < 0
        ):
            raise ValueError("`pose_history_noise_prob` must be in [0, 1] and the noise stds >= 0.")
        if self.pose_rotation_reference not in POSE_ROTATION_REFERENCES:
            raise ValueError(
                f"`pose_rotation_reference` must be one of {POSE_ROTATION_REFERENCES}, "
                f"got {self.pose_rotation_reference!r}."
            )
        if self.pose_prediction_type not in PREDICTION_TYPES:
            raise ValueError(
                f"`pose_prediction_type` must be 'epsilon' or 'sample', got {self.pose_prediction_type!r}."
            )
        if self.pose_denoiser not in POSE_DENOISERS:
            raise ValueError(f"`pose_denoiser` must be one of {POSE_DENOISERS}, got {self.pose_denoiser!r}.")
        if self.drop_n_last_frames is None:
            self.drop_n_last_frames = (
                0 if self.conditioning_spec.has_pose_model else self.action_drop_n_last_frames
            )
        if self.drop_n_last_frames < 0 or self.action_drop_n_last_frames < 0:
            raise ValueError("`drop_n_last_frames` and `action_drop_n_last_frames` must be >= 0.")
        # The action-loss mask and the pose model's future mask read `action_is_pad` at these positions.
        needed = self.n_obs_steps + max(
            self.action_drop_n_last_frames if self.drop_n_last_frames < self.action_drop_n_last_frames else 0,
            self.affordance_horizon if self.conditioning_spec.has_pose_model else 0,
        )
        if self.horizon < needed:
            raise ValueError(
                f"`horizon` ({self.horizon}) must be at least n_obs_steps + action_drop_n_last_frames "
                "(when the sampler keeps those frames) and n_obs_steps + affordance_horizon (pose model): "
                f"{needed}."
            )
        for name in (
            "trajectory_d_model",
            "trajectory_num_layers",
            "trajectory_num_heads",
            "trajectory_ff_dim",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be >= 1, got {getattr(self, name)}.")
        uses_anchor = OBS_CONTACT_POINT in (
            self.conditioning_spec.static_key,
            self.conditioning_spec.anchor_key,
        )
        if (
            uses_anchor
            and self.affordance_memory_path
            and self.anchor_mode == "perception"
            and not self.anchor_camera
        ):
            raise ValueError(
                "an affordance memory in anchor_mode='perception' needs `anchor_camera` (the RGB-D camera "
                "whose view is matched against the memory), e.g. --policy.anchor_camera=base_camera; or use "
                "--policy.anchor_mode=privileged in simulation."
            )
        if self.trajectory_d_model % self.trajectory_num_heads != 0:
            raise ValueError("`trajectory_d_model` must be divisible by `trajectory_num_heads`.")

    @property
    def anchor(self) -> AnchorSettings:
        """The `anchor_<name>` fields as the anchor step's settings (the others at `AnchorSettings`'
        defaults)."""
        prefix = "anchor_"
        return AnchorSettings(
            **{
                f.name.removeprefix(prefix): getattr(self, f.name)
                for f in fields(self)
                if f.name.startswith(prefix)
            }
        )

    @property
    def conditioning_spec(self) -> ConditioningSpec:
        return CONDITIONING_MODES[self.conditioning]

    @property
    def pointcloud_feature(self) -> PolicyFeature | None:
        return (self.input_features or {}).get(OBS_POINTCLOUD)

    def required_inputs(self, training: bool = False) -> dict[str, tuple[int, ...]]:
        """Input keys the model reads, with the shape each must have (None entries: any size).

        Args:
            training: include the keys only training reads (ground-truth future poses).
        """
        spec = self.conditioning_spec
        required: dict[str, tuple] = {OBS_POINTCLOUD: (self.num_points, POINT_DIM), OBS_STATE: (None,)}
        if spec.static_key is not None:
            required[spec.static_key] = (3,)
        if spec.anchor_key is not None:
            required[spec.anchor_key] = (3,)
        if spec.static_held:
            required[OBS_OBJECT_POSE] = (POSE_DIM,)
            required[OBS_INITIAL_OBJECT_POSE] = (POSE_DIM,)
        if spec.trajectory == "replay":
            required[OBS_AFFORDANCE_TRAJECTORY] = (self.affordance_horizon, 3)
        if spec.has_pose_model:
            required[OBS_OBJECT_POSE] = (POSE_DIM,)
            required[OBS_TARGET_POSE] = (POSE_DIM,)
            if training:
                required[OBS_OBJECT_POSE_TRAJECTORY] = (self.affordance_horizon, POSE_DIM)
        if self.pointcloud_frame == "gripper":  # made by the preprocessor from the state
            required[OBS_GRIPPER_POINT] = (3,)
            if self.gripper_state_points:
                required[OBS_STATE_POINTS] = (len(self.gripper_state_points), 3)
        return required

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            eps=self.optimizer_eps,
            weight_decay=self.optimizer_weight_decay,
        )

    def get_scheduler_preset(self) -> DiffuserSchedulerConfig:
        return DiffuserSchedulerConfig(name=self.scheduler_name, num_warmup_steps=self.scheduler_warmup_steps)

    def validate_features(self) -> None:
        """Check the dataset/env features against what `conditioning` needs; fill `num_points`."""
        features = self.input_features or {}
        pc = features.get(OBS_POINTCLOUD)
        if pc is not None and len(pc.shape) == 2:
            if self.num_points is None:
                self.num_points = int(pc.shape[0])
            elif pc.shape[0] != self.num_points:
                raise ValueError(
                    f"Input feature '{OBS_POINTCLOUD}' has {pc.shape[0]} points but "
                    f"`policy.num_points` is {self.num_points}. Remove --policy.num_points to take the "
                    "dataset's value, or regenerate the dataset with that many points."
                )
        state = features.get(OBS_STATE)
        if (
            self.pointcloud_frame == "gripper"
            and state is not None
            and state.shape[0] < max((self.gripper_state_index, *self.gripper_state_points)) + 3
        ):
            raise ValueError(
                f"--policy.gripper_state_index={self.gripper_state_index} / --policy.gripper_state_points="
                f"{list(self.gripper_state_points)}: '{OBS_STATE}' has only {state.shape[0]} entries; give "
                "the index of each point's x (x y z must follow)."
            )
        for key, expected in self.required_inputs(training=True).items():
            if key in DERIVED_KEYS:
                continue
            ft = features.get(key)
            if ft is None:
                raise ValueError(
                    f"The `affordtraj` policy with conditioning={self.conditioning!r} needs the input "
                    f"feature '{key}' (shape {_fmt_shape(expected)}), but the dataset/env provides only "
                    f"{sorted(features)}. Add '{key}' to the dataset (see docs/datasets.md), or "
                    f"choose a conditioning that does not use it (--policy.conditioning=dp3)."
                )
            if len(ft.shape) != len(expected) or any(
                e is not None and s != e for s, e in zip(ft.shape, expected, strict=False)
            ):
                raise ValueError(
                    f"Input feature '{key}' has shape {tuple(ft.shape)} but the `affordtraj` policy "
                    f"(conditioning={self.conditioning!r}, affordance_horizon={self.affordance_horizon}) "
                    f"expects {_fmt_shape(expected)}. Fix the dataset's feature or the policy config."
                )
        if self.action_feature is None:
            raise ValueError("The `affordtraj` policy needs an output feature 'action' in the dataset.")

    @property
    def observation_delta_indices(self) -> list:
        return list(range(1 - self.n_obs_steps, 1))

    @property
    def action_delta_indices(self) -> list:
        return list(range(1 - self.n_obs_steps, 1 - self.n_obs_steps + self.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None


def _fmt_shape(shape: tuple) -> str:
    return (
        "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    )
