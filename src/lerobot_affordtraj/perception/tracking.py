"""6-D pose tracking of the segmented target object, frame by frame.

`PoseTracker`: `init(first_cloud_world) -> pose`, `track(cloud_world) -> pose`, `reset()`. Clouds are the
object's points (M, 3) in the world (robot base) frame, e.g. `geometry.object_points(depth, mask, camera)`
of a `Segmenter` mask; poses are (7,) float64 [x y z qw qx qy qz] of the object frame in the world.

Backends (configurations in `configs.py`, built by `make_tracker`):

* `IcpPoseTracker` ("icp", default): model-free, open3d point-to-plane ICP on the CPU.
* `FoundationPoseTracker` ("foundationpose"): adapter to a user-installed NVIDIA FoundationPose
  (CUDA-only, needs the object mesh and the RGB-D frame).

Failures raise `TrackingLostError` (an `ObjectLostError`) naming the frame and the measured numbers; the
tracker keeps its last good state.
"""

import abc
import logging
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..geometry.camera import RGBDView
from ..geometry.se3 import matrix_to_pose
from .configs import FoundationPoseTrackerConfig, IcpPoseTrackerConfig, PoseTrackerConfig
from .errors import TrackingLostError

logger = logging.getLogger(__name__)

PERCEPTION_EXTRA = "pip install 'lerobot_policy_affordtraj[perception]'"
#: Fewest voxel-downsampled points a model or a frame may have for ICP to be meaningful.
MIN_DOWNSAMPLED_POINTS = 6


def check_cloud(cloud: np.ndarray, name: str = "cloud_world") -> np.ndarray:
    """(M, 3) finite float64 copy of an object cloud, or ValueError naming the problem."""
    pts = np.asarray(cloud, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(
            f"{name} must be (M, 3) xyz points of the object in the world frame, got shape {pts.shape} "
            "(an (N, 6) policy cloud? pass cloud[:, :3] of the object's points only)."
        )
    if not np.isfinite(pts).all():
        raise ValueError(f"{name} contains NaN/inf points: drop pixels without depth before tracking.")
    return pts


class PoseTracker(abc.ABC):
    """Follows one rigid object through a sequence of object clouds.

    Attributes:
        config: The backend's configuration (`config.type` is its registered name).
        frame: Index of the last frame handled, lost ones included (0 = the `init` frame), -1 before `init`.
        fitness: Registration fitness of the last successful frame (1.0 for the init frame), or None.
        inlier_rmse: RMS correspondence distance (m) of the last successful frame, or None.
    """

    config: PoseTrackerConfig

    def __init__(self):
        self.frame = -1
        self.fitness: float | None = None
        self.inlier_rmse: float | None = None

    @property
    def name(self) -> str:
        return self.config.type

    @property
    def initialized(self) -> bool:
        return self.frame >= 0

    def reset(self) -> None:
        """Forget the object (call `init` again on a new detection)."""
        self.frame = -1
        self.fitness = None
        self.inlier_rmse = None

    @abc.abstractmethod
    def init(self, first_cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        """Start tracking: (M, 3) object cloud of the first frame (+ the RGB-D view for image-based
        backends) -> (7,) pose of the object frame. Re-initialises an initialised tracker."""

    @abc.abstractmethod
    def track(self, cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        """Next frame's (M, 3) object cloud (+ view) -> (7,) pose, or TrackingLostError."""

    def _require_init(self) -> None:
        if not self.initialized:
            raise RuntimeError(
                f"{self.name} tracker: call init(first_cloud) before track() (or after reset())."
            )

    def _check_size(self, pts: np.ndarray, frame: int) -> None:
        if pts.shape[0] < self.config.min_points:
            raise TrackingLostError(
                f"{self.name} tracker lost the object at frame {frame}: its cloud has {pts.shape[0]} points, "
                f"fewer than min_points={self.config.min_points} (out of view, occluded, or an empty mask). "
                "Re-detect it and call reset() + init(), or lower min_points.",
                backend=self.name,
                frame=frame,
                num_points=int(pts.shape[0]),
            )


class IcpPoseTracker(PoseTracker):
    """Model-free pose tracking by point-to-plane ICP (open3d, CPU).

    The object model is the first frame's cloud, expressed in the object frame: origin at its centroid,
    axes parallel to the world axes (PCA axes would flip sign or swap on symmetric objects). It is
    downsampled to `voxel_size_m` and given normals once. Each later frame is downsampled the same way
    and registered onto the model (point-to-plane, with a Tukey robust loss of half the correspondence
    distance; normals are needed only on the model side) starting from the constant-velocity prediction
    (or the last pose), optionally coarse-to-fine. `fitness` is the fraction of the frame's points with
    a model point within the correspondence distance.

    A single partial view is the model, so faces first seen later do not match (they lower the fitness;
    `min_fitness` must leave room for that) and the pose is that of the *first visible surface's*
    centroid frame, not of the object's geometric centre.
    """

    def __init__(self, config: IcpPoseTrackerConfig | None = None):
        super().__init__()
        try:
            import open3d as o3d
        except ImportError as e:  # pragma: no cover - depends on the install
            raise ImportError(
                f"The icp pose tracker needs open3d (the CPU wheel `open3d-cpu` suffices): {PERCEPTION_EXTRA}"
            ) from e
        self._o3d = o3d
        self.config = config if config is not None else IcpPoseTrackerConfig()
        self._scales = [s for s in (self.config.coarse_scale, 1.0) if s is not None]
        self._models: list = []
        self._history: list[np.ndarray] = []
        #: The ICP variant in use ("point_to_plane" / "point_to_point"; decided at `init` for "auto").
        self.estimation = self.config.estimation

    def reset(self) -> None:
        super().reset()
        self._models = []
        self._history = []

    def _cloud(self, pts: np.ndarray):
        pcd = self._o3d.geometry.PointCloud()
        pcd.points = self._o3d.utility.Vector3dVector(pts)
        return pcd

    def init(self, first_cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        pts = check_cloud(first_cloud_world, "first_cloud_world")
        self.reset()
        self._check_size(pts, 0)
        centroid = pts.mean(axis=0)
        cfg, o3d = self.config, self._o3d
        models = []
        for scale in self._scales:
            model = self._cloud(pts - centroid).voxel_down_sample(cfg.voxel_size_m * scale)
            if len(model.points) < MIN_DOWNSAMPLED_POINTS:
                raise TrackingLostError(
                    f"icp tracker: the first cloud downsamples to {len(model.points)} points at voxel "
                    f"{cfg.voxel_size_m * scale:.4f} m: too few to track. Lower voxel_size_m / "
                    "coarse_scale or get closer to the object.",
                    backend=self.name,
                    frame=0,
                    num_points=int(pts.shape[0]),
                )
            model.estimate_normals(
                o3d.geometry.KDTreeSearchParamHybrid(radius=cfg.normal_radius * scale, max_nn=30)
            )
            models.append(model)
        self._models = models
        self.estimation = cfg.estimation
        if self.estimation == "auto":
            spread = np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov((pts - centroid).T)), 0.0))  # ascending
            planar = spread[0] < cfg.planar_ratio * spread[1]
            self.estimation = "point_to_point" if planar else "point_to_plane"
            if planar:
                logger.info(
                    "icp tracker: the first object cloud is planar (principal spreads %s mm): tracking with "
                    "point-to-point ICP, since point-to-plane cannot see in-plane motion of a single face.",
                    np.round(spread * 1000, 1).tolist(),
                )
        pose = np.eye(4)
        pose[:3, 3] = centroid
        self._history = [pose]
        self.frame, self.fitness, self.inlier_rmse = 0, 1.0, 0.0
        return matrix_to_pose(pose)

    def track(self, cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        self._require_init()
        pts = check_cloud(cloud_world)
        self.frame = frame = self.frame + 1
        self._check_size(pts, frame)
        cfg, reg = self.config, self._o3d.pipelines.registration
        last = self._history[-1]
        predicted = (
            last @ np.linalg.inv(self._history[-2]) @ last
            if (cfg.constant_velocity and len(self._history) > 1)
            else last
        )
        world_to_object = np.linalg.inv(predicted)
        source = self._cloud(pts)
        result = None
        for scale, model in zip(self._scales, self._models, strict=True):
            frame_cloud = source.voxel_down_sample(cfg.voxel_size_m * scale)
            if scale == 1.0 and len(frame_cloud.points) < MIN_DOWNSAMPLED_POINTS:
                raise TrackingLostError(
                    f"icp tracker lost the object at frame {frame}: its {pts.shape[0]} points downsample to "
                    f"{len(frame_cloud.points)} at voxel {cfg.voxel_size_m} m, too few to register (a speck, "
                    "not the object). Re-detect it and call reset() + init().",
                    backend=self.name,
                    frame=frame,
                    num_points=int(pts.shape[0]),
                )
            result = reg.registration_icp(
                frame_cloud,
                model,
                cfg.correspondence_m * scale,
                world_to_object,
                reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=cfg.correspondence_m * scale / 2))
                if self.estimation == "point_to_plane"
                else reg.TransformationEstimationPointToPoint(),
                reg.ICPConvergenceCriteria(max_iteration=cfg.max_iterations),
            )
            world_to_object = np.asarray(result.transformation)
        fitness, rmse = float(result.fitness), float(result.inlier_rmse)
        lost = fitness < cfg.min_fitness or (
            cfg.max_inlier_rmse_m is not None and rmse > cfg.max_inlier_rmse_m
        )
        if lost:
            raise TrackingLostError(
                f"icp tracker lost the object at frame {frame}: fitness {fitness:.3f} "
                f"(min_fitness={cfg.min_fitness}), inlier RMSE {rmse * 1000:.2f} mm"
                + (
                    f" (max {cfg.max_inlier_rmse_m * 1000:.2f} mm)"
                    if cfg.max_inlier_rmse_m is not None
                    else ""
                )
                + f", {pts.shape[0]} points. The cloud no longer matches the first frame's object (wrong "
                "segment, large occlusion, fast motion or a new side in view): re-detect and call reset() + "
                "init(), or raise max_correspondence_m / coarse_scale for faster motion.",
                backend=self.name,
                frame=frame,
                num_points=int(pts.shape[0]),
                fitness=fitness,
                inlier_rmse=rmse,
            )
        pose = np.linalg.inv(world_to_object)
        self._history = [last, pose]
        self.fitness, self.inlier_rmse = fitness, rmse
        logger.debug("icp frame %d: fitness %.3f, rmse %.2f mm", frame, fitness, rmse * 1000)
        return matrix_to_pose(pose)


FOUNDATIONPOSE_HELP = (
    "The foundationpose tracker is an optional external backend that cannot be pip-installed: FoundationPose "
    "(github.com/NVlabs/FoundationPose) is not on PyPI, runs only on CUDA GPUs (nvdiffrast and CUDA "
    "extensions compiled from source) and is released under the NVIDIA Source Code License (non-commercial "
    "research use only). To plug it in: clone it, build its extensions and download its weights as its "
    "README says, then set `repo_dir` to the checkout (it must contain estimater.py and weights/) or put "
    "it on PYTHONPATH. Without a GPU use the tracker type 'icp'."
)


class FoundationPoseTracker(PoseTracker):
    """Adapter to NVIDIA FoundationPose (model-based registration + tracking), imported lazily.

    FoundationPose works on images, not on clouds: `init` and `track` need the `RGBDView` (rgb, depth in
    metres, K, camera-to-world; `init` also the object mask) and ignore the cloud argument except for
    its size check. It estimates the pose of the *mesh* frame in the camera (`register` on the first
    frame, `track_one` afterwards); the adapter returns it in the world frame (cam_to_world @ ob_in_cam).
    It has no fitness measure: `fitness` / `inlier_rmse` stay None, and only non-finite poses and
    too-small clouds are reported as lost.

    This adapter was written against the public FoundationPose API (`FoundationPose(model_pts,
    model_normals, mesh, scorer, refiner, glctx, debug, debug_dir)`, `register(K, rgb, depth, ob_mask,
    iteration)`, `track_one(rgb, depth, K, iteration)`) and is not exercised by this project's tests
    (no CUDA build of FoundationPose is available to them); only its error paths are.
    """

    def __init__(self, config: FoundationPoseTrackerConfig):
        super().__init__()
        self.config = config
        if config.repo_dir is not None:
            repo = Path(config.repo_dir)
            if not (repo / "estimater.py").is_file():
                raise ImportError(f"repo_dir={repo} holds no estimater.py. {FOUNDATIONPOSE_HELP}")
            if str(repo) not in sys.path:
                sys.path.insert(0, str(repo))
        try:
            import nvdiffrast.torch as dr
            from estimater import FoundationPose, PoseRefinePredictor, ScorePredictor
        except ImportError as e:
            raise ImportError(f"{FOUNDATIONPOSE_HELP} (import failed: {e})") from e
        import torch
        import trimesh

        if not torch.cuda.is_available():
            raise RuntimeError(f"FoundationPose needs a CUDA GPU and torch sees none. {FOUNDATIONPOSE_HELP}")
        mesh_path = Path(config.mesh_path)
        if not mesh_path.is_file():
            raise FileNotFoundError(f"foundationpose tracker: mesh_path={mesh_path} does not exist.")
        mesh = trimesh.load(mesh_path, force="mesh")
        debug_dir = config.debug_dir or tempfile.mkdtemp(prefix="affordtraj_foundationpose_")
        self._estimator = FoundationPose(
            model_pts=mesh.vertices,
            model_normals=mesh.vertex_normals,
            mesh=mesh,
            scorer=ScorePredictor(),
            refiner=PoseRefinePredictor(),
            glctx=dr.RasterizeCudaContext(),
            debug=0,
            debug_dir=debug_dir,
        )

    def _view(self, view: RGBDView | None, need_mask: bool) -> RGBDView:
        if view is None or view.depth is None or (need_mask and view.mask is None):
            raise ValueError(
                "The foundationpose tracker needs the RGB-D view: pass view=RGBDView(rgb, mask, depth_m, K, "
                "cam_to_world) to init() (with the object mask) and track()."
            )
        return view

    def _to_world(self, ob_in_cam: np.ndarray, view: RGBDView, frame: int, n: int) -> np.ndarray:
        ob_in_cam = np.asarray(ob_in_cam, dtype=np.float64).reshape(4, 4)
        if not np.isfinite(ob_in_cam).all():
            raise TrackingLostError(
                f"foundationpose tracker lost the object at frame {frame}: it returned a non-finite pose.",
                backend=self.name,
                frame=frame,
                num_points=n,
            )
        return matrix_to_pose(np.asarray(view.cam_to_world, dtype=np.float64) @ ob_in_cam)

    def init(self, first_cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        pts = check_cloud(first_cloud_world, "first_cloud_world")
        view = self._view(view, need_mask=True)
        self.reset()
        self._check_size(pts, 0)
        ob_in_cam = self._estimator.register(
            K=np.asarray(view.intrinsics, np.float64),
            rgb=view.rgb,
            depth=np.asarray(view.depth, np.float32),
            ob_mask=np.asarray(view.mask, bool),
            iteration=self.config.register_iterations,
        )
        pose = self._to_world(ob_in_cam, view, 0, pts.shape[0])
        self.frame = 0
        return pose

    def track(self, cloud_world: np.ndarray, view: RGBDView | None = None) -> np.ndarray:
        self._require_init()
        pts = check_cloud(cloud_world)
        view = self._view(view, need_mask=False)
        self.frame = frame = self.frame + 1
        self._check_size(pts, frame)
        ob_in_cam = self._estimator.track_one(
            rgb=view.rgb,
            depth=np.asarray(view.depth, np.float32),
            K=np.asarray(view.intrinsics, np.float64),
            iteration=self.config.track_iterations,
        )
        return self._to_world(ob_in_cam, view, frame, pts.shape[0])


#: Tracker classes by registered config type.
TRACKERS: dict[str, type[PoseTracker]] = {
    "icp": IcpPoseTracker,
    "foundationpose": FoundationPoseTracker,
}
