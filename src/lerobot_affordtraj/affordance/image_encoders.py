"""Appearance embeddings z of object crops, behind one interface.

* `ColorShapeEncoder`: weight-free (HSV colour histogram inside the mask + Hu moments of the mask);
  runs anywhere, offline, no download.
* `CLIPImageEncoder`: transformers `CLIPVisionModelWithProjection` from a local directory
  (`from_pretrained(local_dir, local_files_only=True)`); the paper's choice.

Every encoder maps a batch of RGB crops (B, S, S, 3) uint8 (+ optional masks (B, S, S) bool) to
L2-normalised embeddings (B, D) float32, so cosine similarity is a dot product.
"""

from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import torch

from ..constants import IMAGE_ENCODERS


class ImageEncoder(Protocol):
    name: str

    def encode(self, crops: np.ndarray, masks: np.ndarray | None = None) -> torch.Tensor:
        """(B, S, S, 3) uint8 crops [+ (B, S, S) bool masks] -> (B, D) unit-norm float32 embeddings."""
        ...


def _check_crops(crops: np.ndarray, masks: np.ndarray | None) -> None:
    if crops.ndim != 4 or crops.shape[-1] != 3 or crops.dtype != np.uint8:
        raise ValueError(f"crops must be (B, S, S, 3) uint8, got {crops.shape} {crops.dtype}.")
    if masks is not None:
        if masks.shape != crops.shape[:3]:
            raise ValueError(f"masks must be (B, S, S) like the crops, got {masks.shape}.")
        empty = [i for i in range(len(masks)) if not masks[i].any()]
        if empty:
            raise ValueError(
                f"object masks {empty} are empty: segmentation found no object pixels in those crops."
            )


class ColorShapeEncoder:
    """Weight-free descriptor: a hue/saturation histogram of the object pixels and the log Hu moments
    of the object mask (scale- and rotation-invariant shape), concatenated and L2-normalised.

    Args:
        hue_bins, sat_bins: Histogram resolution.
        shape_weight: Weight of the 7 shape features against the colour histogram.
    """

    name = "color_shape"

    def __init__(self, hue_bins: int = 12, sat_bins: int = 4, shape_weight: float = 0.5):
        self.hue_bins, self.sat_bins, self.shape_weight = hue_bins, sat_bins, shape_weight

    def encode(self, crops: np.ndarray, masks: np.ndarray | None = None) -> torch.Tensor:
        _check_crops(crops, masks)
        feats = []
        for i, crop in enumerate(crops):
            mask = masks[i] if masks is not None else np.ones(crop.shape[:2], bool)
            hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
            hist = cv2.calcHist(
                [hsv], [0, 1], mask.astype(np.uint8), [self.hue_bins, self.sat_bins], [0, 180, 0, 256]
            ).reshape(-1)
            hist = hist / max(hist.sum(), 1.0)
            hu = cv2.HuMoments(cv2.moments(mask.astype(np.uint8), binaryImage=True)).reshape(-1)
            shape = -np.sign(hu) * np.log10(np.abs(hu) + 1e-30)
            shape = np.clip(shape / 30.0, -1, 1) * self.shape_weight
            feats.append(np.concatenate([hist, shape]))
        out = torch.as_tensor(np.stack(feats), dtype=torch.float32)
        return torch.nn.functional.normalize(out, dim=-1)


class CLIPImageEncoder:
    """CLIP image embeddings (`image_embeds`) from a local transformers checkpoint directory.

    Args:
        model_dir: Directory written by `save_pretrained` holding the CLIP vision model (with its
            projection) and its image processor config. Nothing is downloaded.
        device: Torch device for the model.
    """

    name = "clip"

    def __init__(self, model_dir: str | Path, device: str = "cpu"):
        try:
            from transformers import CLIPImageProcessor, CLIPVisionModelWithProjection
        except ImportError as e:  # pragma: no cover - depends on the install
            raise ImportError(
                "The CLIP backend needs transformers: pip install 'lerobot_policy_affordtraj[perception]'"
            ) from e
        model_dir = Path(model_dir)
        if not (model_dir / "config.json").is_file():
            raise FileNotFoundError(
                f"No CLIP model in {model_dir} (config.json missing). Point `model_dir` at a directory "
                "made by CLIPVisionModelWithProjection.save_pretrained (e.g. a downloaded "
                "openai/clip-vit-base-patch32)."
            )
        self.model = (
            CLIPVisionModelWithProjection.from_pretrained(model_dir, local_files_only=True).to(device).eval()
        )
        self.processor = CLIPImageProcessor.from_pretrained(model_dir, local_files_only=True)
        self.device = device

    @torch.no_grad()
    def encode(self, crops: np.ndarray, masks: np.ndarray | None = None) -> torch.Tensor:
        _check_crops(crops, masks)
        if masks is not None:  # grey out the background so the embedding sees the object
            crops = np.where(masks[..., None], crops, np.uint8(127))
        inputs = self.processor(images=list(crops), return_tensors="pt").to(self.device)
        emb = self.model(**inputs).image_embeds.float().cpu()
        return torch.nn.functional.normalize(emb, dim=-1)


def make_image_encoder(name: str, model_dir: str | Path | None = None, device: str = "cpu") -> ImageEncoder:
    """Encoder by name: "color_shape" (no weights) or "clip" (needs `model_dir`)."""
    if name == "color_shape":
        return ColorShapeEncoder()
    if name == "clip":
        if model_dir is None:
            raise ValueError("The 'clip' image encoder needs `model_dir`, a local CLIP checkpoint directory.")
        return CLIPImageEncoder(model_dir, device)
    raise ValueError(f"Unknown image encoder {name!r}: use one of {IMAGE_ENCODERS}.")
