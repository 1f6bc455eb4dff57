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
        from ..perception import IcpPoseTrackerConfig, TabletopSegmenterConfig, make_segmenter, make_tracker

        if not self.prompt or not str(self.prompt).strip():
            raise ValueError("RgbdPerception: `prompt` (the object to segment, e.g. 'red cube') must not be empty.")
        if not 0.0 < self.object_point_fraction < 1.0:
            raise ValueError(f"RgbdPerception: object_point_fraction={self.object_point_fraction} must be in (0, 1).")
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
