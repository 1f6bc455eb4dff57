"""Camera calibration stored with a recorded dataset: `<dataset root>/meta/affordtraj_cameras.json`.

A follower whose config names the dataset root (`--robot.camera_records_root`, the same directory as
`--dataset.root`) writes, at `connect()`, each RGB-D camera's `calibration_record()` (intrinsics, depth
scale, camera-to-base extrinsics, serial, firmware) here. `lerobot-record` creates the dataset before
it connects the robot, so the file lands in the new dataset's `meta/` and travels with it (Hub push
included). `affordtraj-enrich` reads it back.
"""

import json
from pathlib import Path

CAMERA_RECORDS_FILE = "affordtraj_cameras.json"


def camera_records_path(dataset_root: str | Path) -> Path:
    return Path(dataset_root) / "meta" / CAMERA_RECORDS_FILE


def write_camera_records(dataset_root: str | Path, robot_type: str, records: dict[str, dict]) -> Path:
    """Write the cameras' records; an existing file must hold the same cameras with the same calibration
    (resuming a recording), otherwise it is an error — a dataset never mixes two calibrations."""
    path = camera_records_path(dataset_root)
    content = {"robot_type": robot_type, "cameras": records}
    if path.exists():
        old = json.loads(path.read_text())
        if _calibration(old) != _calibration(content):
            raise FileExistsError(
                f"{path} already holds a different camera calibration ({sorted(old.get('cameras', {}))}); "
                "a dataset must not mix calibrations. Record into a new --dataset.root (or remove that "
                "file if you are sure it is stale)."
            )
        return path
    if not path.parent.is_dir():
        raise FileNotFoundError(
            f"camera_records_root={dataset_root} is not a LeRobot dataset root (no {path.parent}); "
            "pass the same directory as --dataset.root."
        )
    path.write_text(json.dumps(content, indent=2))
    return path


def _calibration(content: dict) -> dict:
    keep = ("intrinsics", "extrinsics", "depth_scale_m", "width", "height", "serial_number")
    return {name: {k: rec.get(k) for k in keep} for name, rec in content.get("cameras", {}).items()}


def read_camera_records(dataset_root: str | Path) -> dict:
    """`{"robot_type": ..., "cameras": {name: record}}` of a recorded dataset, or a FileNotFoundError
    that says how to produce it."""
    path = camera_records_path(dataset_root)
    if not path.exists():
        raise FileNotFoundError(
            f"{path} not found: the recorded dataset has no camera calibration. Record with "
            "--robot.camera_records_root=<the --dataset.root> (our followers then store "
            "intrinsics, depth scale and extrinsics there), or pass --camera_records=<a json "
            "of the same format> to affordtraj-enrich."
        )
    return json.loads(path.read_text())


def store_camera_records(dataset_root: str | Path | None, robot_type: str, cameras: dict) -> Path | None:
    """What a follower calls at the end of `connect()`: the `calibration_record()` of every connected camera
    that has one, into `<dataset_root>/meta/` (nothing when `dataset_root` is None)."""
    if dataset_root is None:
        return None
    records = {
        name: cam.calibration_record() for name, cam in cameras.items() if hasattr(cam, "calibration_record")
    }
    if not records:
        raise ValueError(
            f"camera_records_root={dataset_root} is set but none of the cameras {sorted(cameras)} has a "
            "calibration record; use the `affordtraj_realsense` camera type for the RGB-D camera."
        )
    return write_camera_records(dataset_root, robot_type, records)
