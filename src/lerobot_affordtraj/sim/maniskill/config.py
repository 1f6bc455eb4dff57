"""`--env.type=maniskill`: ManiSkill3 tasks for `lerobot-eval` / `lerobot-train`'s periodic eval.

Light on purpose (imported by every LeRobot CLI through the plugin): mani_skill and sapien are imported
only when `create_envs` builds an env.

Example:
    lerobot-eval --policy.path=<checkpoint> --env.type=maniskill --env.task=PushCube-v1 \\
        --eval.batch_size=1 --eval.n_episodes=50 --seed=10000
(evaluation seeds must not overlap the demonstration seeds 0, 1, ...; see `env.py`).
"""

import importlib.util
from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from ...constants import OBS_OBJECT_CENTER, OBS_OBJECT_POSE, OBS_POINTCLOUD, OBS_TARGET_POSE
from .tasks import (
    ACTION_DIMS,
    FRAME_ENV_STATE,
    FRAME_OBJECT_CENTER,
    FRAME_OBJECT_POSE,
    FRAME_PIXELS,
    FRAME_POINTCLOUD,
    FRAME_STATE,
    FRAME_TARGET_POSE,
    frame_shapes,
    get_task_spec,
)

#: Processed-frame key -> policy feature key (`episode_step` passes through as `observation.episode_step`).
FEATURES_MAP = {
    FRAME_POINTCLOUD: OBS_POINTCLOUD,
    FRAME_STATE: OBS_STATE,
    FRAME_OBJECT_POSE: OBS_OBJECT_POSE,
    FRAME_TARGET_POSE: OBS_TARGET_POSE,
    FRAME_OBJECT_CENTER: OBS_OBJECT_CENTER,
    ACTION: ACTION,
}
CONTROL_FREQ = 20


@EnvConfig.register_subclass("maniskill")
@dataclass
class ManiSkillEnvConfig(EnvConfig):
    """ManiSkill3 (CPU simulation, point-cloud observations) as a LeRobot env.

    Args:
        task: ManiSkill env id: PickCube-v1, StackCube-v1, PegInsertionSide-v1, PlugCharger-v1,
            PushCube-v1 or PokeCube-v1.
        fps: ManiSkill's control frequency, 20 Hz (fixed by the tasks; used for videos).
        episode_length: Step cap per episode (None: the task spec's, 100 or 300).
        num_points: N of `observation.pointcloud` (N, 6).
        camera_size: Width and height of every camera, pixels.
        perception: Also emit the render camera's `pixels` (-> `observation.images.<camera>`), depth,
            segmentation, intrinsics and camera-to-world pose (more data per step; off by default).
        control_mode: ManiSkill controller override (None: the spec's pd_ee_delta_pos / pd_ee_delta_pose).
        privileged_state: Also emit `observation.environment_state` (14,): the object's and the target
            frame's poses from the simulator, for a reference learner such as LeRobot's `diffusion`
            trained on demos made with `affordtraj-maniskill-demos --privileged_state=true`
            (docs/benchmark.md, "Reference learner"). No affordtraj method reads it.
        features, features_map: Filled from the task spec (env key -> policy key).
    """

    task: str | None = "PushCube-v1"
    fps: int = CONTROL_FREQ
    episode_length: int | None = None
    num_points: int = 512
    camera_size: int = 256
    perception: bool = False
    control_mode: str | None = None
    privileged_state: bool = False
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        spec = get_task_spec(self.task)
        if self.fps != CONTROL_FREQ:
            raise ValueError(f"env.fps={self.fps}: ManiSkill tasks control at {CONTROL_FREQ} Hz; set fps=20.")
        if self.episode_length is not None and self.episode_length < 1:
            raise ValueError(
                f"env.episode_length={self.episode_length} must be >= 1 (or None for the spec's)."
            )
        if self.num_points < 1:
            raise ValueError(f"env.num_points={self.num_points} must be >= 1.")
        if self.camera_size < 16:
            raise ValueError(f"env.camera_size={self.camera_size} must be >= 16 pixels (256 recommended).")
        if self.control_mode is not None and self.control_mode not in ACTION_DIMS:
            raise ValueError(
                f"env.control_mode={self.control_mode!r}: use one of {sorted(ACTION_DIMS)} or None."
            )
        features = {
            key: PolicyFeature(type=FeatureType.STATE, shape=shape)
            for key, shape in frame_shapes(spec, self.num_points).items()
            if key in FEATURES_MAP
        }
        features[ACTION] = PolicyFeature(type=FeatureType.ACTION, shape=(spec.action_dim(self.control_mode),))
        features_map = dict(FEATURES_MAP)
        if self.privileged_state:
            shape = frame_shapes(spec, self.num_points, True)[FRAME_ENV_STATE]
            features[FRAME_ENV_STATE] = PolicyFeature(type=FeatureType.ENV, shape=shape)
            features_map[FRAME_ENV_STATE] = OBS_ENV_STATE
        if self.perception:
            cam = spec.render_camera
            features[f"{FRAME_PIXELS}/{cam}"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.camera_size, self.camera_size, 3)
            )
            features_map[f"{FRAME_PIXELS}/{cam}"] = f"{OBS_IMAGES}.{cam}"
        self.features = features
        self.features_map = features_map

    @property
    def gym_kwargs(self) -> dict:
        """Keyword arguments of `env.ManiSkillEnv`."""
        return {
            "task": self.task,
            "num_points": self.num_points,
            "camera_size": self.camera_size,
            "perception": self.perception,
            "control_mode": self.control_mode,
            "max_episode_steps": self.episode_length,
            "privileged_state": self.privileged_state,
        }

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """{"maniskill": {0: VectorEnv of n_envs ManiSkillEnv}} (AsyncVectorEnv if asked and n_envs > 1)."""
        if n_envs < 1:
            raise ValueError(f"create_envs: n_envs={n_envs} must be >= 1.")
        if importlib.util.find_spec("mani_skill") is None:
            from .env import INSTALL_HINT

            raise ImportError(INSTALL_HINT)
        from lerobot.envs.utils import freeze_after_episode_end

        from .env import ManiSkillEnv

        env_fns = [freeze_after_episode_end(partial(ManiSkillEnv, **self.gym_kwargs)) for _ in range(n_envs)]
        kwargs: dict = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(env_fns, context="forkserver", **kwargs)
        else:
            vec = gym.vector.SyncVectorEnv(env_fns, **kwargs)
        return {self.type: {0: vec}}
