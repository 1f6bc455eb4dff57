"""Target-object segmentation from one RGB-D frame: `Segmenter.segment(rgb, depth_m, prompt) -> mask`.

Backends (configurations in `configs.py`, built by `make_segmenter`):

* `TabletopSegmenter` ("tabletop", default, weight-free): table plane + Euclidean clusters above it,
  the prompt picks a cluster by colour / size / position.
* `GroundingDinoSamSegmenter` ("grounding_dino_sam"): open-vocabulary boxes from Grounding DINO, the
  best box turned into a mask by SAM, both from local transformers checkpoints. On a CPU the real
  models take seconds per frame: run it on an episode's first frame and follow the object with a
  `PoseTracker` (or use a GPU via `device`).

Every backend returns an (H, W) bool mask or raises `ObjectLostError` (no detection, empty mask, mask
below `min_mask_pixels`); bad inputs raise ValueError.
"""

import abc
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geometry.camera import PinholeCamera, depth_to_meters
from .configs import GroundingDinoSamSegmenterConfig, SegmenterConfig, TabletopSegmenterConfig
from .errors import ObjectLostError
from .tabletop import COLOR_NAMES, color_names, fit_table_plane, parse_tabletop_prompt, voxel_clusters

logger = logging.getLogger(__name__)

PERCEPTION_EXTRA = "pip install 'lerobot_policy_affordtraj[perception]'"


def check_rgbd(rgb: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate one frame: rgb (H, W, 3) uint8 and depth (H, W) or (H, W, 1) metres
    -> (rgb, depth (H, W) float32)."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            "rgb must be (H, W, 3) uint8 (LeRobot camera frames are HWC uint8 RGB), "
            f"got {rgb.shape} {rgb.dtype}."
        )
    depth = np.asarray(depth_m)
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(
            f"depth_m must be float metres, got dtype {depth.dtype}: convert raw depth first, e.g. "
            "geometry.camera.depth_to_meters(depth_uint16_mm, depth_scale=0.001)."
        )
    depth = depth_to_meters(depth)
    if depth.shape != rgb.shape[:2]:
        raise ValueError(
            f"depth_m {depth.shape} and rgb {rgb.shape[:2]} differ in size: align depth to colour first."
        )
    with np.errstate(invalid="ignore"):
        if (depth < 0).any():
            raise ValueError("depth_m has negative values: depth is metres >= 0 (0 = no return).")
    return rgb, depth


class Segmenter(abc.ABC):
    """Finds the prompted object in one aligned RGB-D frame.

    Attributes:
        config: The backend's configuration (`config.type` is its registered name).
    """

    config: SegmenterConfig

    @property
    def name(self) -> str:
        return self.config.type

    @abc.abstractmethod
    def segment(
        self, rgb: np.ndarray, depth_m: np.ndarray, prompt: str, camera: PinholeCamera | None = None
    ) -> np.ndarray:
        """Mask of the object the prompt names.

        Args:
            rgb: (H, W, 3) uint8 colour image.
            depth_m: (H, W) (or (H, W, 1)) float32 depth in metres aligned to `rgb`; 0 = no return.
            prompt: What to segment; its meaning depends on the backend.
            camera: Intrinsics / extrinsics of this frame, for backends that use geometry (overrides
                the one given at construction).
        Returns:
            (H, W) bool mask.
        Raises:
            ObjectLostError: nothing matching the prompt was found, or the mask is too small.
            ValueError: malformed inputs or prompt.
        """

    def _final_mask(self, mask: np.ndarray, prompt: str, found: str) -> np.ndarray:
        pixels = int(mask.sum())
        if pixels == 0:
            raise ObjectLostError(
                f"{self.name} segmenter: the mask for prompt {prompt!r} is empty ({found}). Check that the "
                "object is in view and has valid depth, or rephrase the prompt.",
                backend=self.name,
                prompt=prompt,
            )
        if pixels < self.config.min_mask_pixels:
            raise ObjectLostError(
                f"{self.name} segmenter: the mask for prompt {prompt!r} has {pixels} pixels, fewer than "
                f"min_mask_pixels={self.config.min_mask_pixels} ({found}). The object is (nearly) out of "
                "view or occluded; move the camera or object, or lower min_mask_pixels for small objects.",
                backend=self.name,
                prompt=prompt,
            )
        margin = self.config.border_margin_px
        if margin is not None:
            h, w = mask.shape
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            if (
                rows[0] <= margin
                or cols[0] <= margin
                or rows[-1] >= h - 1 - margin
                or cols[-1] >= w - 1 - margin
            ):
                raise ObjectLostError(
                    f"{self.name} segmenter: the mask for prompt {prompt!r} reaches the image border "
                    f"(rows {rows[0]}..{rows[-1]}, columns {cols[0]}..{cols[-1]} of {h}x{w}, "
                    f"border_margin_px={margin}; {found}): the object is cut by the image edge. Keep it "
                    "in view, or set border_margin_px=None.",
                    backend=self.name,
                    prompt=prompt,
                )
        return mask


# --------------------------------------------------------------------------------------------------
# Tabletop (weight-free)
# --------------------------------------------------------------------------------------------------


@dataclass
class TabletopCluster:
    """One cluster above the table (reported in errors and `TabletopSegmenter.last_clusters`).

    Attributes:
        pixels: Number of pixels.
        voxels: Occupied voxels (visible surface, the "largest" criterion).
        centroid: (3,) world centroid of its points.
        mean_rgb: (3,) mean colour, 0..255.
        dominant_color: The most frequent colour name of its pixels, and its fraction.
    """

    pixels: int
    voxels: int
    centroid: np.ndarray
    mean_rgb: np.ndarray
    dominant_color: tuple[str, float]

    def describe(self) -> str:
        c, rgb = np.round(self.centroid, 3).tolist(), np.round(self.mean_rgb).astype(int).tolist()
        return (
            f"{self.pixels} px / {self.voxels} voxels at {c}, mean RGB {rgb}, "
            f"mostly {self.dominant_color[0]} ({self.dominant_color[1]:.0%})"
        )


class TabletopSegmenter(Segmenter):
    """Objects on a table from depth geometry; the prompt chooses among the objects found.

    Per frame: back-project the depth (world frame, via the camera), fit the table plane by RANSAC
    (or use `config.table_plane`), keep the points `min_height_m`..`max_height_m` above it (the camera's
    side) and inside the optional workspace box, cluster them (connected occupied voxels of
    `cluster_voxel_m`), drop clusters under `min_cluster_pixels`, and return the pixels of the cluster
    the prompt selects.

    Prompt grammar (case-insensitive; other words, such as object names, are ignored):

    * one colour word, a filter: clusters in which at least `min_color_fraction` of the pixels carry that
      colour name (`tabletop.COLOR_NAMES`, per-pixel HSV rules: red, orange, yellow, green, cyan, blue,
      purple/violet, magenta/pink, white, gray/grey, black);
    * "nearest x y z" (also "nearest to (x, y, z)"), a ranking: the cluster whose centroid is closest to
      that world point (metres);
    * "largest" / "biggest", a ranking: the cluster with the most occupied voxels (the default ranking).

    So "red cube" = the largest mostly-red object, "largest" = the largest object, "nearest 0.4 0 0.05"
    = the object closest to that point, "blue nearest 0.4 0 0.05" = the blue object closest to it.
    A prompt with none of these words is a ValueError (it would silently pick an arbitrary object).

    Args:
        config: `TabletopSegmenterConfig`.
        camera: Default `PinholeCamera` (K + camera-to-world); `segment(..., camera=)` overrides it.
    """

    def __init__(self, config: TabletopSegmenterConfig | None = None, camera: PinholeCamera | None = None):
        self.config = config if config is not None else TabletopSegmenterConfig()
        self.camera = camera
        #: Diagnostics of the last `segment` call: the clusters kept and the (oriented) table plane.
        self.last_clusters: list[TabletopCluster] = []
        self.last_plane: np.ndarray | None = None

    def segment(
        self, rgb: np.ndarray, depth_m: np.ndarray, prompt: str, camera: PinholeCamera | None = None
    ) -> np.ndarray:
        cfg = self.config
        query = parse_tabletop_prompt(prompt)
        rgb, depth = check_rgbd(rgb, depth_m)
        camera = camera if camera is not None else self.camera
        if camera is None:
            raise ValueError(
                "The tabletop segmenter needs the camera geometry: "
                "pass camera=PinholeCamera(K, cam_to_world) to TabletopSegmenter(...) or to segment(...)."
            )
        h, w = depth.shape
        xyz, valid = camera.back_project(depth)
        if cfg.max_depth_m is not None:
            valid &= depth.reshape(-1) <= cfg.max_depth_m
        pixel_index = np.flatnonzero(valid)
        points = xyz[pixel_index]
        if points.shape[0] < 3:
            raise ObjectLostError(
                f"tabletop segmenter: prompt {prompt!r}: only {points.shape[0]} pixels have depth "
                f"(max_depth_m={cfg.max_depth_m}); check the depth stream and its alignment to colour.",
                backend=self.name,
                prompt=prompt,
            )
        plane = self._table_plane(points, camera, prompt)
        height = points @ plane[:3] + plane[3]
        above = height >= cfg.min_height_m
        if cfg.max_height_m is not None:
            above &= height <= cfg.max_height_m
        if cfg.workspace_min is not None:
            above &= np.all((points >= cfg.workspace_min) & (points <= cfg.workspace_max), axis=1)
        candidates = np.flatnonzero(above)
        if candidates.size == 0:
            raise ObjectLostError(
                f"tabletop segmenter: prompt {prompt!r}: no point lies {cfg.min_height_m} m or more above "
                f"the table plane {np.round(plane, 4).tolist()}"
                + (
                    f" inside the workspace box {cfg.workspace_min}..{cfg.workspace_max}"
                    if cfg.workspace_min
                    else ""
                )
                + ". The object left the view or the workspace box; "
                "check the camera and the workspace bounds.",
                backend=self.name,
                prompt=prompt,
            )
        object_xyz = points[candidates]
        labels, voxels = voxel_clusters(object_xyz, cfg.cluster_voxel_m)
        pixels = np.bincount(labels, minlength=voxels.size)
        colours = rgb.reshape(-1, 3)[pixel_index[candidates]]
        names = color_names(colours)
        keep = np.flatnonzero(pixels >= cfg.min_cluster_pixels)
        clusters = []
        for c in keep:
            members = labels == c
            counts = np.bincount(names[members], minlength=len(COLOR_NAMES))
            top = int(np.argmax(counts))
            clusters.append(
                TabletopCluster(
                    pixels=int(pixels[c]),
                    voxels=int(voxels[c]),
                    centroid=object_xyz[members].mean(0),
                    mean_rgb=colours[members].mean(0),
                    dominant_color=(COLOR_NAMES[top], counts[top] / pixels[c]),
                )
            )
        self.last_clusters = clusters
        chosen = self._choose(query, keep, labels, names, pixels, clusters, prompt)
        mask = np.zeros(h * w, dtype=bool)
        mask[pixel_index[candidates[labels == keep[chosen]]]] = True
        return self._final_mask(mask.reshape(h, w), prompt, f"cluster {clusters[chosen].describe()}")

    def _table_plane(self, points: np.ndarray, camera: PinholeCamera, prompt: str) -> np.ndarray:
        cfg = self.config
        if cfg.table_plane is not None:
            plane = np.asarray(cfg.table_plane, dtype=np.float64)
            plane = plane / np.linalg.norm(plane[:3])
        else:
            fit = fit_table_plane(
                points,
                threshold=cfg.plane_threshold_m,
                iterations=cfg.ransac_iterations,
                sample_points=cfg.ransac_sample_points,
                normal_hint=None if cfg.table_normal is None else np.asarray(cfg.table_normal, np.float64),
                max_tilt_deg=cfg.max_table_tilt_deg,
                rng=np.random.default_rng(cfg.seed),
            )
            fraction = 0.0 if fit is None else fit[1]
            if fit is None or fraction < cfg.min_table_inlier_fraction:
                raise ObjectLostError(
                    f"tabletop segmenter: prompt {prompt!r}: no table plane found"
                    + (
                        f" within {cfg.max_table_tilt_deg} deg of table_normal={cfg.table_normal}"
                        if cfg.table_normal
                        else ""
                    )
                    + f" (best plane holds {fraction:.1%} of {points.shape[0]} depth points, "
                    f"min_table_inlier_fraction={cfg.min_table_inlier_fraction}). Check that the table is "
                    "in view and cam_to_world maps into a frame whose z is up (or set table_normal=None), "
                    "or give table_plane explicitly.",
                    backend=self.name,
                    prompt=prompt,
                )
            plane = fit[0]
        if plane[:3] @ camera.position + plane[3] < 0:  # "above" = the camera's side of the table
            plane = -plane
        self.last_plane = plane
        return plane

    def _choose(self, query, keep, labels, names, pixels, clusters, prompt) -> int:
        cfg = self.config
        if not clusters:
            raise ObjectLostError(
                f"tabletop segmenter: prompt {prompt!r}: points above the table form no cluster of at least "
                f"min_cluster_pixels={cfg.min_cluster_pixels} pixels ({int(pixels.sum())} pixels in "
                f"{pixels.size} specks). The object is out of view or too small at this distance.",
                backend=self.name,
                prompt=prompt,
            )
        order = list(range(len(clusters)))
        if query.color is not None:
            colour = COLOR_NAMES.index(query.color)
            fractions = [float(np.mean(names[labels == keep[i]] == colour)) for i in order]
            order = [i for i in order if fractions[i] >= cfg.min_color_fraction]
            if not order:
                found = "; ".join(f"#{i}: {c.describe()}" for i, c in enumerate(clusters[:8]))
                raise ObjectLostError(
                    f"tabletop segmenter: prompt {prompt!r}: none of the {len(clusters)} objects above the "
                    f"table is {query.color} (needs >= {cfg.min_color_fraction:.0%} {query.color} pixels; "
                    f"found {found}). Check the lighting / white balance, lower min_color_fraction, or "
                    "select by 'largest' / 'nearest x y z'.",
                    backend=self.name,
                    prompt=prompt,
                )
        if query.ranking == "nearest":
            target = np.asarray(query.nearest)
            return min(order, key=lambda i: float(np.linalg.norm(clusters[i].centroid - target)))
        return max(order, key=lambda i: (clusters[i].voxels, clusters[i].pixels))


# --------------------------------------------------------------------------------------------------
# Grounding DINO + SAM (transformers, local weights)
# --------------------------------------------------------------------------------------------------


@dataclass
class Detection:
    """One Grounding DINO detection.

    Attributes:
        box: (4,) [x0, y0, x1, y1] in pixels of the input image.
        score: Detection confidence in [0, 1].
        label: The prompt words the box matched (from `text_threshold`).
    """

    box: np.ndarray
    score: float
    label: str


def detector_text(prompt: str) -> str:
    """Grounding DINO's query form: lowercase, ending in '.' (several phrases: 'a red cube. a mug.')."""
    if not isinstance(prompt, str) or not prompt.strip():
        raise ValueError("prompt must be a non-empty text naming the object, e.g. 'red cube'.")
    text = prompt.strip().lower()
    return text if text.endswith(".") else text + "."


class GroundingDinoSamSegmenter(Segmenter):
    """Open-vocabulary segmentation: Grounding DINO boxes for the prompt, SAM mask of the best box.

    The prompt is an object description ("red cube", "the mug's handle"); it is lowercased and ended
    with '.' as Grounding DINO expects. The highest-scoring box above `box_threshold` is passed to SAM
    (single-mask output); pixels without depth are removed (`drop_invalid_depth`).

    Args:
        config: `GroundingDinoSamSegmenterConfig` (local model directories, thresholds, device).
    """

    def __init__(self, config: GroundingDinoSamSegmenterConfig):
        try:
            import torch
            from transformers import AutoProcessor, GroundingDinoForObjectDetection, SamModel, SamProcessor
        except ImportError as e:  # pragma: no cover - depends on the install
            raise ImportError(
                f"The grounding_dino_sam segmenter needs transformers: {PERCEPTION_EXTRA}"
            ) from e
        self.config = config
        self._torch = torch
        detector_dir = self._model_dir(
            config.resolved_detector_dir,
            "detector_dir",
            "a GroundingDinoForObjectDetection (e.g. a local snapshot of IDEA-Research/grounding-dino-tiny)",
        )
        sam_dir = self._model_dir(
            config.resolved_sam_dir, "sam_dir", "a SamModel (e.g. a local snapshot of facebook/sam-vit-base)"
        )
        self.detector = GroundingDinoForObjectDetection.from_pretrained(detector_dir, local_files_only=True)
        self.detector = self.detector.to(config.device).eval()
        self.detector_processor = AutoProcessor.from_pretrained(detector_dir, local_files_only=True)
        self.sam = SamModel.from_pretrained(sam_dir, local_files_only=True).to(config.device).eval()
        self.sam_processor = SamProcessor.from_pretrained(sam_dir, local_files_only=True)

    def _model_dir(self, path: Path, field: str, what: str) -> Path:
        if not (path / "config.json").is_file():
            via = field if getattr(self.config, field) is not None else f"model_dir/{path.name}"
            raise FileNotFoundError(
                f"grounding_dino_sam segmenter: no model in {path} (config.json missing; set by `{via}`). It "
                f"must be a directory written by save_pretrained holding {what}; nothing is downloaded."
            )
        return path

    def detect(self, rgb: np.ndarray, prompt: str, box_threshold: float | None = None) -> list[Detection]:
        """Grounding DINO detections for the prompt with score > `box_threshold` (default: the config's),
        best first."""
        torch = self._torch
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}.")
        threshold = self.config.box_threshold if box_threshold is None else box_threshold
        inputs = self.detector_processor(images=rgb, text=detector_text(prompt), return_tensors="pt")
        inputs = inputs.to(self.config.device)
        with torch.no_grad():
            outputs = self.detector(**inputs)
        result = self.detector_processor.post_process_grounded_object_detection(
            outputs,
            inputs["input_ids"],
            threshold=threshold,
            text_threshold=self.config.text_threshold,
            target_sizes=[rgb.shape[:2]],
        )[0]
        scores = result["scores"].float().cpu().numpy()
        boxes = result["boxes"].float().cpu().numpy()
        order = np.argsort(-scores, kind="stable")
        return [
            Detection(box=boxes[i], score=float(scores[i]), label=str(result["text_labels"][i]))
            for i in order
        ]

    def segment(
        self, rgb: np.ndarray, depth_m: np.ndarray, prompt: str, camera: PinholeCamera | None = None
    ) -> np.ndarray:
        torch = self._torch
        rgb, depth = check_rgbd(rgb, depth_m)
        detections = self.detect(rgb, prompt, box_threshold=0.0)
        passing = [d for d in detections if d.score > self.config.box_threshold]
        if not passing:
            best = (
                f"the best box scored {detections[0].score:.3f} ({detections[0].label!r})"
                if detections
                else "the detector returned no box"
            )
            raise ObjectLostError(
                f"grounding_dino_sam segmenter: no detection for prompt {detector_text(prompt)!r} above "
                f"box_threshold={self.config.box_threshold}: {best}. Try a shorter noun phrase ('red cube'), "
                "check that the object is in view, or lower box_threshold.",
                backend=self.name,
                prompt=prompt,
            )
        best = passing[0]
        x0, y0, x1, y1 = best.box.tolist()
        inputs = self.sam_processor(images=rgb, input_boxes=[[[x0, y0, x1, y1]]], return_tensors="pt")
        inputs = inputs.to(self.config.device)
        with torch.no_grad():
            outputs = self.sam(**inputs, multimask_output=False)
        masks = self.sam_processor.image_processor.post_process_masks(
            outputs.pred_masks.cpu(),
            inputs["original_sizes"].cpu(),
            inputs["reshaped_input_sizes"].cpu(),
            mask_threshold=self.config.mask_threshold,
        )
        mask = masks[0][0, 0].numpy().astype(bool)
        if mask.shape != depth.shape:  # pragma: no cover - post_process_masks resizes to the original size
            raise RuntimeError(f"SAM returned a {mask.shape} mask for a {depth.shape} image.")
        found = f"box {np.round(best.box, 1).tolist()} score {best.score:.3f} label {best.label!r}"
        if self.config.drop_invalid_depth:
            total = int(mask.sum())
            mask &= np.isfinite(depth) & (depth > 0)
            found += f", {total} SAM pixels of which {int(mask.sum())} have depth"
        return self._final_mask(mask, prompt, found)


#: Segmenter classes by registered config type.
SEGMENTERS: dict[str, type[Segmenter]] = {
    "tabletop": TabletopSegmenter,
    "grounding_dino_sam": GroundingDinoSamSegmenter,
}
