"""The geometric and colour pieces of the weight-free tabletop segmenter (numpy + OpenCV only).

* `fit_table_plane`: RANSAC plane (optionally constrained to a direction) + least-squares refit.
* `voxel_clusters`: Euclidean clustering as connected components of occupied voxels.
* `color_names`: per-pixel colour names (HSV rules) for colour words in prompts.
* `parse_tabletop_prompt`: the prompt grammar of `TabletopSegmenter`.
"""

import re
from dataclasses import dataclass
from itertools import product

import cv2
import numpy as np

#: Colour names a prompt may use (index = the value `color_names` returns).
COLOR_NAMES = (
    "red",
    "orange",
    "yellow",
    "green",
    "cyan",
    "blue",
    "purple",
    "magenta",
    "white",
    "gray",
    "black",
)
COLOR_SYNONYMS = {"grey": "gray", "violet": "purple", "pink": "magenta"}
#: Upper hue bounds (OpenCV hue, 0..180 = 0..360 deg) of the chromatic names, in order; red wraps around.
_HUE_BOUNDS = (
    (8, "red"),
    (20, "orange"),
    (34, "yellow"),
    (85, "green"),
    (100, "cyan"),
    (130, "blue"),
    (145, "purple"),
    (172, "magenta"),
    (180, "red"),
)
#: Below this value (0..255) a pixel is black; below this saturation it is white or gray.
_BLACK_VALUE, _GRAY_SATURATION, _WHITE_VALUE = 50, 60, 190

RANKING_WORDS = {"largest": "largest", "biggest": "largest"}
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_NEAREST = re.compile(
    rf"\bnearest(?:\s+to)?\s*[(\[]?\s*({_NUMBER})\s*[,\s]\s*({_NUMBER})\s*[,\s]\s*({_NUMBER})\s*[)\]]?"
)


def fit_table_plane(
    points: np.ndarray,
    *,
    threshold: float,
    iterations: int,
    sample_points: int,
    normal_hint: np.ndarray | None,
    max_tilt_deg: float,
    rng: np.random.Generator,
    refit_points: int = 20000,
) -> tuple[np.ndarray, float] | None:
    """The dominant plane of `points` (N, 3): ((4,) [a b c d] with unit normal, inlier fraction) or None.

    RANSAC scores `iterations` three-point hypotheses on `sample_points` points drawn from `points`;
    with `normal_hint`, hypotheses tilted more than `max_tilt_deg` from it (either sign) are rejected.
    The best one is refit twice by least squares on its inliers among `refit_points` drawn points (the
    inlier fraction is measured on them too). The normal's sign is left to the caller. None when no
    acceptable hypothesis exists.
    """
    n = points.shape[0]
    if n < 3:
        return None
    sample = points[rng.integers(0, n, size=sample_points)] if n > sample_points else points
    sample = sample.astype(np.float64)
    tri = sample[rng.integers(0, sample.shape[0], size=(iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    normals = normals / np.where(ok, norms, 1.0)[:, None]
    cos_tilt = np.cos(np.deg2rad(max_tilt_deg))
    if normal_hint is not None:
        hint = np.asarray(normal_hint, dtype=np.float64)
        hint = hint / np.linalg.norm(hint)
        ok &= np.abs(normals @ hint) >= cos_tilt
    if not ok.any():
        return None
    normals = normals[ok]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    scores = (np.abs(sample @ normals.T + offsets) < threshold).sum(axis=0)
    best = int(np.argmax(scores))
    normal, offset = normals[best], offsets[best]
    pts = (points[rng.integers(0, n, size=refit_points)] if n > refit_points else points).astype(np.float64)
    inliers = np.abs(pts @ normal + offset) < threshold
    for _ in range(2):
        if inliers.sum() < 3:
            return None
        centre = pts[inliers].mean(axis=0)
        centred = pts[inliers] - centre
        _, eigvecs = np.linalg.eigh(centred.T @ centred)
        refined = eigvecs[:, 0]
        if normal_hint is not None and abs(refined @ hint) < cos_tilt:
            break  # the least-squares refit drifted off the allowed directions: keep the RANSAC plane
        normal, offset = refined, -float(refined @ centre)
        inliers = np.abs(pts @ normal + offset) < threshold
    return np.append(normal, offset), float(inliers.mean())


#: Half of the 26-neighbourhood (the other half is the same edges reversed).
_HALF_NEIGHBOURS = np.array([d for d in product((-1, 0, 1), repeat=3) if d > (0, 0, 0)], dtype=np.int64)


def voxel_clusters(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Connected components of the occupied voxels (26-neighbourhood) of `points` (M, 3).

    Returns:
        (labels (M,) int64 in 0..C-1, voxel_counts (C,) occupied voxels per cluster). Clusters are
        numbered by their smallest voxel key, so the labelling is deterministic.
    """
    if points.shape[0] == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cells = np.floor(points / voxel).astype(np.int64)
    cells -= cells.min(axis=0) - 1  # >= 1 so that the -1 neighbour offsets stay non-negative
    dims = cells.max(axis=0) + 2
    strides = np.array([dims[1] * dims[2], dims[2], 1], dtype=np.int64)
    keys = cells @ strides
    unique, inverse = np.unique(keys, return_inverse=True)
    v = unique.shape[0]
    src, dst = [], []
    for offset in _HALF_NEIGHBOURS @ strides:
        target = unique + offset
        pos = np.searchsorted(unique, target)
        found = pos < v
        found[found] = unique[pos[found]] == target[found]
        src.append(np.flatnonzero(found))
        dst.append(pos[found])
    a, b = np.concatenate(src), np.concatenate(dst)
    parent = np.arange(v)
    while a.size:
        pa, pb = parent[a], parent[b]
        lo, hi = np.minimum(pa, pb), np.maximum(pa, pb)
        differ = lo != hi
        if not differ.any():
            break
        np.minimum.at(parent, hi[differ], lo[differ])  # hook roots onto smaller roots (stays a forest)
        while True:  # full path compression: every voxel points at its root
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    roots, voxel_label = np.unique(parent, return_inverse=True)
    return voxel_label[inverse].astype(np.int64), np.bincount(voxel_label, minlength=roots.size)


def color_names(rgb: np.ndarray) -> np.ndarray:
    """Colour-name index (into `COLOR_NAMES`) of every colour in `rgb` (M, 3) uint8 -> (M,) int64.

    Rules on OpenCV HSV (H 0..180, S and V 0..255): V < 50 is black; S < 60 is white (V >= 190) or
    gray; otherwise the hue range decides (red < 8 or >= 172, orange < 20, yellow < 34, green < 85,
    cyan < 100, blue < 130, purple < 145, magenta < 172). Shading changes V, not the name.
    """
    rgb = np.ascontiguousarray(np.asarray(rgb, dtype=np.uint8).reshape(-1, 1, 3))
    if rgb.shape[0] == 0:
        return np.zeros(0, np.int64)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.int64)
    h, s, val = hsv[:, 0], hsv[:, 1], hsv[:, 2]
    index = {name: i for i, name in enumerate(COLOR_NAMES)}
    bounds = np.array([b for b, _ in _HUE_BOUNDS])
    hue_names = np.array([index[name] for _, name in _HUE_BOUNDS])
    out = hue_names[np.searchsorted(bounds, h, side="right").clip(0, len(bounds) - 1)]
    out = np.where(s < _GRAY_SATURATION, np.where(val >= _WHITE_VALUE, index["white"], index["gray"]), out)
    return np.where(val < _BLACK_VALUE, index["black"], out)


@dataclass(frozen=True)
class TabletopQuery:
    """What a tabletop prompt asks for.

    Attributes:
        color: A colour name of `COLOR_NAMES` that filters the clusters, or None.
        nearest: (3,) world point: pick the cluster whose centroid is nearest to it, or None.
        ranking: "nearest" or "largest" (the default ranking, also for a colour word alone).
    """

    color: str | None
    nearest: tuple[float, float, float] | None
    ranking: str


def parse_tabletop_prompt(prompt: str) -> TabletopQuery:
    """Parse a `TabletopSegmenter` prompt (grammar on that class); ValueError when it selects nothing,
    TypeError when it is not a string."""
    if not isinstance(prompt, str):
        raise TypeError(f"prompt must be a string, got {type(prompt).__name__}.")
    text = prompt.strip().lower()
    nearest = None
    match = _NEAREST.search(text)
    if match:
        nearest = tuple(float(g) for g in match.groups())
        text = text[: match.start()] + " " + text[match.end() :]
    elif re.search(r"\bnearest\b", text):
        raise ValueError(
            f"tabletop prompt {prompt!r}: 'nearest' needs a world point, three numbers in metres, "
            "e.g. 'nearest 0.40 -0.10 0.05' or 'red nearest (0.4, -0.1, 0.05)'."
        )
    words = re.findall(r"[a-z]+", text)
    colors = sorted({COLOR_SYNONYMS.get(w, w) for w in words if COLOR_SYNONYMS.get(w, w) in COLOR_NAMES})
    rankings = {RANKING_WORDS[w] for w in words if w in RANKING_WORDS}
    if len(colors) > 1:
        raise ValueError(f"tabletop prompt {prompt!r} names several colours {colors}: name one.")
    if nearest is not None and rankings:
        raise ValueError(f"tabletop prompt {prompt!r}: use either 'largest' or 'nearest x y z', not both.")
    color = colors[0] if colors else None
    if color is None and nearest is None and not rankings:
        raise ValueError(
            f"tabletop prompt {prompt!r} selects nothing: the tabletop segmenter understands 'largest', "
            f"'nearest x y z' (world metres) and one colour word ({', '.join(COLOR_NAMES)}); other words "
            "(object names) are ignored. Use e.g. 'red cube' or 'largest', or the grounding_dino_sam "
            "segmenter for open-vocabulary prompts."
        )
    return TabletopQuery(
        color=color, nearest=nearest, ranking="nearest" if nearest is not None else "largest"
    )
