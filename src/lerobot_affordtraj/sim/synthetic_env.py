"""The synthetic reach scene as a gymnasium env and a `lerobot-eval` env type (`affordtraj_synthetic`).

A small, fast test env with the same observations as `synthetic.make_synthetic_dataset` (one function,
`SyntheticScene.frame`), including the raw RGB-D camera the anchor step reads:

    lerobot-eval --policy.path=outputs/train/.../pretrained_model --env.type=affordtraj_synthetic \
        --eval.n_episodes=2 --eval.batch_size=1

Observation keys (LeRobot's `preprocess_observation` turns `pixels` into `observation.images.top`,
`agent_pos` into `observation.state`, and every other key `k` into `observation.k`): `pointcloud`
(N, 6), `agent_pos` (4,), `object_pose` (7,), `object_center` (3,), `episode_step` (1,), and with
`camera`: `pixels` {"top": (H, W, 3) uint8}, `top_depth` (H, W), `top_segmentation` (H, W),
`top_intrinsics` (3, 3), `top_cam_to_world` (4, 4). No contact point and no target pose: the policy's
preprocessor must produce them. Seed s gives the scene `SyntheticScene.sample(default_rng(s))`.
Success: the end effector within `success_radius` of the contact point.
"""

from dataclasses import dataclass, field
from typing import ClassVar

import gymnasium as gym
import numpy as np
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from ..constants import ACTION, OBS_OBJECT_CENTER, OBS_OBJECT_POSE, OBS_POINTCLOUD, OBS_STATE, CameraKeys
from ..synthetic import (
    ACTION_NAMES,
    CAMERA,
    MAX_STEP,
    STATE_NAMES,
    SYNTHETIC_TASK,
    SyntheticCamera,
    SyntheticScene,
)

ENV_TYPE = "affordtraj_synthetic"


class SyntheticReachEnv(gym.Env):
    """Reach the contact point on the sliding, turning box (module docstring).

    Args:
        num_points: Point-cloud size N (must match the policy's).
        episode_length: Steps before truncation.
        camera: Also hand over the raw RGB-D camera (needed by the perception anchor).
        success_radius: Success distance (m).
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        num_points: int = 64,
        episode_length: int = 24,
        camera: bool = True,
        success_radius: float = 0.01,
    ):
        self.num_points, self._max_episode_steps, self.camera = num_points, episode_length, camera
        self.success_radius = success_radius
        self.task = self.task_description = SYNTHETIC_TASK
        self.render_mode = "rgb_array"
        cam = SyntheticCamera()
        hw = (cam.height, cam.width)
        box = lambda shape, lo=-np.inf, hi=np.inf: gym.spaces.Box(lo, hi, shape, np.float32)
        spaces = {
            "pointcloud": box((num_points, 6)),
            "agent_pos": box((len(STATE_NAMES),)),
            "object_pose": box((7,)),
            "object_center": box((3,)),
            "episode_step": box((1,), 0),
        }
        if camera:
            spaces.update(
                {
                    "pixels": gym.spaces.Dict({CAMERA: gym.spaces.Box(0, 255, (*hw, 3), np.uint8)}),
                    f"{CAMERA}_depth": box(hw, 0),
                    f"{CAMERA}_segmentation": box(hw, 0),
                    f"{CAMERA}_intrinsics": box((3, 3)),
                    f"{CAMERA}_cam_to_world": box((4, 4)),
                }
            )
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(-MAX_STEP, MAX_STEP, (len(ACTION_NAMES),), np.float32)
        self.scene: SyntheticScene | None = None

    def _obs(self) -> dict:
        f = self.scene.frame(self.t, self.ee, self.num_points, camera=self.camera)
        obs = {
            "pointcloud": f[OBS_POINTCLOUD],
            "agent_pos": f[OBS_STATE],
            "object_pose": f[OBS_OBJECT_POSE],
            "object_center": f[OBS_OBJECT_CENTER],
            "episode_step": np.array([self.t], np.float32),
        }
        if self.camera:
            keys = CameraKeys(CAMERA)
            obs["pixels"] = {CAMERA: f[keys.image]}
            for key in ("depth", "segmentation", "intrinsics", "cam_to_world"):
                obs[f"{CAMERA}_{key}"] = np.asarray(f[getattr(keys, key)], np.float32)
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.scene = SyntheticScene.sample(
            np.random.default_rng(seed) if seed is not None else self.np_random
        )
        self.t, self.ee = 0, self.scene.ee0.copy()
        return self._obs(), {"is_success": False}

    def step(self, action):
        action = np.asarray(action, np.float32).reshape(-1)
        if action.shape != (len(ACTION_NAMES),) or not np.isfinite(action).all():
            raise ValueError(
                f"action must be {len(ACTION_NAMES)} finite values {ACTION_NAMES}, got {action}."
            )
        self.ee = self.ee + np.clip(action[:3], -MAX_STEP, MAX_STEP)
        self.t += 1
        success = bool(np.linalg.norm(self.ee - self.scene.contact(self.t)) < self.success_radius)
        truncated = self.t >= self._max_episode_steps
        return self._obs(), float(success), success, truncated and not success, {"is_success": success}

    def render(self):
        return self.scene.render(self.t)[0]


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class SyntheticEnvConfig(EnvConfig):
    """`lerobot-eval --env.type=affordtraj_synthetic`.

    Args:
        task: The task string (fixed).
        fps: Control frequency of the synthetic scene.
        episode_length: Steps before truncation.
        num_points: Point-cloud size (must match the policy's `num_points`).
        camera: Hand over the raw RGB-D camera (the perception anchor needs it).
    """

    task: str | None = SYNTHETIC_TASK
    fps: int = 20
    episode_length: int = 24
    num_points: int = 64
    camera: bool = True
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        if not self.features:
            self.features = {
                "pointcloud": PolicyFeature(type=FeatureType.STATE, shape=(self.num_points, 6)),
                "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(STATE_NAMES),)),
                "object_pose": PolicyFeature(type=FeatureType.STATE, shape=(7,)),
                ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(len(ACTION_NAMES),)),
            }
        if not self.features_map:
            self.features_map = {
                "pointcloud": OBS_POINTCLOUD,
                "agent_pos": OBS_STATE,
                "object_pose": OBS_OBJECT_POSE,
                ACTION: ACTION,
            }

    @property
    def gym_kwargs(self) -> dict:
        return {"num_points": self.num_points, "episode_length": self.episode_length, "camera": self.camera}

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        from gymnasium.vector import AutoresetMode
        from lerobot.envs.utils import FreezeAfterEpisodeEnd

        def make_one():
            return FreezeAfterEpisodeEnd(SyntheticReachEnv(**self.gym_kwargs))

        cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        vec = cls([make_one] * n_envs, autoreset_mode=AutoresetMode.SAME_STEP)
        return {ENV_TYPE: {0: vec}}
