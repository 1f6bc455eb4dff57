"""ManiSkill3's own motion-planning demonstrations (StackCube,
PegInsertionSide, PlugCharger), made usable here.

Three stages, each one's losses reported by seed (`PlannedDemos`):

1. **plan** —
   `python -m mani_skill.examples.motionplanning.panda.run -e <task> -n <count> --only-count-success`
   (ManiSkill's mplib solutions, seeds 0, 1, ...; pd_joint_pos actions and simulator states, no observations).
   mplib 0.1.1, which mani-skill 3.0.1 pins, segfaults with numpy 2 (ManiSkill issues #1100, #1359) while
   lerobot needs numpy >= 2, so the planner runs in a subprocess whose `PYTHONPATH` puts numpy 1.26.4 / scipy
   1.14.1 first (`planner_overlay`: a `pip install --target` directory made once, in the user cache).
   Everything else (mani-skill, SAPIEN, torch) is this venv's: those wheels are built against numpy 2 and run
   with 1.26.
2. **convert** — `python -m mani_skill.trajectory.replay_trajectory -c <control mode> -o none --save-traj`
   re-expresses the joint-space demos in the evaluation control mode (pd_ee_delta_pos for StackCube,
   pd_ee_delta_pose for PegInsertionSide). It replays each one and keeps only those that still succeed.
   PlugCharger is evaluated in the planner's own pd_joint_pos (docs/design/maniskill_tasks.md says why): no
   conversion.
3. **record** — `ReplaySolution` plays one converted action sequence open loop in our `ManiSkillEnv`, from
   the same seed (the initial state is identical: the `panda` and `panda_wristcam` robots differ only in the
   wrist camera; `tests/sim/test_planned_demos.py` checks it), and `demos.generate_demos` records it with
   the same observation function as evaluation. Runs that do not succeed there are reported as failed.
"""

import json
import logging
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ....file_lock import exclusive_lock
from ..tasks import PLANNED_TASKS

logger = logging.getLogger(__name__)

#: Pinned numpy-1 stack for mplib 0.1.1.
PLANNER_OVERLAY_PACKAGES = ("numpy==1.26.4", "scipy==1.14.1")
#: The planner's own control mode (its demos need no conversion in it).
PLANNER_CONTROL_MODE = "pd_joint_pos"


def default_overlay_dir() -> Path:
    """`$AFFORDTRAJ_PLANNER_OVERLAY`, else `~/.cache/lerobot_affordtraj/planner-numpy1`."""
    env = os.environ.get("AFFORDTRAJ_PLANNER_OVERLAY")
    if env:
        return Path(env)
    return (
        Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        / "lerobot_affordtraj"
        / "planner-numpy1"
    )


def planner_overlay(path: Path | None = None) -> Path:
    """The numpy-1 overlay directory for the planner subprocess, installed with pip on first use.

    The install holds an exclusive lock (`<path>.lock`), so processes that generate demos side by side wait
    for one install instead of overwriting each other's files half-way.
    """
    path = Path(path or default_overlay_dir())
    marker = path / ".affordtraj-overlay"
    wanted = "\n".join(PLANNER_OVERLAY_PACKAGES)
    with exclusive_lock(
        path.parent / f"{path.name}.lock", f"the planner overlay being installed into {path}"
    ):
        # Installed earlier, or by the lock's last holder.
        if marker.exists() and marker.read_text() == wanted:
            return path
        logger.info(
            "installing the motion planner's numpy-1 overlay (%s) into %s",
            ", ".join(PLANNER_OVERLAY_PACKAGES),
            path,
        )
        cmd = [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--upgrade",
            "--target",
            str(path),
        ]
        proc = subprocess.run([*cmd, *PLANNER_OVERLAY_PACKAGES], capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(
                f"could not install the planner overlay {PLANNER_OVERLAY_PACKAGES} into {path} "
                f"(needed because mplib 0.1.1 crashes with numpy 2):\n{proc.stderr[-3000:]}\n"
                "Install them yourself with: " + " ".join([*cmd, *PLANNER_OVERLAY_PACKAGES])
            )
        marker.write_text(wanted)
    return path


def _run(cmd: list[str], env: dict, log_path: Path, what: str) -> None:
    """Run a ManiSkill tool, its output going to `log_path`; raise with the log's tail if it fails."""
    with open(log_path, "w") as log:
        proc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, check=False)
    if proc.returncode != 0:
        tail = log_path.read_text()[-3000:]
        raise RuntimeError(
            f"{what} failed (exit {proc.returncode}): {' '.join(cmd)}\n{tail}\nfull log: {log_path}"
        )


@dataclass
class PlannedDemos:
    """Converted motion-planning demos of one task: per seed, the action sequence in `control_mode`.

    Args:
        task: ManiSkill env id.
        control_mode: Controller of the converted actions.
        actions: `{seed: (T, A) float32}` of the demos that survived planning and conversion.
        planned_seeds: Seeds whose plan succeeded (ManiSkill's own success check).
        plan_failed_seeds: Seeds the planner tried and failed.
        convert_failed_seeds: Planned seeds whose converted replay did not succeed.
    """

    task: str
    control_mode: str
    actions: dict[int, np.ndarray] = field(default_factory=dict)
    planned_seeds: list[int] = field(default_factory=list)
    plan_failed_seeds: list[int] = field(default_factory=list)
    convert_failed_seeds: list[int] = field(default_factory=list)

    def summary(self) -> dict:
        tried = len(self.planned_seeds) + len(self.plan_failed_seeds)
        converted = f"{len(self.actions)}/{len(self.planned_seeds)}"
        return {
            "planner": f"{len(self.planned_seeds)}/{tried}",
            "conversion": "none needed" if self.control_mode == PLANNER_CONTROL_MODE else converted,
            "plan_failed_seeds": self.plan_failed_seeds,
            "convert_failed_seeds": self.convert_failed_seeds,
        }


def read_trajectories(h5_path: Path) -> tuple[dict, dict[int, np.ndarray]]:
    """ManiSkill trajectory file (`.h5` + `.json`) → (its json, `{episode seed: actions (T, A)}`)."""
    import h5py

    meta = json.loads(Path(h5_path).with_suffix(".json").read_text())
    out = {}
    with h5py.File(h5_path, "r") as f:
        for ep in meta["episodes"]:
            out[int(ep["episode_seed"])] = np.asarray(f[f"traj_{ep['episode_id']}"]["actions"], np.float32)
    return meta, out


def plan_and_convert(
    task: str, num_plans: int, work_dir: str | Path, control_mode: str, overlay: Path | None = None
) -> PlannedDemos:
    """Stages 1 and 2 of the module docstring, writing ManiSkill's files and logs under `work_dir`."""
    if task not in PLANNED_TASKS:
        raise ValueError(f"no motion-planning demonstrator for {task!r}; planned tasks are {PLANNED_TASKS}.")
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            filter(None, [str(planner_overlay(overlay)), os.environ.get("PYTHONPATH")])
        ),
    )
    planned = work_dir / task / "motionplanning" / "planned.h5"
    if planned.exists():
        raise FileExistsError(f"{planned} exists; use a new work directory (nothing is overwritten).")
    logger.info("%s: motion planning %d demos (log: %s)", task, num_plans, work_dir / "plan.log")
    _run(
        [
            sys.executable,
            "-m",
            "mani_skill.examples.motionplanning.panda.run",
            "-e",
            task,
            "-n",
            str(num_plans),
            "--only-count-success",
            "--record-dir",
            str(work_dir),
            "--traj-name",
            "planned",
            "-b",
            "cpu",
        ],
        env,
        work_dir / "plan.log",
        f"{task} motion planning",
    )
    _, plans = read_trajectories(planned)
    demos = PlannedDemos(task, control_mode, planned_seeds=sorted(plans))
    last = max(plans) if plans else -1
    demos.plan_failed_seeds = [s for s in range(last + 1) if s not in plans]
    if control_mode == PLANNER_CONTROL_MODE:
        demos.actions = plans
        return demos
    logger.info("%s: converting to %s (log: %s)", task, control_mode, work_dir / "convert.log")
    _run(
        [
            sys.executable,
            "-m",
            "mani_skill.trajectory.replay_trajectory",
            "--traj-path",
            str(planned),
            "-c",
            control_mode,
            "-o",
            "none",
            "--save-traj",
            "-b",
            "physx_cpu",
        ],
        dict(os.environ),
        work_dir / "convert.log",
        f"{task} conversion to {control_mode}",
    )
    converted = planned.with_name(f"planned.none.{control_mode}.physx_cpu.h5")
    if not converted.exists():
        raise RuntimeError(
            f"{task}: ManiSkill's conversion wrote no {converted}; see {work_dir / 'convert.log'}"
        )
    _, demos.actions = read_trajectories(converted)
    demos.convert_failed_seeds = [s for s in demos.planned_seeds if s not in demos.actions]
    return demos


@dataclass
class ReplaySolution:
    """Plays one converted demo's actions open loop (the `solution` protocol of `demos.record_episode`).

    Args:
        actions: (T, A) actions in the env's control mode.
    """

    actions: np.ndarray
    step: int = 0

    def reset(self, env) -> None:
        self.step = 0

    def act(self, env) -> np.ndarray:
        if self.step >= len(self.actions):
            raise IndexError("ReplaySolution: the demo's actions are exhausted (the replay did not succeed).")
        action = self.actions[self.step]
        self.step += 1
        return action
