"""One RGB-D frame of a real arm → the policy's geometric observations (the real-robot `maniskill_frame`).

`RgbdPerception` is used twice, so that training data and rollout see the same processing:
offline by `real.enrich` (recorded dataset → affordtraj dataset) and online by the
`affordtraj_rgbd_perception` preprocessor step during `lerobot-rollout`.

Per episode (call `reset()` between episodes):

* frame 0: the segmenter finds the object the prompt names (`perception.make_segmenter`); its depth
  pixels, back-projected into the robot base frame, start the pose tracker (object frame: origin at the
  first cloud's centroid, axes = base axes; `perception.IcpPoseTracker`).
* every later frame: the segmenter runs again; its pixels within `track_radius_m` of the last object
  position are registered against the first frame's object cloud (ICP). When the segmenter or the
  tracker reports the object lost (`ObjectLostError` / `TrackingLostError`) the error propagates — the
  rollout stops instead of acting on a wrong pose. Known limit of the weight-free "tabletop" backend: a
  grasped object that touches the gripper joins the gripper's cluster; a colour prompt keeps it apart
  only while the cluster's mean colour still matches.
* every frame: the cloud is the whole depth image back-projected (intrinsics + camera-to-base
  extrinsics), cropped to the workspace box, farthest-point sampled to N with `object_point_fraction` of
  N reserved for the object's points (`pointcloud.prepare_point_cloud`, as in simulation).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..geometry.camera import PinholeCamera
from ..geometry.pointcloud import depth_to_points, prepare_point_cloud

#: Segmentation id of the object's points in `prepare_point_cloud` (0: everything else).
OBJECT_ID = 1


@dataclass
class RgbdPerception:
    """Stateful per-episode perception of one camera (module docstring).

    Args:
        camera: The calibrated camera (its `cam_to_world` is camera-to-robot-base).
        prompt: What the segmenter looks for (backend-specific; see `perception.segmentation`).
        segmenter: A `perception.SegmenterConfig` (None: the weight-free "tabletop" backend).
        tracker: A `perception.PoseTrackerConfig` (None: "icp").
        num_points: N of the (N, 6) cloud.
        object_point_fraction: Share of N reserved for the object's points.
        workspace_min, workspace_max: (3,) corners of the crop box in the base frame (m).
        track_radius_m: Scene points farther than this from the last object position are not given to
            the tracker (the object may move this much per frame, plus its own radius).
    """

    camera: PinholeCamera
    prompt: str
    segmenter: object | None = None
    tracker: object | None = None
    num_points: int = 512
    object_point_fraction: float = 0.25
    workspace_min: Sequence[float] = (-1.0, -1.0, -0.05)
    workspace_max: Sequence[float] = (1.0, 1.0, 1.0)
    track_radius_m: float = 0.15
    _segmenter: object = field(default=None, init=False, repr=False)
    _tracker: object = field(default=None, init=False, repr=False)
    _pose: np.ndarray | None = field(default=None, init=False, repr=False)
    first_mask: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        from . import IcpPoseTrackerConfig, TabletopSegmenterConfig, make_segmenter, make_tracker

        if not self.prompt or not str(self.prompt).strip():
            raise ValueError(
                "RgbdPerception: `prompt` (the object to segment, e.g. 'red cube') must not be empty."
            )
        if not 0.0 < self.object_point_fraction < 1.0:
            raise ValueError(
                f"RgbdPerception: object_point_fraction={self.object_point_fraction} must be in (0, 1)."
            )
        self._segmenter = make_segmenter(self.segmenter or TabletopSegmenterConfig(), camera=self.camera)
        self._tracker = make_tracker(self.tracker or IcpPoseTrackerConfig())

    def reset(self) -> None:
        """Forget the object: the next frame is a new episode's first."""
        self._tracker.reset()
        self._pose, self.first_mask = None, None

    @property
    def started(self) -> bool:
        return self._pose is not None

    def __call__(self, rgb: np.ndarray, depth_m: np.ndarray) -> dict[str, np.ndarray]:
        """rgb (H, W, 3) uint8 and aligned depth (H, W) metres → `pointcloud` (N, 6), `object_pose` (7,)
        and `object_mask` (H, W) bool (the pixels that fed the tracker this frame)."""
        rgb = np.asarray(rgb)
        depth_m = np.asarray(depth_m, dtype=np.float32).reshape(rgb.shape[:2])
        xyz, valid = depth_to_points(depth_m, self.camera.intrinsics, self.camera.cam_to_world)
        mask = np.asarray(self._segmenter.segment(rgb, depth_m, self.prompt), dtype=bool).reshape(-1) & valid
        if self._pose is None:
            self._pose = self._tracker.init(xyz[mask].astype(np.float64))
            self.first_mask = mask.reshape(depth_m.shape)
        else:
            mask &= np.linalg.norm(xyz - self._pose[:3].astype(np.float32), axis=1) < self.track_radius_m
            self._pose = self._tracker.track(xyz[mask].astype(np.float64))
        seg = np.where(mask, OBJECT_ID, 0)
        cloud = prepare_point_cloud(
            xyz,
            rgb.reshape(-1, 3),
            self.num_points,
            workspace_min=self.workspace_min,
            workspace_max=self.workspace_max,
            valid_mask=valid,
            segmentation=seg,
            segment_quota={OBJECT_ID: round(self.object_point_fraction * self.num_points)},
        )
        return {
            "pointcloud": cloud,
            "object_pose": np.asarray(self._pose, dtype=np.float32),
            "object_mask": mask.reshape(depth_m.shape),
        }


@dataclass(frozen=True)
class PerceptionSettings:
    """What the enrichment (and later the rollout preprocessor) does with each frame.

    Args:
        camera: Robot camera name (`observation.images.<camera>` and `<camera>_depth`).
        prompt: The manipulated object, for the segmenter.
        target_prompt: A second object whose pose is the target frame (two-object tasks); None: the
            manipulated object's first-frame pose.
        segmenter: `perception.SegmenterConfig` as a dict (`{"type": "tabletop", ...}`).
        tracker: `perception.PoseTrackerConfig` as a dict (`{"type": "icp", ...}`).
        num_points: N of the cloud.
        object_point_fraction: Share of N reserved for the object's points.
        workspace_min, workspace_max: Crop box, robot base frame (m).
        track_radius_m: See `RgbdPerception`.
        camera_record: The camera's calibration record (intrinsics, extrinsics, ...).
    """

    camera: str
    prompt: str
    target_prompt: str | None = None
    segmenter: dict = field(default_factory=lambda: {"type": "tabletop"})
    tracker: dict = field(default_factory=lambda: {"type": "icp"})
    num_points: int = 512
    object_point_fraction: float = 0.25
    workspace_min: tuple[float, float, float] = (-1.0, -1.0, -0.05)
    workspace_max: tuple[float, float, float] = (1.0, 1.0, 1.0)
    track_radius_m: float = 0.15
    camera_record: dict = field(default_factory=dict)

    def perception(self, prompt: str | None = None) -> RgbdPerception:
        """A fresh `RgbdPerception` for `prompt` (default: the manipulated object's)."""
        return RgbdPerception(
            PinholeCamera.from_record(self.camera_record, f"camera {self.camera!r}"),
            prompt or self.prompt,
            segmenter=_choice("segmenter", self.segmenter),
            tracker=_choice("tracker", self.tracker),
            num_points=self.num_points,
            object_point_fraction=self.object_point_fraction,
            workspace_min=tuple(self.workspace_min),
            workspace_max=tuple(self.workspace_max),
            track_radius_m=self.track_radius_m,
        )


def _choice(kind: str, value: dict):
    """`{"type": name, **fields}` → the registered perception config (draccus choice)."""
    from ..perception import PoseTrackerConfig, SegmenterConfig

    base = SegmenterConfig if kind == "segmenter" else PoseTrackerConfig
    value = dict(value)
    name = value.pop("type", None)
    known = sorted(base.get_known_choices())
    if name not in known:
        raise ValueError(f"{kind}.type={name!r} is not a known {kind}; use one of {known}.")
    return base.get_choice_class(name)(**value)
