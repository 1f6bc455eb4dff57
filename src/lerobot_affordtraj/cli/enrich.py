"""`affordtraj-enrich`: a dataset recorded on a real arm → the affordtraj training dataset + memory dataset.

    affordtraj-enrich --dataset.repo_id=<user>/a1_pick --dataset.root=data/a1_pick \
        --output_root=data/a1_pick_affordtraj --camera=front --prompt="red cube" \
        --workspace_min='[0.1,-0.4,-0.02]' --workspace_max='[0.8,0.4,0.5]'

then `affordtraj-build-memory --dataset.root=data/a1_pick_affordtraj_memory --camera=front
--target_segmentation_ids='[1]' ...` and `lerobot-train --policy.type=affordtraj
--dataset.root=data/a1_pick_affordtraj --policy.rgbd_perception_path=data/a1_pick_affordtraj ...`.
What is computed and written: `real/enrich.py`. The recorded dataset is only read.
"""

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus

from .help_text import documented


@dataclass
class SourceDataset:
    """Args:
    repo_id: The recorded dataset's repo id.
    root: Its local directory (with `meta/affordtraj_cameras.json`, written by our followers).
    """

    repo_id: str = ""
    root: str = ""


@documented
@dataclass
class EnrichConfig:
    """Args:
    dataset: The recorded dataset.
    output_root: Directory of the affordtraj dataset (must not exist); the memory dataset goes to
        `<output_root>_memory`.
    output_repo_id: Repo id of the output (default `<repo_id>_affordtraj`).
    camera: The RGB-D camera's name in the recording.
    prompt: The manipulated object, for the segmenter (tabletop backend: a colour word, 'largest' or
        'nearest x y z'; grounding_dino_sam: a noun phrase).
    target_prompt: A second object whose pose is the target frame; None: the object's first-frame pose.
    segmenter: Segmenter backend and options, e.g. '{type: grounding_dino_sam, ...}' (perception/configs.py).
    tracker: Pose tracker backend and options, e.g. '{type: icp, voxel_size_m: 0.004}'.
    num_points: N of the point cloud.
    workspace_min: Lower corner of the crop box, robot base frame (m).
    workspace_max: Upper corner of the crop box.
    horizon: H of the future-pose / affordance-trajectory labels.
    grasp_threshold: `gripper.pos` command above which the gripper counts as closing (contact step).
    camera_records: A JSON file with the camera calibration records, when the recording has no
        `meta/affordtraj_cameras.json`.
    """

    dataset: SourceDataset = field(default_factory=SourceDataset)
    output_root: str = ""
    output_repo_id: str | None = None
    camera: str = "front"
    prompt: str = ""
    target_prompt: str | None = None
    segmenter: dict = field(default_factory=lambda: {"type": "tabletop"})
    tracker: dict = field(default_factory=lambda: {"type": "icp"})
    num_points: int = 512
    workspace_min: list[float] = field(default_factory=lambda: [-1.0, -1.0, -0.05])
    workspace_max: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    horizon: int = 4
    grasp_threshold: float = 0.5
    camera_records: str | None = None


@draccus.wrap()
def main(cfg: EnrichConfig) -> None:
    from ..perception.rgbd_perception import PerceptionSettings
    from ..progress import quiet_dataset_writes
    from ..real.enrich import enrich_dataset

    logging.basicConfig(level=logging.INFO)
    for name in ("repo_id", "root"):
        if not getattr(cfg.dataset, name):
            raise ValueError(f"affordtraj-enrich: set --dataset.{name}.")
    if not cfg.output_root or not cfg.prompt:
        raise ValueError(
            "affordtraj-enrich: set --output_root and --prompt (what to segment, e.g. 'red cube')."
        )
    settings = PerceptionSettings(
        camera=cfg.camera,
        prompt=cfg.prompt,
        target_prompt=cfg.target_prompt,
        segmenter=dict(cfg.segmenter),
        tracker=dict(cfg.tracker),
        num_points=cfg.num_points,
        workspace_min=tuple(cfg.workspace_min),
        workspace_max=tuple(cfg.workspace_max),
    )
    records = json.loads(Path(cfg.camera_records).read_text()) if cfg.camera_records else None
    with quiet_dataset_writes():
        report = enrich_dataset(
            cfg.dataset.repo_id,
            cfg.dataset.root,
            cfg.output_root,
            settings,
            out_repo_id=cfg.output_repo_id,
            horizon=cfg.horizon,
            grasp_threshold=cfg.grasp_threshold,
            camera_records=records,
        )
    print(
        f"affordtraj-enrich: {report.written}/{report.episodes} episodes, {report.frames} frames "
        f"({report.seconds_per_frame * 1000:.0f} ms/frame) -> {cfg.output_root} "
        f"(+ {cfg.output_root}_memory); skipped: {report.skipped or 'none'}"
    )


if __name__ == "__main__":
    main()
