"""A dataset recorded on a real arm (`lerobot-record`) → the affordtraj dataset + its memory dataset.

Input: a LeRobotDataset with, for the RGB-D camera `<cam>`, `observation.images.<cam>` (colour) and
`observation.images.<cam>_depth` (aligned depth, stored by LeRobot as a 12-bit quantized depth video and
read back in millimetres), `observation.state` with our followers' `.pos` features (joints, `gripper.pos`,
`tcp_x.pos` … `tcp_qz.pos`), `action`, and the cameras' calibration in `meta/affordtraj_cameras.json`
(`cameras.records`). The source dataset is only read, never modified.

Output (`<out>`): per frame `observation.pointcloud` (N, 6), `observation.state` (the recorded state's
`.pos`/`.vel` entries: exactly what `lerobot-rollout` hands the policy), `observation.object_pose`,
`observation.initial_object_pose`,
`observation.target_pose`, `observation.object_center`, `observation.contact_point`, the future-pose and
affordance-trajectory labels, `action` (unchanged); fps as recorded; stats for every float feature.
`<out>_memory`: the first frame of each episode with the camera image, depth (LeRobot's convention, mm), the
object mask (as segmentation id 1), intrinsics and extrinsics, the contact label and the pose: the input of
`affordtraj-build-memory --target_segmentation_ids='[1]'`. `<out>/meta/affordtraj_enrich.json`: the perception
settings and camera calibration (what `--policy.rgbd_perception_path` reads, so that the rollout preprocessor
repeats exactly this processing), and the per-episode report.

Labels: the object's pose comes from `perception.rgbd_perception` (segment by prompt, track by ICP); the
target frame is the object's first-frame pose, or the pose of a second tracked object (`target_prompt`); the
contact label is the TCP position at the first step the gripper is commanded closed (`gripper.pos` action
above `grasp_threshold`), carried with the object (`affordance.labels`). Episodes where the object is lost or
the gripper never closes are skipped and reported by index.
"""

import json
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..affordance.labels import label_frames, memory_frame, object_fixed_contacts
from ..cameras.records import read_camera_records
from ..constants import (
    ACTION,
    OBS_STATE,
    CameraKeys,
)
from ..dataset_features import affordtraj_features, memory_features
from ..geometry.camera import PinholeCamera, depth_to_millimetres, stored_depth_to_metres
from ..perception.rgbd_perception import OBJECT_ID, PerceptionSettings
from ..progress import progress, quiet_dataset_writes
from ..robots.common import GRIPPER_NAME, TCP_POSITION_NAMES

logger = logging.getLogger(__name__)

ENRICH_META_FILE = "affordtraj_enrich.json"


@dataclass
class EnrichReport:
    episodes: int = 0
    written: int = 0
    skipped: dict[int, str] = field(default_factory=dict)
    frames: int = 0
    seconds_per_frame: float = 0.0


def _state_columns(names: list[str]) -> list[int]:
    return [i for i, n in enumerate(names) if n.endswith((".pos", ".vel"))]


def _require_names(names: list[str], wanted, what: str, fix: str) -> list[int]:
    missing = [n for n in wanted if n not in names]
    if missing:
        raise ValueError(f"the recorded {what} has no {missing} (it has {names}); {fix}")
    return [names.index(n) for n in wanted]


def _rgb_uint8(image) -> np.ndarray:
    """LeRobot's (3, H, W) float [0, 1] → (H, W, 3) uint8."""
    arr = np.asarray(image, dtype=np.float32)
    return np.clip(np.round(arr.transpose(1, 2, 0) * 255.0), 0, 255).astype(np.uint8)


def enrich_dataset(
    repo_id: str,
    root: str | Path,
    out_root: str | Path,
    settings: PerceptionSettings,
    *,
    out_repo_id: str | None = None,
    horizon: int = 4,
    grasp_threshold: float = 0.5,
    camera_records: dict | None = None,
) -> EnrichReport:
    """Write `<out_root>` and `<out_root>_memory` from the recorded dataset (module docstring)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from ..perception import ObjectLostError

    out_root, memory_root = Path(out_root), Path(f"{out_root}_memory")
    for path in (out_root, memory_root):
        if path.exists():
            raise FileExistsError(
                f"{path} exists; affordtraj-enrich never writes into an existing directory."
            )
    src = LeRobotDataset(repo_id, root=root)
    keys = CameraKeys(settings.camera)
    depth_key = keys.image_depth
    for key in (keys.image, depth_key, OBS_STATE, ACTION):
        if key not in src.meta.features:
            raise ValueError(
                f"{repo_id}: the recorded dataset has no {key!r} (features: {sorted(src.meta.features)}). "
                f"Record with an RGB-D camera named {settings.camera!r} (our `affordtraj_realsense` camera "
                f"type gives `{settings.camera}` and `{settings.camera}_depth`), or pass --camera=<its name>."
            )
    records = camera_records or read_camera_records(root)
    if settings.camera not in records.get("cameras", {}):
        raise ValueError(
            f"the camera records of {root} have no camera {settings.camera!r} "
            f"(have {sorted(records.get('cameras', {}))})."
        )
    settings = replace(settings, camera_record=records["cameras"][settings.camera])  # the caller's stays
    state_names = list(src.meta.features[OBS_STATE]["names"])
    action_names = list(src.meta.features[ACTION]["names"])
    tcp_cols = _require_names(
        state_names,
        TCP_POSITION_NAMES,
        "observation.state",
        "contact labels need the TCP position: record with a follower that reports tcp_x.pos ... tcp_z.pos.",
    )
    (grip_col,) = _require_names(
        action_names, [GRIPPER_NAME], "action", "the contact label needs the gripper command."
    )
    keep = _state_columns(state_names)
    h, w = src.meta.features[keys.image]["shape"][:2]
    features = affordtraj_features(settings.num_points, [state_names[i] for i in keep], action_names, horizon)
    out_repo_id = out_repo_id or f"{repo_id}_affordtraj"
    out = LeRobotDataset.create(out_repo_id, fps=src.fps, features=features, root=out_root, use_videos=False)
    memory = LeRobotDataset.create(
        f"{out_repo_id}_memory",
        fps=src.fps,
        features=memory_features(settings.camera, h, w),
        root=memory_root,
        use_videos=False,
    )
    camera = PinholeCamera.from_record(settings.camera_record, f"camera {settings.camera!r}")
    obj, target = (
        settings.perception(),
        (settings.perception(settings.target_prompt) if settings.target_prompt else None),
    )
    report, t0 = EnrichReport(episodes=src.meta.total_episodes), time.perf_counter()
    episode_index = np.asarray(src.hf_dataset["episode_index"])
    with quiet_dataset_writes():  # each save_episode draws two `datasets` Map bars
        for ep in progress(range(src.meta.total_episodes), desc="affordtraj-enrich", unit="episode"):
            rows = np.flatnonzero(episode_index == ep)
            obj.reset()
            if target is not None:
                target.reset()
            frames, first = [], None
            try:
                for i in rows:
                    item = src[int(i)]
                    rgb = _rgb_uint8(item[keys.image])
                    depth_m = stored_depth_to_metres(item[depth_key], (h, w))
                    seen = obj(rgb, depth_m)
                    tgt = target(rgb, depth_m)["object_pose"] if target is not None else None
                    if first is None:
                        first = {"rgb": rgb, "depth": depth_m, "mask": obj.first_mask}
                    frames.append(
                        {
                            "cloud": seen["pointcloud"],
                            "pose": seen["object_pose"],
                            "target": tgt,
                            "state": np.asarray(item[OBS_STATE], np.float32),
                            "action": np.asarray(item[ACTION], np.float32),
                            "task": item["task"],
                        }
                    )
            except ObjectLostError as err:
                report.skipped[ep] = f"object lost at frame {len(frames)}: {err}"
                logger.warning("affordtraj-enrich: episode %d skipped: %s", ep, report.skipped[ep])
                continue
            actions = np.stack([f["action"] for f in frames])
            closing = np.flatnonzero(actions[:, grip_col] > grasp_threshold)
            if closing.size == 0:
                report.skipped[ep] = (
                    f"the gripper is never commanded closed ({GRIPPER_NAME} > {grasp_threshold})"
                )
                logger.warning("affordtraj-enrich: episode %d skipped: %s", ep, report.skipped[ep])
                continue
            k = int(closing[0])
            poses = np.stack([f["pose"] for f in frames]).astype(np.float64)
            contacts = object_fixed_contacts(poses, frames[k]["state"][tcp_cols], k)
            targets = None if target is None else [f["target"] for f in frames]
            labelled = label_frames(
                [f["cloud"] for f in frames],
                [f["state"][keep] for f in frames],
                poses,
                poses[:, :3],
                actions,
                contacts,
                horizon,
                target_poses=targets,
            )
            for frame, f in zip(labelled, frames, strict=True):
                out.add_frame({**frame, "task": f["task"]})
            out.save_episode()
            segmentation = np.where(first["mask"], OBJECT_ID, 0)
            memory.add_frame(
                memory_frame(
                    settings.camera,
                    first["rgb"],
                    depth_to_millimetres(first["depth"]),
                    segmentation,
                    camera.intrinsics,
                    camera.cam_to_world,
                    contacts[0],
                    frames[0]["pose"],
                    frames[0]["task"],
                )
            )
            memory.save_episode()
            report.written += 1
            report.frames += len(frames)
    out.finalize()
    memory.finalize()
    report.seconds_per_frame = (time.perf_counter() - t0) / max(report.frames, 1)
    meta = {
        "source": {"repo_id": repo_id, "root": str(root)},
        "perception": asdict(settings),
        "horizon": horizon,
        "grasp_threshold": grasp_threshold,
        "object_segmentation_id": OBJECT_ID,
        "report": asdict(report),
    }
    for path in (out_root, memory_root):
        (path / "meta" / ENRICH_META_FILE).write_text(json.dumps(meta, indent=2, default=str))
    if report.written == 0:
        raise RuntimeError(f"affordtraj-enrich: every episode was skipped: {report.skipped}")
    return report
