"""`affordtraj-maniskill-demos`: ManiSkill3 demonstrations -> LeRobotDataset v3 (+ memory dataset).

    affordtraj-maniskill-demos --task=PushCube-v1 --num_demos=30 --root=data/pushcube
    affordtraj-maniskill-demos --task=all --root=data          # all six tasks, paper counts: data/<task>

Prints the per-task report (demos requested / succeeded / attempted, failed seeds, seconds per episode;
for StackCube, PegInsertionSide and PlugCharger also the motion planner's and the conversion's results).
See `sim/maniskill/demos.py` for the demonstrators, what is recorded and how contact labels are defined.
"""

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import draccus

from ..sim.maniskill.tasks import ALL_TASKS
from .help_text import documented


@documented
@dataclass
class DemosConfig:
    """Args:
    task: A ManiSkill task id, or "all" (every task, into <root>/<task>).
    num_demos: Successful demos per task (None: the paper's count, 30 or 50).
    root: Output dataset directory (must not exist); with task=all, the parent directory.
    seed: First seed. Scripted tasks: demo i tries seed + i, skipping failures, all recorded. Motion-planned
        tasks: ManiSkill's planner always starts at 0, so it also plans every seed below `seed` (0.5-2.6 s
        each) and only seeds >= seed are recorded: held-out demos are a later split of the same pool.
    num_points: Points per cloud.
    horizon: H of the future-pose / affordance-trajectory labels.
    privileged_state: Also write `observation.environment_state` (14,): the object's and the target frame's
        poses from the simulator, the input of a privileged reference learner (LeRobot's `diffusion`,
        evaluated with `--env.privileged_state=true`; docs/benchmark.md, "Reference learner").
    """

    task: str = "PushCube-v1"
    num_demos: int | None = None
    root: str = "data/pushcube"
    seed: int = 0
    num_points: int = 512
    horizon: int = 4
    privileged_state: bool = False


@draccus.wrap()
def main(cfg: DemosConfig) -> None:
    from ..sim.maniskill.demos import generate_demos

    logging.basicConfig(level=logging.INFO)
    tasks = ALL_TASKS if cfg.task == "all" else (cfg.task,)
    reports = []
    for task in tasks:
        root = Path(cfg.root) / task.split("-")[0].lower() if cfg.task == "all" else Path(cfg.root)
        report = generate_demos(
            task,
            root,
            cfg.num_demos,
            cfg.seed,
            cfg.num_points,
            cfg.horizon,
            privileged_state=cfg.privileged_state,
        )
        if report.planner:
            print(
                f"{task}: motion planner {report.planner['planner']} seeds succeeded, conversion to the "
                f"control mode {report.planner['conversion']}, "
                f"{report.planner['seconds_plan_and_convert']:.0f} s"
            )
        print(
            f"{task}: {report.succeeded}/{report.requested} demos from {report.attempted} attempts "
            f"(failed seeds {report.failed_seeds}), mean length {report.mean_length:.1f} steps, "
            f"(max {report.max_length}), {report.seconds_per_episode:.1f} s/episode simulating + "
            f"{report.seconds_writing:.1f} s writing -> {root}"
        )
        reports.append(asdict(report))
    if cfg.task == "all":
        Path(cfg.root).mkdir(parents=True, exist_ok=True)
        (Path(cfg.root) / "demo_report.json").write_text(json.dumps(reports, indent=2))


if __name__ == "__main__":
    main()
