"""A gymnasium adapter around one CPU ManiSkill3 env, emitting `observation.maniskill_frame` dicts.

Made for LeRobot's `lerobot-eval` rollout loop (inside `SyncVectorEnv`/`AsyncVectorEnv`): numpy
actions in, numpy observations out, `info["is_success"]`, `_max_episode_steps`, `task_description`,
`render()` as (H, W, 3) uint8.

Seeds: `reset(seed=s)` makes the ManiSkill episode `s` (object placement, robot noise). Evaluation seeds
must be disjoint from the seeds the demonstrations were generated with: the demo scripts use 0, 1, ...,
so evaluate from 10_000 on (`lerobot-eval --seed=10000`; lerobot's default 1000 is only safe with fewer
than 1000 demos).
"""

import logging
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from ...geometry.pointcloud import EmptyCloudError
from ...progress import EMPTY_CLOUD_EVENT, sparse_warning_level
from .observation import camera_rgb, maniskill_frame
from .tasks import (
    FRAME_PIXELS,
    ManiSkillTaskSpec,
    frame_shapes,
    get_task_spec,
    perception_shapes,
)

logger = logging.getLogger(__name__)

#: ManiSkill's control frequency (sim 100 Hz, control 20 Hz) for every task here.
CONTROL_FREQ = 20
INSTALL_HINT = (
    "ManiSkill3 is needed for the maniskill env: pip install 'lerobot_policy_affordtraj[sim]'. "
    "On a Debian machine without a GPU also run `bash scripts/install_cpu_rendering.sh` (Mesa llvmpipe "
    "Vulkan, so SAPIEN can render on the CPU)."
)


def import_maniskill():
    """Import mani_skill (registering its envs) or raise ImportError with the install commands."""
    try:
        import mani_skill.envs  # noqa: F401  (registers the ManiSkill gym ids)
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err


#: One idle SAPIEN render system per render device, alive for the whole process: when the last one of a
#: device is freed SAPIEN drops its render context, and the next env recompiles its pipelines (≈8 s per
#: env on llvmpipe instead of ≈0.3 s).
_RENDER_KEEPALIVE: dict[str, Any] = {}


def keep_render_context(base_env) -> None:
    """Keep the render context of `base_env`'s render device alive after the env is closed."""
    device = getattr(getattr(base_env, "backend", None), "render_device", None)
    if device is None or str(device) in _RENDER_KEEPALIVE:
        return
    import sapien

    _RENDER_KEEPALIVE[str(device)] = sapien.render.RenderSystem(device)


def make_maniskill_env(
    spec: ManiSkillTaskSpec,
    *,
    control_mode: str | None = None,
    camera_size: int | None = None,
    max_episode_steps: int | None = None,
    **maniskill_kwargs,
):
    """The raw ManiSkill env (one CPU env, obs_mode="pointcloud") exactly as the adapter builds it.

    A dataset converter replaying demonstrations should build its env here, so that cameras, robot and
    controller match evaluation; `maniskill_kwargs` override or extend ManiSkill's `gym.make` arguments.
    """
    import_maniskill()
    kwargs = {
        "obs_mode": "pointcloud",
        "control_mode": control_mode or spec.control_mode,
        "robot_uids": spec.robot_uids,
        "sim_backend": "cpu",
        "num_envs": 1,
        "sensor_configs": {
            "width": camera_size or spec.camera_size,
            "height": camera_size or spec.camera_size,
        },
        "max_episode_steps": max_episode_steps or spec.max_episode_steps,
    }
    kwargs.update(maniskill_kwargs)
    env = gym.make(spec.env_id, **kwargs)
    keep_render_context(env.unwrapped)
    return env


def frame_space(
    spec: ManiSkillTaskSpec,
    num_points: int,
    perception_camera: str | None,
    camera_size: int,
    privileged_state: bool = False,
) -> gym.spaces.Dict:
    """The `gym.spaces.Dict` of the frames `maniskill_frame` returns with these settings."""
    spaces: dict[str, gym.Space] = {
        key: gym.spaces.Box(-np.inf, np.inf, shape, np.float32)
        for key, shape in frame_shapes(spec, num_points, privileged_state).items()
    }
    if perception_camera is not None:
        cam = perception_camera
        shapes = perception_shapes(cam, camera_size)
        spaces[FRAME_PIXELS] = gym.spaces.Dict(
            {cam: gym.spaces.Box(0, 255, shapes[f"{FRAME_PIXELS}/{cam}"], np.uint8)}
        )
        spaces[f"{cam}_depth"] = gym.spaces.Box(0.0, np.inf, shapes[f"{cam}_depth"], np.float32)
        spaces[f"{cam}_segmentation"] = gym.spaces.Box(0.0, np.inf, shapes[f"{cam}_segmentation"], np.float32)
        spaces[f"{cam}_intrinsics"] = gym.spaces.Box(-np.inf, np.inf, (3, 3), np.float32)
        spaces[f"{cam}_cam_to_world"] = gym.spaces.Box(-np.inf, np.inf, (4, 4), np.float32)
    return gym.spaces.Dict(spaces)


class ManiSkillEnv(gym.Env):
    """One CPU ManiSkill3 env (obs_mode="pointcloud") whose observations are processed frames.

    Args:
        task: ManiSkill env id (a key of `tasks.TASKS`).
        num_points: N, points of `pointcloud` (N, 6).
        camera_size: Width and height of every camera (None: the spec's, 256).
        perception: Also return `pixels`, depth, segmentation and camera parameters of `perception_camera`.
        perception_camera: Camera for perception (None: the spec's `render_camera`, "base_camera").
        control_mode: ManiSkill controller (None: the spec's).
        max_episode_steps: Step cap (None: the spec's); the episode truncates there.
        maniskill_kwargs: Extra keyword arguments for ManiSkill's `gym.make` (e.g. `render_backend`).
        privileged_state: Also emit `environment_state` (14,): the object's and the target frame's poses
            from the simulator (`observation.privileged_environment_state`), for reference learners.
        empty_cloud: What a step does when no point survives the cloud's filters (`EmptyCloudError`):
            "previous" (evaluation: reuse the last cloud, warn, count it in `info["empty_cloud_frames"]`, so
            an evaluation never dies on one frame) or "error" (demo recording: the demo fails).

    Observations: see `observation.maniskill_frame`. Actions: (A,) float32 within ManiSkill's action
    space for the control mode (`tasks.ACTION_NAMES`): A = 4 for pd_ee_delta_pos ([dx dy dz gripper]) and
    7 for pd_ee_delta_pose ([dx dy dz drx dry drz gripper]), both in [-1, 1] with the gripper -1 closing,
    +1 opening; 8 for pd_joint_pos (7 absolute joint targets in rad within the joint limits, gripper).
    `render()` returns the render camera's RGB image of the last observation (no extra rendering). Episodes
    terminate at the first success.
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": CONTROL_FREQ}

    def __init__(
        self,
        task: str = "PushCube-v1",
        *,
        num_points: int = 512,
        camera_size: int | None = None,
        perception: bool = False,
        perception_camera: str | None = None,
        control_mode: str | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = "rgb_array",
        maniskill_kwargs: dict | None = None,
        empty_cloud: str = "previous",
        privileged_state: bool = False,
    ):
        if empty_cloud not in ("previous", "error"):
            raise ValueError(f"ManiSkillEnv: empty_cloud={empty_cloud!r}; use 'previous' or 'error'.")
        self.empty_cloud = empty_cloud
        self.privileged_state = bool(privileged_state)
        self.task_spec = get_task_spec(task)
        spec = self.task_spec
        if num_points < 1:
            raise ValueError(f"ManiSkillEnv: num_points={num_points} must be >= 1.")
        self.control_mode = control_mode or spec.control_mode
        action_dim = spec.action_dim(self.control_mode)
        self.camera_size = camera_size or spec.camera_size
        self.num_points = num_points
        self.perception_camera = (perception_camera or spec.render_camera) if perception else None
        self._max_episode_steps = int(max_episode_steps or spec.max_episode_steps)
        if self._max_episode_steps < 1:
            raise ValueError(f"ManiSkillEnv: max_episode_steps={max_episode_steps} must be >= 1.")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"ManiSkillEnv: render_mode={render_mode!r}; only 'rgb_array' is supported.")
        self.render_mode = render_mode
        self.task = spec.env_id
        self.task_description = spec.description

        self._env = make_maniskill_env(
            spec,
            control_mode=self.control_mode,
            camera_size=self.camera_size,
            max_episode_steps=self._max_episode_steps,
            **(maniskill_kwargs or {}),
        )
        cameras = list(self._env.unwrapped._sensors)
        for cam in {spec.render_camera, self.perception_camera} - {None}:
            if cam not in cameras:
                self._env.close()
                raise ValueError(f"ManiSkillEnv({task}): camera {cam!r} does not exist; cameras: {cameras}.")
        self.observation_space = frame_space(
            spec, num_points, self.perception_camera, self.camera_size, self.privileged_state
        )
        ms_space = self._env.unwrapped.single_action_space
        if ms_space.shape != (action_dim,):
            self._env.close()
            raise RuntimeError(
                f"ManiSkillEnv({task}): ManiSkill's {self.control_mode} action space is {ms_space.shape}, "
                f"expected ({action_dim},): tasks.ACTION_NAMES does not match this mani-skill."
            )
        self.action_space = gym.spaces.Box(
            ms_space.low.astype(np.float32), ms_space.high.astype(np.float32), dtype=np.float32
        )
        self._raw_obs: dict | None = None
        self._first_object_pose: np.ndarray | None = None
        self._elapsed = 0
        self._last_cloud: np.ndarray | None = None
        self._empty_cloud_frames = 0

    @property
    def maniskill_env(self):
        """The unwrapped ManiSkill env (for poses and simulator state)."""
        return self._env.unwrapped

    def _frame(self) -> dict[str, Any]:
        kwargs = {
            "num_points": self.num_points,
            "first_object_pose": self._first_object_pose,
            "episode_step": self._elapsed,
            "perception_camera": self.perception_camera,
            "privileged_state": self.privileged_state,
        }
        try:
            frame = maniskill_frame(self._raw_obs, self._env, self.task_spec, **kwargs)
        except EmptyCloudError as err:
            if self.empty_cloud == "error" or self._last_cloud is None:
                raise
            self._empty_cloud_frames += 1
            tcp = self.maniskill_env.agent.tcp.pose.p.reshape(-1).tolist()
            logger.log(
                sparse_warning_level(self._empty_cloud_frames),
                "ManiSkillEnv(%s) step %d: %s Reusing the previous frame's cloud (%d such frames this "
                "episode, warned at the 1st, 10th, 100th ...; TCP at [%s]).",
                self.task,
                self._elapsed,
                err,
                self._empty_cloud_frames,
                ", ".join(f"{v:.3f}" for v in tcp),
            )
            frame = maniskill_frame(
                self._raw_obs, self._env, self.task_spec, cloud=self._last_cloud, **kwargs
            )
        self._last_cloud = frame["pointcloud"]
        return frame

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # LeRobot's rollout passes {NEW_ROLLOUT_OPTION: True}; ManiSkill only reads its own keys.
        ms_options = {k: v for k, v in (options or {}).items() if not k.startswith("lerobot")}
        self._raw_obs, _ = self._env.reset(seed=None if seed is None else int(seed), options=ms_options)
        self._elapsed = 0
        self._first_object_pose = None
        self._last_cloud, self._empty_cloud_frames = None, 0
        frame = self._frame()
        self._first_object_pose = frame["object_pose"].copy()
        return frame, {"is_success": False, "elapsed_steps": 0, "empty_cloud_frames": 0}

    def step(self, action):
        if self._raw_obs is None:
            raise RuntimeError("ManiSkillEnv.step() before reset(): call reset() first.")
        action = np.asarray(action, dtype=np.float32).reshape(-1)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"ManiSkillEnv({self.task}).step: action has shape {action.shape}, expected "
                f"{self.action_space.shape} for control_mode={self.control_mode!r}."
            )
        self._raw_obs, reward, terminated, truncated, ms_info = self._env.step(action[None])
        self._elapsed += 1
        success = bool(np.asarray(ms_info["success"]).reshape(-1)[0])
        terminated = success or bool(np.asarray(terminated).reshape(-1)[0])
        truncated = (not terminated) and (
            self._elapsed >= self._max_episode_steps or bool(np.asarray(truncated).reshape(-1)[0])
        )
        frame = self._frame()
        if (terminated or truncated) and self._empty_cloud_frames:
            logger.warning(
                "%s %d frame(s) (ManiSkillEnv(%s), %d steps; each reused the previous frame's cloud).",
                EMPTY_CLOUD_EVENT,
                self._empty_cloud_frames,
                self.task,
                self._elapsed,
            )
        info = {
            "is_success": success,
            "elapsed_steps": self._elapsed,
            "empty_cloud_frames": self._empty_cloud_frames,
        }
        return frame, float(np.asarray(reward).reshape(-1)[0]), terminated, truncated, info

    def render(self) -> np.ndarray:
        """(H, W, 3) uint8 image of the render camera at the last observation."""
        if self._raw_obs is None:
            raise RuntimeError("ManiSkillEnv.render() before reset(): call reset() first.")
        return camera_rgb(self._raw_obs, self._env, self.task_spec.render_camera)

    def close(self):
        if getattr(self, "_env", None) is not None:
            self._env.close()
            self._env = None
