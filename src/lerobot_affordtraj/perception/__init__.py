"""Real-robot perception: find the target object in an RGB-D frame and follow its 6-D pose.

    camera = PinholeCamera(K, cam_to_world); depth_m = depth_to_meters(depth_uint16_mm)
    mask = make_segmenter("tabletop", camera=camera).segment(rgb, depth_m, "red cube")   # (H, W) bool
    cloud = object_points(depth_m, mask, camera)                                          # (M, 3) world
    tracker = make_tracker("icp"); pose = tracker.init(cloud)                             # (7,) xyz + wxyz
    pose = tracker.track(next_cloud)                                                      # every frame

The same code serves dataset enrichment (offline) and the policy preprocessor (rollout). Importing this
package registers the backend configurations (`SegmenterConfig` types "tabletop", "grounding_dino_sam";
`PoseTrackerConfig` types "icp", "foundationpose") and stays light: OpenCV, open3d and transformers are
imported only when a backend is built (the geometry helpers need numpy and torch only).
"""

from ..geometry.camera import PinholeCamera, depth_to_meters, object_points
from ..geometry.se3 import matrix_to_pose
from .configs import (
    FoundationPoseTrackerConfig,
    GroundingDinoSamSegmenterConfig,
    IcpPoseTrackerConfig,
    PoseTrackerConfig,
    SegmenterConfig,
    TabletopSegmenterConfig,
)
from .errors import ObjectLostError, TrackingLostError
from .factory import make_segmenter, make_tracker

__all__ = [
    "FoundationPoseTrackerConfig",
    "GroundingDinoSamSegmenterConfig",
    "IcpPoseTrackerConfig",
    "ObjectLostError",
    "PinholeCamera",
    "PoseTrackerConfig",
    "SegmenterConfig",
    "TabletopSegmenterConfig",
    "TrackingLostError",
    "depth_to_meters",
    "make_segmenter",
    "make_tracker",
    "matrix_to_pose",
    "object_points",
]
