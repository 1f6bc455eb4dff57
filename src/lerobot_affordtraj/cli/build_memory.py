"""`affordtraj-build-memory`: the affordance memory M = {(l, c, z, T)} from a LeRobotDataset with RGB-D.

One entry per episode, from the episode's first frame (what the policy sees at an episode start, when
it retrieves): task label l = the episode's task string; contact point c = the frame's
`observation.contact_point` label carried into the object frame with `observation.object_pose`
(datasets define the label per task at the demo's contact event — ManiSkill: the object-surface point
nearest the finger pad / TCP / tool tip when the gripper first closes or the object first moves — and
carry it with the object, so it is the same object-frame point in every frame); appearance embedding z
of the object crop (mask from `<cam>_mask` or `<cam>_segmentation` + ids); pose T; plus the crop and
the contact pixel for contact transfer; and the episode's object motion relative to its first pose (what
AffordDP replays), from `--motion_dataset` (the demos' affordtraj dataset, whose episode i is the memory
dataset's episode i; ManiSkill's `<root>_memory` holds first frames only) or the dataset itself.

    affordtraj-build-memory --dataset.repo_id=local/pushcube --dataset.root=data/pushcube \
        --camera=base_camera --target_segmentation_ids='[18]' --output=outputs/memory.safetensors

then train with `--policy.affordance_memory_path=outputs/memory.safetensors`: the memory is stored in the
checkpoint's `affordtraj_anchor` step state.
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch

from ..affordance.anchor import memory_entry_from_view, rgbd_view
from ..affordance.image_encoders import make_image_encoder
from ..affordance.memory import AffordanceMemory, save_memory
from ..constants import OBS_CONTACT_POINT, OBS_OBJECT_POSE
from ..geometry.se3 import pose_compose, pose_inverse
from ..progress import progress
from .help_text import documented

logger = logging.getLogger(__name__)


@dataclass
class MemoryDatasetConfig:
    """Args:
    repo_id: Dataset repo id.
    root: Local dataset directory (None: LeRobot's cache).
    episodes: Episodes to take (None: all).
    """

    repo_id: str = "local/affordtraj"
    root: str | None = None
    episodes: list[int] | None = None


@documented
@dataclass
class BuildMemoryConfig:
    """Args:
    dataset: Which dataset and episodes.
    motion_dataset: The dataset whose episodes' `observation.object_pose` give each entry's motion (the
        demos' affordtraj dataset next to a first-frames memory dataset); None: `dataset` itself.
    camera: Camera name (`observation.images.<camera>` etc., see `constants.CameraKeys`).
    target_segmentation_ids: Target-object ids in `<camera>_segmentation` (when there is no `<camera>_mask`).
    image_encoder: "color_shape" (no weights) or "clip".
    image_encoder_path: Local CLIP weights directory (for "clip").
    crop_size: Side of the stored object crops (pixels).
    output: The memory file to write (safetensors).
    overwrite: Replace an existing `output` (refused otherwise).
    """

    dataset: MemoryDatasetConfig = field(default_factory=MemoryDatasetConfig)
    motion_dataset: MemoryDatasetConfig | None = None
    camera: str = "top"
    target_segmentation_ids: list[int] | None = None
    image_encoder: str = "color_shape"
    image_encoder_path: str | None = None
    crop_size: int = 128
    output: str = "outputs/affordance_memory.safetensors"
    overwrite: bool = False


def episode_motion(dataset, episode: int) -> torch.Tensor:
    """(L, 7) an episode's object poses relative to its first one, R_j = T_0^-1 T_j."""
    ep = dataset.meta.episodes[int(episode)]
    rows = dataset.hf_dataset.select_columns([OBS_OBJECT_POSE])[
        int(ep["dataset_from_index"]) : int(ep["dataset_to_index"])
    ]
    poses = torch.as_tensor(np.asarray(rows[OBS_OBJECT_POSE], dtype=np.float32)).reshape(-1, 7)
    return pose_compose(pose_inverse(poses[:1]).expand_as(poses), poses)


def build_memory_from_dataset(
    dataset,
    camera: str,
    target_segmentation_ids,
    encoder,
    crop_size: int = 128,
    episodes=None,
    motion_dataset=None,
) -> AffordanceMemory:
    """One memory entry per episode (first frame) of a loaded `LeRobotDataset` (module docstring).

    `motion_dataset`: where each episode's motion is read (None: `dataset`); it must have as many episodes.
    """
    for key in (OBS_CONTACT_POINT, OBS_OBJECT_POSE):
        if key not in dataset.meta.features:
            raise ValueError(
                f"the dataset has no '{key}' feature: the memory needs contact labels and object poses."
            )
    for name, ds in (("dataset", dataset), ("motion dataset", motion_dataset)):
        if ds is not None and ds.meta.episodes is None:
            raise ValueError(
                f"the {name} has no episode index (a dataset object just written with `create` / "
                "`finalize`): reload it with LeRobotDataset(repo_id, root=...) first."
            )
    total = dataset.meta.total_episodes
    episodes = list(range(total)) if episodes is None else [int(e) for e in episodes]
    if not episodes:
        raise ValueError("the episode selection is empty: a memory needs at least one demonstration episode.")
    outside = [e for e in episodes if not 0 <= e < total]
    if outside:
        raise ValueError(f"episodes {outside} are out of range: the dataset has episodes 0..{total - 1}.")
    motion_dataset = dataset if motion_dataset is None else motion_dataset
    if motion_dataset.meta.total_episodes != dataset.meta.total_episodes:
        raise ValueError(
            f"the motion dataset has {motion_dataset.meta.total_episodes} episodes, the memory dataset "
            f"{dataset.meta.total_episodes}: pass the demos' own dataset (episode i of one is episode i of "
            "the other)."
        )
    memory = AffordanceMemory()
    for ep in progress(episodes, desc="affordance memory", unit="episode"):
        item = dataset[int(dataset.meta.episodes[int(ep)]["dataset_from_index"])]
        view = rgbd_view(item, camera, 0, target_segmentation_ids, need_depth=False)
        entry = memory_entry_from_view(
            view, item[OBS_CONTACT_POINT].numpy(), item[OBS_OBJECT_POSE].numpy(), encoder, crop_size
        )
        memory.add(item["task"], encoder=encoder.name, motion=episode_motion(motion_dataset, ep), **entry)
    return memory


@draccus.wrap()
def main(cfg: BuildMemoryConfig) -> None:
    logging.basicConfig(level=logging.INFO)
    try:
        run(cfg)
    except (ValueError, FileExistsError, FileNotFoundError) as err:
        raise SystemExit(f"affordtraj-build-memory: {err}") from None


def run(cfg: BuildMemoryConfig) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    output = Path(cfg.output)
    if output.exists() and not cfg.overwrite:
        raise FileExistsError(f"{output} exists; pass --overwrite=true to replace it.")
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root)
    motion = None
    if cfg.motion_dataset is not None:
        motion = LeRobotDataset(cfg.motion_dataset.repo_id, root=cfg.motion_dataset.root)
    encoder = make_image_encoder(cfg.image_encoder, cfg.image_encoder_path)
    memory = build_memory_from_dataset(
        dataset, cfg.camera, cfg.target_segmentation_ids, encoder, cfg.crop_size, cfg.dataset.episodes, motion
    )
    output.parent.mkdir(parents=True, exist_ok=True)
    save_memory(memory, output)
    per_task = {t: int((memory.task_index == i).sum()) for i, t in enumerate(memory.tasks)}
    print(f"wrote {output}: {len(memory)} entries, encoder {memory.encoder!r}, per task {per_task}")
    print(f"train with: --policy.affordance_memory_path={output} --policy.anchor_camera={cfg.camera}")


if __name__ == "__main__":
    main()
