"""`affordtraj-maniskill-demos`: scripted ManiSkill3 demonstrations -> LeRobotDataset v3 (+ memory dataset).

    affordtraj-maniskill-demos --task=PushCube-v1 --num_demos=30 --root=data/pushcube
    affordtraj-maniskill-demos --task=all --root=data          # every task with a demonstrator: data/<task>

Prints the per-task report (demos requested / succeeded / attempted, failed seeds, seconds per episode).
See `sim/maniskill/demos.py` for what is recorded and how the contact labels are defined.
"""

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import draccus

ALL_TASKS = ("PickCube-v1", "StackCube-v1", "PegInsertionSide-v1", "PlugCharger-v1", "PushCube-v1", "PokeCube-v1")


@dataclass
class DemosConfig:
    """Args:
    task: A ManiSkill task id, or "all" (every task with a scripted demonstrator, into <root>/<task>).
    num_demos: Successful demos per task (None: the paper's count, 30 or 50).
    root: Output dataset directory (must not exist); with task=all, the parent directory.
    seed: First seed (demo i tries seed + i, skipping failures, all recorded).
    num_points: Points per cloud.
    horizon: H of the future-pose / affordance-trajectory labels.
    """

    task: str = "PushCube-v1"
    num_demos: int | None = None
    root: str = "data/pushcube"
    seed: int = 0
    num_points: int = 512
    horizon: int = 4


@draccus.wrap()
def main(cfg: DemosConfig) -> None:
    from ..sim.maniskill.demos import CONTACT_EVENTS, generate_demos

    logging.basicConfig(level=logging.INFO)
    tasks = ALL_TASKS if cfg.task == "all" else (cfg.task,)
    reports = []
    for task in tasks:
        root = Path(cfg.root) / task.split("-")[0].lower() if cfg.task == "all" else Path(cfg.root)
        if task not in CONTACT_EVENTS:
            print(f"{task}: no scripted demonstrator in this release (needs ManiSkill's motion planner); skipped")
            reports.append({"task": task, "skipped": "no demonstrator"})
            continue
        report = generate_demos(task, root, cfg.num_demos, cfg.seed, cfg.num_points, cfg.horizon)
        print(
            f"{task}: {report.succeeded}/{report.requested} demos from {report.attempted} attempts "
            f"(failed seeds {report.failed_seeds}), mean length {report.mean_length:.1f} steps, "
            f"{report.seconds_per_episode:.1f} s/episode simulating + {report.seconds_writing:.1f} s writing -> {root}"
        )
        reports.append(asdict(report))
    if cfg.task == "all":
        Path(cfg.root).mkdir(parents=True, exist_ok=True)
        (Path(cfg.root) / "demo_report.json").write_text(json.dumps(reports, indent=2))


if __name__ == "__main__":
    main()
