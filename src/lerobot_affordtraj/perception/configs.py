"""Configurations of the perception backends (segmenters and pose trackers), LeRobot-style.

Each backend type is a dataclass registered under a type name (draccus choice registry, like LeRobot's
`CameraConfig`), so a command can take `--segmenter.type=tabletop --segmenter.min_height_m=0.01` or
`--tracker.type=icp`. This module only defines configurations: it imports no model, no open3d, no
transformers (importing the package stays light); the backends live in `segmentation.py` and
`tracking.py`.
"""

import abc
import math
from dataclasses import dataclass
from pathlib import Path

import draccus

#: Subdirectories of `GroundingDinoSamSegmenterConfig.model_dir`.
DETECTOR_SUBDIR = "grounding_dino"
SAM_SUBDIR = "sam"


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def _check_positive(owner: str, **values: float | None) -> None:
    for name, value in values.items():
        if value is not None:
            _require(
                math.isfinite(value) and value > 0, f"{owner}.{name} must be a positive number, got {value}."
            )


def _check_vector(owner: str, name: str, value, size: int) -> None:
    if value is None:
        return
    _require(
        len(value) == size and all(math.isfinite(float(v)) for v in value),
        f"{owner}.{name} must be {size} finite numbers, got {value}.",
    )


# --------------------------------------------------------------------------------------------------
# Segmenters
# --------------------------------------------------------------------------------------------------


@dataclass(kw_only=True)
class SegmenterConfig(draccus.ChoiceRegistry, abc.ABC):
    """Base of every segmenter configuration (`Segmenter.segment(rgb, depth_m, prompt) -> mask`).

    Args:
        min_mask_pixels: A final mask with fewer pixels than this is reported as the object being lost
            (`ObjectLostError`) instead of being returned.
        border_margin_px: When set, a mask reaching within this many pixels of the image border is
            reported as lost too: the object is cut by the image edge, and the cloud of a truncated
            object can let ICP slide along its faces (a wrong pose with a good fitness). None: off.
    """

    min_mask_pixels: int = 100
    border_margin_px: int | None = None

    @property
    def type(self) -> str:
        return str(self.get_choice_name(self.__class__))

    @classmethod
    def default_choice_name(cls) -> str | None:
        return "tabletop"  # the weight-free CPU default (a command line may omit --<field>.type)

    def __post_init__(self):
        _require(
            isinstance(self.min_mask_pixels, int) and self.min_mask_pixels >= 1,
            f"{type(self).__name__}.min_mask_pixels must be an integer >= 1, got {self.min_mask_pixels}.",
        )
        _require(
            self.border_margin_px is None
            or (isinstance(self.border_margin_px, int) and self.border_margin_px >= 0),
            f"{type(self).__name__}.border_margin_px must be None or an integer >= 0, "
            f"got {self.border_margin_px}.",
        )


@SegmenterConfig.register_subclass("tabletop")
@dataclass(kw_only=True)
class TabletopSegmenterConfig(SegmenterConfig):
    """Weight-free segmentation of objects standing on a table, from depth (+ colour for the prompt).

    Depth is back-projected to the world frame, the table plane is fitted (RANSAC) or given, points
    above it (inside the optional workspace box) are clustered, and the prompt picks one cluster.
    The prompt grammar is documented on `TabletopSegmenter`.

    Args:
        table_plane: Known table plane (a, b, c, d) with a x + b y + c z + d = 0 in the world frame
            (any scale and sign: the camera's side is "above"). None fits the plane in every frame.
        table_normal: Expected direction of the table normal in the world frame (either sign), used to
            reject RANSAC planes that are walls or object faces. None accepts the largest plane,
            whatever its orientation (use it when the clouds are in the camera frame).
        max_table_tilt_deg: Largest angle (deg) between a plane hypothesis and `table_normal`.
        plane_threshold_m: RANSAC inlier distance to the plane (m).
        ransac_iterations: Number of RANSAC plane hypotheses.
        ransac_sample_points: Points (drawn with a fixed seed) that score the hypotheses; the winning
            plane is refit by least squares on all its inliers.
        min_table_inlier_fraction: The fitted plane must hold at least this fraction of the valid
            depth points, else no table is reported (`ObjectLostError`).
        min_height_m: Points at least this high above the table are object candidates (m); it cuts
            the table's noise and the object's lowest sliver.
        max_height_m: Points higher than this above the table are ignored (m); None keeps all.
        max_depth_m: Depth beyond this (m, camera z) is ignored everywhere (far walls and floor);
            None keeps every return.
        workspace_min: Lower corner (x, y, z) of a world-frame box object points must lie in; None: no box.
        workspace_max: Upper corner of that box (give both corners or neither).
        cluster_voxel_m: Clusters are the connected components of the occupied voxels of this size
            (26-neighbourhood): surfaces closer than one voxel always join, farther than 2*sqrt(3)
            voxels never do. Cluster size ("largest") is counted in occupied voxels, i.e. visible
            surface, independent of the distance to the camera.
        min_cluster_pixels: Clusters with fewer pixels are dropped as noise before the prompt chooses.
        min_color_fraction: A colour word selects clusters in which at least this fraction of the
            pixels has that colour name.
        seed: Seed of the RANSAC sampling (the result is deterministic for a given frame).
    """

    table_plane: tuple[float, float, float, float] | None = None
    table_normal: tuple[float, float, float] | None = (0.0, 0.0, 1.0)
    max_table_tilt_deg: float = 20.0
    plane_threshold_m: float = 0.006
    ransac_iterations: int = 100
    ransac_sample_points: int = 2000
    min_table_inlier_fraction: float = 0.05
    min_height_m: float = 0.01
    max_height_m: float | None = 0.5
    max_depth_m: float | None = None
    workspace_min: tuple[float, float, float] | None = None
    workspace_max: tuple[float, float, float] | None = None
    cluster_voxel_m: float = 0.01
    min_cluster_pixels: int = 30
    min_color_fraction: float = 0.3
    seed: int = 0

    def __post_init__(self):
        super().__post_init__()
        owner = type(self).__name__
        _check_vector(owner, "table_plane", self.table_plane, 4)
        if self.table_plane is not None:
            _require(
                math.hypot(*self.table_plane[:3]) > 1e-9,
                f"{owner}.table_plane (a, b, c, d) needs a non-zero normal (a, b, c), "
                f"got {self.table_plane}.",
            )
        _check_vector(owner, "table_normal", self.table_normal, 3)
        if self.table_normal is not None:
            _require(
                math.hypot(*self.table_normal) > 1e-9, f"{owner}.table_normal must be a non-zero vector."
            )
        _require(
            0 < self.max_table_tilt_deg <= 90,
            f"{owner}.max_table_tilt_deg must be in (0, 90], got {self.max_table_tilt_deg}.",
        )
        _check_positive(
            owner,
            plane_threshold_m=self.plane_threshold_m,
            cluster_voxel_m=self.cluster_voxel_m,
            max_height_m=self.max_height_m,
            max_depth_m=self.max_depth_m,
        )
        _require(self.min_height_m >= 0, f"{owner}.min_height_m must be >= 0, got {self.min_height_m}.")
        if self.max_height_m is not None:
            _require(
                self.max_height_m > self.min_height_m,
                f"{owner}.max_height_m ({self.max_height_m}) must exceed min_height_m ({self.min_height_m}).",
            )
        for name in ("ransac_iterations", "ransac_sample_points", "min_cluster_pixels"):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and value >= 1, f"{owner}.{name} must be an integer >= 1, got {value}."
            )
        _require(self.ransac_sample_points >= 3, f"{owner}.ransac_sample_points must be >= 3.")
        for name in ("min_table_inlier_fraction", "min_color_fraction"):
            value = getattr(self, name)
            _require(0 < value <= 1, f"{owner}.{name} must be in (0, 1], got {value}.")
        _require(
            (self.workspace_min is None) == (self.workspace_max is None),
            f"{owner}: give both workspace_min and workspace_max, or neither.",
        )
        _check_vector(owner, "workspace_min", self.workspace_min, 3)
        _check_vector(owner, "workspace_max", self.workspace_max, 3)
        if self.workspace_min is not None:
            _require(
                all(lo < hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)),
                f"{owner}: workspace_min {self.workspace_min} must be below workspace_max "
                f"{self.workspace_max} on every axis.",
            )


@SegmenterConfig.register_subclass("grounding_dino_sam")
@dataclass(kw_only=True)
class GroundingDinoSamSegmenterConfig(SegmenterConfig):
    """Text-prompted segmentation: Grounding DINO (prompt -> boxes), then SAM (best box -> mask).

    Weights are read from local directories only (`from_pretrained(dir, local_files_only=True)`;
    nothing is downloaded). Either one `model_dir` holding two subdirectories, `grounding_dino/`
    (a `GroundingDinoForObjectDetection` + its processor, e.g. a snapshot of
    IDEA-Research/grounding-dino-tiny) and `sam/` (a `SamModel` + `SamProcessor`, e.g. a snapshot of
    facebook/sam-vit-base), or the two directories given separately (`detector_dir`, `sam_dir`),
    which override the subdirectories.

    Args:
        model_dir: Directory with the `grounding_dino/` and `sam/` subdirectories.
        detector_dir: Grounding DINO directory (config.json, weights, processor and tokenizer files).
        sam_dir: SAM directory (config.json, weights, processor config).
        box_threshold: Detections need a score (max sigmoid over the prompt's tokens) above this.
        text_threshold: Token-score threshold of the detection's text label (the label is reported,
            it does not select).
        mask_threshold: SAM mask logit threshold (0 = SAM's own).
        drop_invalid_depth: Remove mask pixels without a depth return (0 / non-finite), so the mask
            only holds pixels that make points; the minimum size is checked after that.
        device: Torch device of both models ("cpu", "cuda", ...).
    """

    model_dir: str | None = None
    detector_dir: str | None = None
    sam_dir: str | None = None
    box_threshold: float = 0.35
    text_threshold: float = 0.25
    mask_threshold: float = 0.0
    drop_invalid_depth: bool = True
    device: str = "cpu"

    def __post_init__(self):
        super().__post_init__()
        owner = type(self).__name__
        _require(
            self.model_dir is not None or (self.detector_dir is not None and self.sam_dir is not None),
            f"{owner} needs model_dir (with '{DETECTOR_SUBDIR}/' and '{SAM_SUBDIR}/' subdirectories) or both "
            "detector_dir and sam_dir: local directories written by save_pretrained (nothing is downloaded).",
        )
        for name in ("box_threshold", "text_threshold"):
            value = getattr(self, name)
            _require(0 <= value < 1, f"{owner}.{name} must be in [0, 1), got {value}.")
        _require(math.isfinite(self.mask_threshold), f"{owner}.mask_threshold must be finite.")

    @property
    def resolved_detector_dir(self) -> Path:
        return (
            Path(self.detector_dir)
            if self.detector_dir is not None
            else Path(self.model_dir) / DETECTOR_SUBDIR
        )

    @property
    def resolved_sam_dir(self) -> Path:
        return Path(self.sam_dir) if self.sam_dir is not None else Path(self.model_dir) / SAM_SUBDIR


# --------------------------------------------------------------------------------------------------
# Pose trackers
# --------------------------------------------------------------------------------------------------


@dataclass(kw_only=True)
class PoseTrackerConfig(draccus.ChoiceRegistry, abc.ABC):
    """Base of every pose-tracker configuration (`init(cloud) -> pose`, `track(cloud) -> pose`).

    Args:
        min_points: A frame whose object cloud has fewer points is reported as lost
            (`TrackingLostError`) without registering it.
    """

    min_points: int = 50

    @property
    def type(self) -> str:
        return str(self.get_choice_name(self.__class__))

    @classmethod
    def default_choice_name(cls) -> str | None:
        return "icp"  # the CPU default

    def __post_init__(self):
        _require(
            isinstance(self.min_points, int) and self.min_points >= 3,
            f"{type(self).__name__}.min_points must be an integer >= 3, got {self.min_points}.",
        )


@PoseTrackerConfig.register_subclass("icp")
@dataclass(kw_only=True)
class IcpPoseTrackerConfig(PoseTrackerConfig):
    """Model-free tracking by point-to-plane ICP (open3d, CPU) against the first frame's object cloud.

    The object frame: origin at the centroid of the first (partial, single-view) object cloud, axes
    parallel to the world axes, so `init` returns [centroid, 1, 0, 0, 0]. Later poses are that frame
    carried by the object's measured rigid motion.

    Args:
        voxel_size_m: Voxel size (m) the model and every frame are downsampled to.
        max_correspondence_m: Largest point-pair distance (m) ICP uses, and that counts for the fitness.
            None: 3 x voxel_size_m.
        coarse_scale: A first ICP pass runs at voxel size, correspondence distance and normal radius
            multiplied by this (wider basin for fast motion); None skips it.
        normal_radius_m: Radius (m) of the model's normal estimation; None: 3 x voxel_size_m.
        max_iterations: ICP iterations per pass.
        min_fitness: A frame is lost when fewer than this fraction of its downsampled points have a
            model point within the correspondence distance after registration.
        max_inlier_rmse_m: A frame is also lost when the RMS correspondence distance (m) exceeds this;
            None disables the check.
        constant_velocity: Start ICP from the pose extrapolated with the last frame-to-frame motion
            (else from the last pose).
        estimation: "point_to_plane", "point_to_point", or "auto": point-to-plane unless the first
            cloud is (nearly) planar — one face seen head-on — where point-to-plane cannot see in-plane
            motion at all (every normal is the same) and would silently report a still object;
            point-to-point then registers the face's outline.
        planar_ratio: "auto" calls a cloud planar when its smallest principal spread (standard deviation)
            is below this fraction of its middle one.
    """

    voxel_size_m: float = 0.004
    max_correspondence_m: float | None = None
    coarse_scale: float | None = 3.0
    normal_radius_m: float | None = None
    max_iterations: int = 30
    min_fitness: float = 0.5
    max_inlier_rmse_m: float | None = None
    constant_velocity: bool = True
    estimation: str = "auto"
    planar_ratio: float = 0.05

    def __post_init__(self):
        super().__post_init__()
        owner = type(self).__name__
        _require(
            self.estimation in ("auto", "point_to_plane", "point_to_point"),
            f"{owner}.estimation must be 'auto', 'point_to_plane' or 'point_to_point', "
            f"got {self.estimation!r}.",
        )
        _require(
            0 < self.planar_ratio < 1, f"{owner}.planar_ratio must be in (0, 1), got {self.planar_ratio}."
        )
        _check_positive(
            owner,
            voxel_size_m=self.voxel_size_m,
            max_correspondence_m=self.max_correspondence_m,
            normal_radius_m=self.normal_radius_m,
            max_inlier_rmse_m=self.max_inlier_rmse_m,
        )
        if self.coarse_scale is not None:
            _require(
                self.coarse_scale > 1, f"{owner}.coarse_scale must be > 1 (or None), got {self.coarse_scale}."
            )
        _require(
            isinstance(self.max_iterations, int) and self.max_iterations >= 1,
            f"{owner}.max_iterations must be an integer >= 1, got {self.max_iterations}.",
        )
        _require(0 < self.min_fitness <= 1, f"{owner}.min_fitness must be in (0, 1], got {self.min_fitness}.")

    @property
    def correspondence_m(self) -> float:
        return self.max_correspondence_m if self.max_correspondence_m is not None else 3 * self.voxel_size_m

    @property
    def normal_radius(self) -> float:
        return self.normal_radius_m if self.normal_radius_m is not None else 3 * self.voxel_size_m


@PoseTrackerConfig.register_subclass("foundationpose")
@dataclass(kw_only=True)
class FoundationPoseTrackerConfig(PoseTrackerConfig):
    """NVIDIA FoundationPose (model-based 6-D pose registration + tracking) as an external backend.

    Not installable from PyPI: CUDA-only (nvdiffrast and compiled CUDA extensions), weights from its
    authors, NVIDIA Source Code License (non-commercial research use). See `FoundationPoseTracker`.

    Args:
        mesh_path: Mesh of the object (.obj/.ply/.stl, metres), whose frame is the reported object frame.
        repo_dir: A FoundationPose checkout (holding `estimater.py` and `weights/`), put on `sys.path`;
            None when its modules are importable already.
        register_iterations: Refinement iterations of the first-frame registration.
        track_iterations: Refinement iterations per tracked frame.
        debug_dir: Directory FoundationPose insists on creating for its debug output; None: a new
            temporary directory.
    """

    mesh_path: str | None = None
    repo_dir: str | None = None
    register_iterations: int = 5
    track_iterations: int = 2
    debug_dir: str | None = None

    def __post_init__(self):
        super().__post_init__()
        owner = type(self).__name__
        _require(
            bool(self.mesh_path),
            f"{owner}.mesh_path is required: FoundationPose tracks a known "
            "object mesh (.obj/.ply/.stl, metres).",
        )
        for name in ("register_iterations", "track_iterations"):
            value = getattr(self, name)
            _require(
                isinstance(value, int) and value >= 1, f"{owner}.{name} must be an integer >= 1, got {value}."
            )
