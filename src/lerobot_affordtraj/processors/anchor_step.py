"""`affordtraj_anchor`: the preprocessor step that produces the contact point and the target frame.

At inference nothing hands the policy `observation.contact_point`: this step makes it. At each
episode start (per env of a vectorised eval) it estimates the anchor c~ in the object frame from the
raw RGB-D view (`anchor.estimate_anchor`: retrieval from the affordance memory + contact transfer),
and latches the object's first pose as the target frame of single-object tasks. On every frame it
then writes

    observation.contact_point = T_t c~          (B, 3), T_t = observation.object_pose (tracked)
    observation.target_pose   = T_0             (B, 7), only when the observation has none
    observation.initial_object_pose = T_0       (B, 7), AffordDP (`produce_initial_pose`)
    observation.affordance_trajectory           (B, H, 3), AffordDP (`produce_replay`): the retrieved
        demo's contact trajectory transferred once at the first frame, T_0 R_{s+k} c~ for k = 1..H at
        episode step s (R_j = the demo's motion relative to its first pose, clipped to its last step),
        fixed for the episode whatever the object does

in the point-cloud frame, in metres (it runs before the normalizers). The policy carries the contact
point into the affordance trajectory with its own pose model. Keys already present (datasets with
labels, i.e. training) pass through untouched, so training costs nothing here.

Episode starts. `lerobot-rollout` calls `reset()`; `lerobot-eval` never resets processors, so the step
also starts a new episode for env b when `observation.episode_step[b] == 0` (envs of this package hand
it over), or, when an env has no such key, when the object pose jumps by more than
`episode_start_jump` metres between consecutive calls (an env reset teleports the object).

The memory lives in the step's state (safetensors in the checkpoint); its task labels and encoder
name in the step's JSON config.

Logs stay short over a long evaluation: each episode start is logged at DEBUG; a contact transfer that
falls back is a WARNING the first time and at the 10th, 100th, ... with the running count
(`method_counts` holds how every anchor of the run was obtained).
"""

import logging
from collections import Counter
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import TransitionKey
from lerobot.processor import ProcessorStep, ProcessorStepRegistry
from torch import Tensor

from ..affordance.anchor import ANCHOR_MODES, TRANSFER_FALLBACKS, Anchor, batched, estimate_anchor, rgbd_view
from ..affordance.memory import OPTIONAL_STATE_KEYS, STATE_KEYS, AffordanceMemory
from ..constants import (
    IMAGE_ENCODERS,
    MATCHERS,
    OBS_AFFORDANCE_TRAJECTORY,
    OBS_CONTACT_POINT,
    OBS_EPISODE_STEP,
    OBS_INITIAL_OBJECT_POSE,
    OBS_OBJECT_POSE,
    OBS_TARGET_POSE,
)
from ..geometry.camera import RGBDView
from ..geometry.se3 import check_pose, pose_apply, pose_compose
from ..progress import ANCHOR_FALLBACK_EVENT, sparse_warning_level

logger = logging.getLogger(__name__)

ANCHOR_STEP_NAME = "affordtraj_anchor"


def _as_tuple(value, depth: int = 1):
    """JSON lists (a saved config) -> the tuples a frozen settings object holds; None stays None."""
    if value is None:
        return None
    return tuple(_as_tuple(v, depth - 1) if depth > 1 else v for v in value)


@dataclass(frozen=True)
class AnchorSettings:
    """How the anchor contact is placed at inference: the user-facing options of the `affordtraj_anchor`
    step, validated here and only here. The policy config spells them `anchor_<field>`
    (`--policy.anchor_mode=...`) and hands them over as `AffordTrajConfig.anchor`.

    Attributes:
        mode: "perception" (retrieval, dense correspondence, depth back-projection; the default wherever
            RGB-D exists) or "privileged" (retrieval, then the demo's object-frame contact; simulation with
            ground-truth poses).
        camera: Camera whose RGB-D view is read (`observation.images.<cam>`, `observation.<cam>_depth`,
            `_mask` or `_segmentation`, `_intrinsics`, `_cam_to_world`).
        target_segmentation_ids: Ids of the target object in `<cam>_segmentation` (when no `<cam>_mask`).
        image_encoder: Retrieval embedding: "color_shape" (no weights) or "clip". Must be the encoder the
            memory was built with.
        image_encoder_path: Local directory of the CLIP weights (for "clip").
        matcher: Correspondence: "sift_ransac" (no weights) or "dinov2".
        matcher_path: Local directory of the DINOv2 weights (for "dinov2").
        transfer_fallback: On a failed transfer: "memory_contact" (warn, use the retrieved demo's
            object-frame contact; with the object occluded at the episode start, the task's medoid demo's)
            or "error".
        task: Task label used for retrieval; None takes the env's/robot's task string.
        episode_start_jump: Object-pose jump (m) between consecutive frames that marks an episode start when
            the observation has no `observation.episode_step`; 0 disables.
        camera_intrinsics: (3, 3) static K used when the observation carries no `<cam>_intrinsics`.
        camera_cam_to_world: (4, 4) static camera-to-world (m) used when it carries no `<cam>_cam_to_world`.
    """

    mode: str = "perception"
    camera: str | None = None
    target_segmentation_ids: tuple[int, ...] | None = None
    image_encoder: str = "color_shape"
    image_encoder_path: str | None = None
    matcher: str = "sift_ransac"
    matcher_path: str | None = None
    transfer_fallback: str = "memory_contact"
    task: str | None = None
    episode_start_jump: float = 0.05
    camera_intrinsics: tuple[tuple[float, ...], ...] | None = None
    camera_cam_to_world: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self):
        for name, depth in (
            ("target_segmentation_ids", 1),
            ("camera_intrinsics", 2),
            ("camera_cam_to_world", 2),
        ):
            object.__setattr__(self, name, _as_tuple(getattr(self, name), depth))
        choices = {
            "mode": ANCHOR_MODES,
            "transfer_fallback": TRANSFER_FALLBACKS,
            "image_encoder": IMAGE_ENCODERS,
            "matcher": MATCHERS,
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"`anchor_{name}` must be one of {allowed}, got {getattr(self, name)!r}.")
        if self.image_encoder == "clip" and not self.image_encoder_path:
            raise ValueError(
                "`anchor_image_encoder='clip'` needs `anchor_image_encoder_path` (a local CLIP directory)."
            )
        if self.mode == "perception" and self.matcher == "dinov2" and not self.matcher_path:
            raise ValueError(
                "`anchor_matcher='dinov2'` needs `anchor_matcher_path` (a local DINOv2 directory)."
            )
        if self.episode_start_jump < 0:
            raise ValueError(
                f"`anchor_episode_start_jump` must be >= 0 (0 disables), got {self.episode_start_jump}."
            )
        for name, shape in (("camera_intrinsics", (3, 3)), ("camera_cam_to_world", (4, 4))):
            value = getattr(self, name)
            if value is not None and (len(value) != shape[0] or any(len(row) != shape[1] for row in value)):
                raise ValueError(f"`anchor_{name}` must be a {shape} matrix, got {value!r}.")


ANCHOR_SETTING_NAMES = tuple(f.name for f in fields(AnchorSettings))


def _fold_flat_settings(config: dict) -> dict:
    """Step JSON saved before `AnchorSettings` existed holds the options flat (`mode`, `camera`, ...):
    move them into `settings` (a value already there wins)."""
    flat = {n: config.pop(n) for n in ANCHOR_SETTING_NAMES if n in config}
    if flat:
        nested = config.get("settings") or {}
        config["settings"] = {**flat, **(asdict(nested) if isinstance(nested, AnchorSettings) else nested)}
    return config


@dataclass
class _AnchorStepFields(ProcessorStep):
    """Per-episode anchor contact point and target frame (module docstring).

    Attributes:
        settings: The user-facing options (`AnchorSettings`; a dict when read from a saved config).
        produce_contact: Write `observation.contact_point` (conditionings that read it).
        produce_target_pose: Write `observation.target_pose` = the first pose (pose-trajectory conditionings).
        produce_initial_pose: Write `observation.initial_object_pose` = the first pose (AffordDP).
        produce_replay: Write `observation.affordance_trajectory` = the retrieved demo's replayed contact
            trajectory (AffordDP; the memory must hold the demos' motions).
        replay_horizon: H of the replayed trajectory.
        memory_tasks, memory_encoder: The memory's task labels and encoder (its tensors are the state).
    """

    settings: AnchorSettings = field(default_factory=AnchorSettings)
    produce_contact: bool = True
    produce_target_pose: bool = True
    produce_initial_pose: bool = False
    produce_replay: bool = False
    replay_horizon: int = 4
    memory_tasks: list[str] = field(default_factory=list)
    memory_encoder: str = ""

    def __post_init__(self):  # the generated __init__ calls it; AffordTrajAnchorStep's does the work
        pass


@ProcessorStepRegistry.register(name=ANCHOR_STEP_NAME)
class AffordTrajAnchorStep(_AnchorStepFields):
    __doc__ = _AnchorStepFields.__doc__

    def __init__(self, **kwargs):
        # Keyword-only; preprocessor JSON saved before `AnchorSettings` holds the options flat.
        super().__init__(**_fold_flat_settings(kwargs))

    def __post_init__(self):
        if isinstance(self.settings, dict):
            self.settings = AnchorSettings(**self.settings)
        elif not isinstance(self.settings, AnchorSettings):
            raise TypeError(f"affordtraj_anchor.settings must be AnchorSettings, got {type(self.settings)}.")
        self.memory = AffordanceMemory(tasks=list(self.memory_tasks), encoder=self.memory_encoder)
        self._encoder = self._matcher = None
        self.method_counts: Counter[str] = Counter()  # anchors of this run by method (not reset per episode)
        self.transfer_fallbacks = 0
        self.reset()

    # ----- state -----
    def set_memory(self, memory: AffordanceMemory) -> None:
        self.memory = memory
        self.memory_tasks, self.memory_encoder = list(memory.tasks), memory.encoder

    def reset(self) -> None:
        """Forget every episode (lerobot-rollout calls this between episodes)."""
        self._anchors: list[Anchor | None] = []
        self._first_pose: list[Tensor | None] = []
        self._steps: list[int] = []
        self._last_pose: Tensor | None = None

    @property
    def anchors(self) -> list[Anchor | None]:
        """The current episode's anchor per env (read-only view for logs and tests)."""
        return list(self._anchors)

    def get_config(self) -> dict[str, Any]:
        config = {f.name: getattr(self, f.name) for f in fields(self)}  # JSON; the memory's tensors are state
        config["settings"] = asdict(self.settings)
        return config

    def state_dict(self) -> dict[str, Tensor]:
        if len(self.memory) == 0:
            return {}
        return {f"memory.{k}": v.contiguous().cpu() for k, v in self.memory.state_dict().items()}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        if not state:
            return
        tensors = {k.removeprefix("memory."): v for k, v in state.items() if k.startswith("memory.")}
        if not set(STATE_KEYS) <= set(tensors) <= {*STATE_KEYS, *OPTIONAL_STATE_KEYS}:
            raise ValueError(
                f"affordtraj_anchor state has {sorted(tensors)}, expected {list(STATE_KEYS)} "
                f"(+ optionally {list(OPTIONAL_STATE_KEYS)})."
            )
        self.memory = AffordanceMemory.from_state_dict(self.memory_tasks, self.memory_encoder, tensors)

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features

    # ----- backends (built lazily: none is needed in training) -----
    def _backends(self):
        if self._encoder is None:
            from ..affordance.image_encoders import make_image_encoder
            from ..affordance.transfer import make_matcher

            if self.memory.encoder and self.memory.encoder != self.settings.image_encoder:
                raise ValueError(
                    f"the affordance memory was built with image encoder {self.memory.encoder!r} but the "
                    f"step uses {self.settings.image_encoder!r}: rebuild the memory or set "
                    f"image_encoder={self.memory.encoder!r}."
                )
            self._encoder = make_image_encoder(self.settings.image_encoder, self.settings.image_encoder_path)
            self._matcher = (
                make_matcher(self.settings.matcher, self.settings.matcher_path)
                if self.settings.mode == "perception"
                else None
            )
        return self._encoder, self._matcher

    # ----- the step -----
    def __call__(self, transition):
        obs = transition.get(TransitionKey.OBSERVATION) or {}
        need_contact = self.produce_contact and OBS_CONTACT_POINT not in obs
        need_target = self.produce_target_pose and OBS_TARGET_POSE not in obs
        need_initial = self.produce_initial_pose and OBS_INITIAL_OBJECT_POSE not in obs
        need_replay = self.produce_replay and OBS_AFFORDANCE_TRAJECTORY not in obs
        if not (need_contact or need_target or need_initial or need_replay):
            return transition
        if OBS_OBJECT_POSE not in obs:
            wanted = [k for k, n in ((OBS_CONTACT_POINT, need_contact), (OBS_TARGET_POSE, need_target)) if n]
            raise ValueError(
                f"affordtraj_anchor needs '{OBS_OBJECT_POSE}' (the tracked pose of the manipulated object) "
                f"to produce {wanted}."
            )
        pose = batched(torch.as_tensor(obs[OBS_OBJECT_POSE], dtype=torch.float32).cpu(), 1)
        if pose.ndim != 2:
            raise ValueError(
                f"affordtraj_anchor got '{OBS_OBJECT_POSE}' of shape {tuple(pose.shape)} "
                f"(a training batch?): datasets must carry '{OBS_CONTACT_POINT}' and "
                f"'{OBS_TARGET_POSE}' labels."
            )
        check_pose(pose, OBS_OBJECT_POSE)
        starts = self._episode_starts(obs, pose)
        if any(starts):
            tasks = self._tasks(transition, pose.shape[0])
            for b in np.flatnonzero(starts):
                self._start_episode(int(b), obs, pose, tasks[b])
        self._last_pose = pose.clone()
        out = dict(obs)
        if need_contact:
            c_obj = torch.stack(
                [torch.as_tensor(a.contact_in_object, dtype=torch.float32) for a in self._anchors]
            )
            out[OBS_CONTACT_POINT] = pose_apply(pose, c_obj)
        if need_target:
            out[OBS_TARGET_POSE] = torch.stack(self._first_pose)
        if need_initial:
            out[OBS_INITIAL_OBJECT_POSE] = torch.stack(self._first_pose)
        if need_replay:
            if OBS_EPISODE_STEP in obs:  # the env's own step count, when it hands one over
                steps = torch.as_tensor(obs[OBS_EPISODE_STEP]).reshape(pose.shape[0], -1)[:, 0]
                self._steps = [round(float(v)) for v in steps]
            out[OBS_AFFORDANCE_TRAJECTORY] = torch.stack([self._replay(b) for b in range(pose.shape[0])])
        self._steps = [s + 1 for s in self._steps]
        new = dict(transition)
        new[TransitionKey.OBSERVATION] = out
        return new

    def _replay(self, b: int) -> Tensor:
        """(H, 3) the replayed demo contact trajectory of env b at its current episode step."""
        anchor = self._anchors[b]
        motion = self.memory.relative_motion(anchor.entry)
        steps = torch.clamp(torch.arange(1, self.replay_horizon + 1) + self._steps[b], max=len(motion) - 1)
        c_obj = torch.as_tensor(anchor.contact_in_object, dtype=torch.float32)
        return pose_apply(pose_compose(self._first_pose[b].expand(len(steps), 7), motion[steps]), c_obj)

    def _episode_starts(self, obs: dict, pose: Tensor) -> list[bool]:
        b = pose.shape[0]
        if len(self._anchors) != b:
            self._anchors, self._first_pose, self._steps = [None] * b, [None] * b, [0] * b
            return [True] * b
        if OBS_EPISODE_STEP in obs:
            step = torch.as_tensor(obs[OBS_EPISODE_STEP]).reshape(b, -1)[:, 0].cpu()
            return (step < 0.5).tolist()
        if self.settings.episode_start_jump > 0 and self._last_pose is not None:
            jump = (pose[:, :3] - self._last_pose[:, :3]).norm(dim=-1)
            return (jump > self.settings.episode_start_jump).tolist()
        return [False] * b

    def _tasks(self, transition, b: int) -> list[str]:
        if self.settings.task is not None:
            return [self.settings.task] * b
        task = (transition.get(TransitionKey.COMPLEMENTARY_DATA) or {}).get("task")
        if task is None:
            raise ValueError("affordtraj_anchor: the transition has no 'task'; set the step's `task` field.")
        return [task] * b if isinstance(task, str) else list(task)

    def _start_episode(self, b: int, obs: dict, pose: Tensor, task: str) -> None:
        self._first_pose[b] = pose[b].clone()
        self._steps[b] = 0
        if not (self.produce_contact or self.produce_replay):
            return
        view = self._view(obs, b) if self.settings.camera else None
        encoder, matcher = self._backends() if view is not None else (None, None)
        anchor = estimate_anchor(
            self.memory,
            task,
            pose[b].numpy(),
            view,
            encoder,
            matcher,
            self.settings.mode,
            self.settings.transfer_fallback,
        )
        self._anchors[b] = anchor
        self.method_counts[anchor.method] += 1
        if anchor.fallback_reason is not None:
            self._log_fallback(anchor)
        if self.produce_replay and int(self.memory.motion_length[anchor.entry]) < 2:
            raise ValueError(
                f"affordtraj_anchor (AffordDP replay): memory entry {anchor.entry} holds no demo motion. "
                "Rebuild the memory with `affordtraj-build-memory "
                "--motion_dataset.repo_id=<the demos' dataset> "
                "--motion_dataset.root=<its root>` (the dataset with every frame's observation.object_pose)."
            )
        c_world = pose_apply(pose[b], torch.as_tensor(anchor.contact_in_object, dtype=torch.float32))
        logger.debug(
            "affordtraj anchor: episode start env=%d task=%r entry=%d similarity=%.3f method=%s "
            "contact=[%.4f, %.4f, %.4f] first_pose=[%s]",
            b,
            task,
            anchor.entry,
            anchor.similarity,
            anchor.method,
            *c_world.tolist(),
            ", ".join(f"{v:.4f}" for v in pose[b].tolist()),
        )

    def _log_fallback(self, anchor: Anchor) -> None:
        """One `ANCHOR_FALLBACK_EVENT` line per fallback: WARNING at the 1st, 10th, 100th, ... of the run
        (with the count), INFO otherwise (evaluation summaries count these lines)."""
        self.transfer_fallbacks += 1
        n, starts = self.transfer_fallbacks, sum(self.method_counts.values())
        used = {
            "memory_contact": "the retrieved demo's object-frame contact",
            "medoid": "the task's medoid demo's object-frame contact (nothing to retrieve with)",
        }[anchor.method]
        logger.log(
            max(sparse_warning_level(n), logging.INFO),
            "%s %s (%s); using %s. Fallbacks so far: %d of %d episode starts (warned at the 1st, 10th, "
            "100th, ...).",
            ANCHOR_FALLBACK_EVENT,
            anchor.method,
            anchor.fallback_reason,
            used,
            n,
            starts,
        )

    def _view(self, obs: dict, b: int) -> RGBDView:
        return rgbd_view(
            obs,
            self.settings.camera,
            b,
            self.settings.target_segmentation_ids,
            need_depth=self.settings.mode == "perception",
            intrinsics=self.settings.camera_intrinsics,
            cam_to_world=self.settings.camera_cam_to_world,
        )
