"""The ManiSkill3 benchmark: cells (task, method, training seed) of demos → memory → `lerobot-train` →
`lerobot-eval`, one JSON record per finished cell, and the report (markdown table + bar chart).

A cell's record holds everything needed to trust and repeat it: successes per evaluation seed, the Wilson
interval, steps, wall times, the git commit, the benchmark settings and the trained policy's config.
Records are appended to one JSON-lines file; a cell whose key (`cell_key`) is already there is never run
again. A cell that was interrupted (its directory exists without a record) resumes: its training from the
latest checkpoint (`lerobot-train --resume`, saved every `checkpoint_every` steps), its evaluation from the
first unfinished chunk of `eval_chunk` episodes.
Demos are generated once per task (`<output_dir>/demos/<task>`) and shared by every method and seed.

Methods are `AffordTrajConfig.conditioning` values (`configuration_affordtraj.CONDITIONING_MODES`).
"""

import json
import logging
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from .configuration_affordtraj import (
    CONDITIONING_MODES,
    LEGACY_FIELD_VALUES,
    METHOD_NAMES,
    POINTCLOUD_FRAMES,
    PREDICTION_TYPES,
    TRAJECTORY_SOURCES,
    AffordTrajConfig,
)
from .fast_dataset import ENV_VAR
from .file_lock import exclusive_lock
from .progress import ANCHOR_FALLBACK_EVENT, EMPTY_CLOUD_EVENT, LOG_INTERVAL_S
from .sim.maniskill.tasks import ALL_TASKS, PAPER_DEMO_COUNTS, TASKS, TCP_POSE_NAMES
from .stats import mcnemar_exact, wilson_interval

logger = logging.getLogger(__name__)

#: The paper's ManiSkill3 table (mean ± std over 5 seeds × 30 trials, %): method → task → (mean, std).
PAPER_RESULTS = {
    "dp3": {
        "PickCube-v1": (46.0, 7.6),
        "PegInsertionSide-v1": (23.3, 8.5),
        "PlugCharger-v1": (11.3, 5.1),
        "StackCube-v1": (72.0, 7.7),
        "PokeCube-v1": (76.0, 8.0),
        "PushCube-v1": (84.7, 6.9),
    },
    "afforddp": {
        "PickCube-v1": (52.7, 3.7),
        "PegInsertionSide-v1": (36.0, 10.9),
        "PlugCharger-v1": (14.7, 5.1),
        "StackCube-v1": (75.3, 12.8),
        "PokeCube-v1": (80.0, 8.5),
        "PushCube-v1": (88.0, 6.9),
    },
    "spot": {
        "PickCube-v1": (56.7, 5.3),
        "PegInsertionSide-v1": (40.0, 7.5),
        "PlugCharger-v1": (12.0, 3.8),
        "StackCube-v1": (84.0, 8.0),
        "PokeCube-v1": (86.7, 7.5),
        "PushCube-v1": (93.3, 5.3),
    },
    "full": {
        "PickCube-v1": (60.7, 4.3),
        "PegInsertionSide-v1": (46.0, 6.0),
        "PlugCharger-v1": (24.7, 6.9),
        "StackCube-v1": (92.0, 8.7),
        "PokeCube-v1": (96.7, 3.3),
        "PushCube-v1": (100.0, 0.0),
    },
}
#: The paper's column order.
TASK_ORDER = ALL_TASKS  # the paper's table order (each task file's `table_order`)
#: CPU protocol (small preset, 1 training seed): evaluation episodes per task; Peg and Plug fail slowly
#: (300 steps), so 30.
CPU_EVAL_EPISODES = {"PegInsertionSide-v1": 30, "PlugCharger-v1": 30}
DEFAULT_EVAL_EPISODES = 50
#: CPU protocol training steps per task at batch 32, chosen by a steps sweep on the validation seeds
#: (`VALIDATION_SEED`, `chosen_steps`; docs/benchmark.md) of 1200 / 2400 / 4800 (PokeCube also 9600, since
#: it first chose the grid's edge): PokeCube 9600, PickCube 4800, PushCube, StackCube, PegInsertionSide and
#: PlugCharger 2400 (Peg and Plug: 0 of 20 at every count, so the tie keeps the protocol's 2400).
CPU_STEPS = {**{task: 2400 for task in TASK_ORDER}, "PickCube-v1": 4800, "PokeCube-v1": 9600}
#: Seed ranges. Final numbers: from `FINAL_EVAL_SEED`, never used for anything else (not for choosing steps,
#: not for tuning). Validation (choosing steps): from `VALIDATION_SEED`. Demos use 0, 1, ...
FINAL_EVAL_SEED = 200_000
VALIDATION_SEED = 150_000
#: The key field of the pose model's learning rate, and the rate the policy trains it at by default.
POSE_LR = "pose_optimizer_lr"
DEFAULT_POSE_LR = next(f.default for f in fields(AffordTrajConfig) if f.name == POSE_LR)
#: CPU protocol: the pose model's rate per task where it is not the policy's default (none today). StackCube's
#: 1e-4, chosen on the development demos under the previous pose options, was dropped once its model at the
#: default beat both trivial predictors in translation at every k (docs/pose_model.md).
CPU_POSE_LR: dict[str, float] = {}
#: Key field of the methods with a pose model: the pose model's options whose defaults changed after cells
#: had run (`LEGACY_FIELD_VALUES` but the rate, a key field of its own), as "name=value" pairs. A record
#: without it reads them from its policy config (a field its checkpoint predates: the value it trained with),
#: so a cell run before a change of these defaults is another experiment, re-run at today's.
POSE_OPTIONS = "pose_options"
POSE_OPTION_FIELDS = tuple(
    name for name in LEGACY_FIELD_VALUES if name.startswith("pose_") and name != POSE_LR
)
#: The line `train_cell` writes into a cell's train.log before a resumed run's output, followed by the step.
RESUME_MARK = "affordtraj-benchmark: resuming the training from step "


def eval_events(eval_log: str) -> dict:
    """What went wrong inside an evaluation without stopping it, counted from lerobot-eval's log: frames
    whose point cloud came out empty (the previous one was reused) and episode starts whose anchor fell
    back, by the method used instead (`progress.*_EVENT`)."""
    frames = re.findall(re.escape(EMPTY_CLOUD_EVENT) + r" (\d+) frame", eval_log)
    fallbacks = re.findall(re.escape(ANCHOR_FALLBACK_EVENT) + r" (\w+)", eval_log)
    return {
        "empty_cloud_frames": sum(int(n) for n in frames),
        "empty_cloud_episodes": len(frames),
        "anchor_fallbacks": {m: fallbacks.count(m) for m in sorted(set(fallbacks))},
    }


@dataclass
class BenchmarkSettings:
    """Everything a cell's result depends on besides the code (the git commit is recorded next to it).

    Args:
        num_demos: Demonstrations per task; None: the paper's (30; 50 for Peg and Plug).
        steps: Training steps; None: the CPU protocol's per task (`CPU_STEPS`).
        eval_episodes: Evaluation episodes per cell; None: 50 (30 for Peg and Plug).
        eval_seed: First evaluation seed (episode i uses eval_seed + i). The default is the final range,
            used for nothing else; choose steps on `VALIDATION_SEED` instead.
        preset: Policy preset, "small" (CPU) or "paper".
        batch_size: Training batch size.
        num_workers: Data-loader workers (0 on a 2-core machine).
        eval_batch_size: `lerobot-eval --eval.batch_size` (parallel envs).
        anchor_mode: "perception" (RGB-D retrieval and transfer at evaluation) or "privileged".
        checkpoint_every: Training saves a checkpoint every this many steps, so an interrupted cell loses
            at most this much training (intermediate checkpoints are deleted once the training ends).
        eval_chunk: Evaluation episodes per `lerobot-eval` run; an interrupted cell re-runs only its
            unfinished chunk. Episode i still uses the env seed eval_seed + i (each chunk starts LeRobot's
            `--seed` at its first episode's seed, which also seeds the policy's noise for that chunk).
        prediction_type: The action model's `--policy.prediction_type`: "sample" (DP3's; the CPU
            protocol's) or "epsilon" (the paper's). At 2400 small-preset steps the epsilon model samples
            StackCube actions no better than the mean action, the sample model fits them (docs/benchmark.md).
        trajectory_training_source: `--policy.trajectory_training_source` of the methods with a pose model
            (traj, spot, full): the trajectory the action model trains on, "ground_truth", "noised" or
            "predicted". Another than "ground_truth" puts the cell in `cells/<task>/<method>-<source>`.
        pose_optimizer_lr: `--policy.pose_optimizer_lr` of the methods with a pose model, for every task;
            None: each task's protocol rate (`CPU_POSE_LR`, else the policy's default). Part of their cell
            key (records written before the option: None, the pose model trained at the shared 1e-4, read
            from the record's policy config where it has one). A rate other than the policy's default puts
            the cell in `cells/<task>/<method>-poselr<value>`.
        pointcloud_frame: `--policy.pointcloud_frame`: "world" (DP3's) or "gripper" (the action model's point
            inputs relative to the TCP, read from the state's `tcp_x`). Part of the cell key (records written
            before the option: "world"); "gripper" puts the cell in `cells/<task>/<method>-gripper`.
    """

    num_demos: int | None = None
    steps: int | None = None
    eval_episodes: int | None = None
    eval_seed: int = FINAL_EVAL_SEED
    preset: str = "small"
    batch_size: int = 32
    num_workers: int = 0
    eval_batch_size: int = 1
    anchor_mode: str = "perception"
    checkpoint_every: int = 400
    eval_chunk: int = 10
    prediction_type: str = "sample"
    trajectory_training_source: str = "ground_truth"
    pose_optimizer_lr: float | None = None
    pointcloud_frame: str = "world"


def pose_lr(task: str, settings: BenchmarkSettings) -> float:
    """The pose model's learning rate for a task's cells: `settings.pose_optimizer_lr`, else the protocol's
    (`CPU_POSE_LR`, else the policy's default)."""
    if settings.pose_optimizer_lr is not None:
        return settings.pose_optimizer_lr
    return CPU_POSE_LR.get(task, DEFAULT_POSE_LR)


def pose_options(policy: dict | None = None) -> str:
    """The `POSE_OPTIONS` text of a saved policy config (a field it lacks: `LEGACY_FIELD_VALUES`); None:
    today's defaults."""
    defaults = {f.name: f.default for f in fields(AffordTrajConfig)}
    values = {
        name: defaults[name] if policy is None else policy.get(name, LEGACY_FIELD_VALUES[name])
        for name in POSE_OPTION_FIELDS
    }
    return " ".join(f"{name}={value}" for name, value in values.items())


def resolve(task: str, settings: BenchmarkSettings) -> dict:
    """The concrete per-task values of `settings` (defaults of the CPU protocol filled in)."""
    return {
        "num_demos": settings.num_demos or PAPER_DEMO_COUNTS[task],
        "steps": settings.steps or CPU_STEPS[task],
        "eval_episodes": settings.eval_episodes or CPU_EVAL_EPISODES.get(task, DEFAULT_EVAL_EPISODES),
    }


def cell_key(task: str, method: str, seed: int, settings: BenchmarkSettings) -> dict:
    """What identifies a cell: a record with the same key is the same experiment."""
    return {
        "task": task,
        "method": method,
        "train_seed": seed,
        **resolve(task, settings),
        "eval_seed": settings.eval_seed,
        "preset": settings.preset,
        "batch_size": settings.batch_size,
        "anchor_mode": settings.anchor_mode,
        "prediction_type": settings.prediction_type,
        "trajectory_training_source": settings.trajectory_training_source,
        "pointcloud_frame": settings.pointcloud_frame,
        POSE_LR: pose_lr(task, settings) if CONDITIONING_MODES[method].has_pose_model else None,
        POSE_OPTIONS: pose_options() if CONDITIONING_MODES[method].has_pose_model else None,
    }


#: The value a key field of `cell_key` had in records written before the field existed.
KEY_DEFAULTS = {
    "prediction_type": "epsilon",
    "trajectory_training_source": "ground_truth",
    "pointcloud_frame": "world",
    POSE_LR: None,
    POSE_OPTIONS: None,
}
#: Key fields `--report` shows one value of per table (the others are other protocols, or variants that
#: `--compare` sets side by side); the pose model's rate only for the methods with a pose model.
REPORT_FILTERS = ("prediction_type", "trajectory_training_source", "pointcloud_frame", POSE_LR)


def record_value(record: dict, name: str):
    """A key field of a record, with the value it had before the field existed (the pose model's rate and
    options: from the record's policy config, None for a method without a pose model)."""
    if name in (POSE_LR, POSE_OPTIONS) and name not in record:
        spec = CONDITIONING_MODES.get(record.get("method"))
        if spec is None or not spec.has_pose_model:
            return None
        policy = record.get("policy_config") or {}
        return policy.get(POSE_LR) if name == POSE_LR else pose_options(policy)
    return record.get(name, KEY_DEFAULTS.get(name))


def key_without(record: dict, field: str) -> tuple:
    """A record's cell key but one key field, as (name, value) pairs: what its variants have in common."""
    return tuple(
        (k, record_value(record, k))
        for k in cell_key(record["task"], record["method"], 0, BenchmarkSettings())
        if k != field
    )


def is_current(record: dict) -> bool:
    """Whether a record's pose model (if it has one) trained under today's `POSE_OPTIONS`."""
    return record_value(record, POSE_OPTIONS) in (None, pose_options())


def current_cells(records: list[dict]) -> list[dict]:
    """One record per cell of records that differ only in `POSE_OPTIONS`: the one at today's pose options
    where there is one, else the last written (an older pose model, marked as such by `report`)."""
    chosen: dict[tuple, dict] = {}
    for r in records:
        rest = key_without(r, POSE_OPTIONS)
        previous = chosen.get(rest)
        if previous is None or is_current(r) or not is_current(previous):
            chosen[rest] = r
    return [r for r in records if any(r is c for c in chosen.values())]


def in_report(record: dict, values: dict) -> bool:
    """Whether a record belongs to the table of these `REPORT_FILTERS` values (a method without a pose model
    is in every pose-model rate's table; a rate of None: each task's protocol rate, `pose_lr`)."""
    has_pose = CONDITIONING_MODES.get(record.get("method"), CONDITIONING_MODES["dp3"]).has_pose_model
    wanted = dict(values)
    if wanted.get(POSE_LR) is None:
        wanted[POSE_LR] = pose_lr(record.get("task", ""), BenchmarkSettings())
    return all(record_value(record, k) == wanted[k] for k in REPORT_FILTERS if k != POSE_LR or has_pose)


def cell_dir_name(task: str, method: str, settings: BenchmarkSettings) -> str:
    """The folder of a method's cells under `cells/<task>/`: the method, plus the trajectory source, the
    pose model's rate and the training steps when they are not the protocol's (so variants of one method,
    and the runs of a steps sweep, never share, and never delete, each other's checkpoints)."""
    source = settings.trajectory_training_source
    name = method if source == KEY_DEFAULTS["trajectory_training_source"] else f"{method}-{source}"
    if settings.pointcloud_frame != KEY_DEFAULTS["pointcloud_frame"]:
        name += f"-{settings.pointcloud_frame}"
    rate = pose_lr(task, settings)
    if CONDITIONING_MODES[method].has_pose_model and rate != DEFAULT_POSE_LR:
        name += f"-poselr{rate:g}"
    steps = resolve(task, settings)["steps"]
    if steps != CPU_STEPS[task]:
        name += f"-steps{steps}"
    return name


def eval_dir_name(settings: BenchmarkSettings) -> str:
    """A cell's evaluation folder: `eval` on the final seed range, `eval-<first seed>` on another (a
    validation run of the same checkpoint keeps the final evaluation's chunks and videos)."""
    return "eval" if settings.eval_seed == FINAL_EVAL_SEED else f"eval-{settings.eval_seed}"


def load_records(path: Path) -> list[dict]:
    """The records of a results file (none when it does not exist); a torn last line is reported and
    skipped."""
    if not path.exists():
        return []
    records = []
    for i, line in enumerate(path.read_text().splitlines()):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            logger.warning("%s line %d is not a JSON record (an interrupted write?); ignored", path, i + 1)
    return records


def parse_losses(log: str, log_freq: int | None = None) -> list[tuple[int, float]]:
    """(step, loss) pairs from lerobot-train's log lines ("step:1K smpl:64K ... loss:0.123 ...").

    LeRobot rounds big step numbers ("1K" for 1000..1099); with `log_freq` the steps are taken as
    log_freq * (i + 1) instead, counted from each `RESUME_MARK` line's step in a resumed training's log (the
    lines a run logged past the checkpoint the next run resumed from are dropped).
    """
    if log_freq and RESUME_MARK in log:  # a resumed training's log: each run continues at its step
        curve: list[tuple[int, float]] = []
        for i, part in enumerate(log.split(RESUME_MARK)):
            start = int(re.match(r"\d+", part).group()) if i else 0
            curve = [(s, v) for s, v in curve if s <= start]
            curve += [(start + s, v) for s, v in parse_losses(part, log_freq)]
        return curve
    scale = {"": 1, "K": 1e3, "M": 1e6, "B": 1e9}
    pairs = re.findall(r"step:([\d.]+)([KMB]?) .*? loss:([\d.eE+-]+)", log)
    if log_freq:
        return [((i + 1) * log_freq, float(v)) for i, (_, _, v) in enumerate(pairs)]
    return [(int(float(n) * scale[u]), float(v)) for n, u, v in pairs]


def git_commit() -> str:
    """The commit this code runs at (+ '-dirty' with uncommitted changes), or 'unknown' outside git."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return sha.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


#: A tqdm bar redraw ("…| 12/100 [00:03<…") and the cursor-movement escapes tqdm writes around nested bars.
_BAR = re.compile(r"\d+%\|.*\|\s*\d+/\d+\s*\[")
_CURSOR = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def collapse_progress(line: str) -> str:
    """What a terminal would leave of one output line: of its carriage-return-separated redraws, the
    segments that are not progress-bar redraws, then the last bar state; cursor escapes removed."""
    segments = [seg for seg in _CURSOR.sub("", line).split("\r") if seg.strip()]
    if not segments:
        return ""
    bars = [seg for seg in segments if _BAR.search(seg)]
    kept = [seg for seg in segments if not _BAR.search(seg)]
    if bars and segments[-1] in bars:
        kept.append(bars[-1])
    # A message printed right after a bar was cleared starts with the clearing spaces: drop them.
    return " ".join(seg.strip() if seg in bars or seg.startswith(" " * 20) else seg.rstrip() for seg in kept)


def _bar_name(line: str) -> str | None:
    """The description of a line that is nothing but one bar redraw ("Running rollout…"), else None."""
    m = _BAR.search(line)
    if m is None or not line.rstrip().endswith("]"):
        return None
    return line[: m.start()].rsplit(":", 1)[0].strip()


def run_logged(
    cmd: list[str], log_path: Path, env: dict | None = None, echo: bool = True, append: bool = False
) -> str:
    """Run a CLI, streaming its output to `log_path` (and the terminal); raise with the tail on failure.

    The CLI's tqdm bars (LeRobot's training and rollout bars) write to a pipe here: they are throttled through
    tqdm's `TQDM_MININTERVAL` default (one redraw every `progress.LOG_INTERVAL_S`); the redraws a bar makes
    within one line collapse to its last state (`collapse_progress`), and lines that are only a bar's redraw
    (nested bars such as LeRobot's rollout bar redraw at every step through `set_postfix`, a line below the
    outer bar) are written once per `LOG_INTERVAL_S` per bar, plus each bar's last state at the end. So a log
    holds every message of the CLI and a bar state every 30 s, not one line per update. `append` adds to an
    existing log (a resumed training); the returned text is this run's output only.
    """
    env = dict(os.environ if env is None else env)
    env.setdefault("TQDM_MININTERVAL", str(LOG_INTERVAL_S))
    if echo:
        print("$ " + " ".join(cmd), flush=True)
    lines: list[str] = []
    pending: dict[str, str] = {}  # bar name -> its latest redraw, not yet written
    shown: dict[str, float] = {}  # bar name -> when its state was last written

    def emit(line: str) -> None:
        log.write(line + "\n")
        lines.append(line + "\n")
        if echo and "Traceback" not in line and not line.startswith(" "):
            sys.stdout.write(line + "\n")
            sys.stdout.flush()

    # line-buffered: `tail -f` shows progress as it comes
    with (
        open(log_path, "a" if append else "w", buffering=1) as log,
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env) as proc,
    ):
        for raw in proc.stdout:  # bytes, split on "\n" only: "\r" redraws stay within their line
            line = collapse_progress(raw.decode("utf-8", errors="replace").rstrip("\n"))
            if not line:
                continue
            name = _bar_name(line)
            if name is None:  # a message: always written
                emit(line)
                continue
            now = time.monotonic()
            if now - shown.get(name, -LOG_INTERVAL_S) >= LOG_INTERVAL_S:  # a bar: one state per interval
                emit(line)
                shown[name] = now
                pending.pop(name, None)
            else:
                pending[name] = line
        for line in pending.values():  # each bar's final state
            emit(line)
        proc.wait()
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed ({proc.returncode}); see {log_path}:\n{''.join(lines[-40:])}")
    return "".join(lines)


def task_name(task: str) -> str:
    return task.split("-")[0].lower()


def ensure_demos(task: str, demos_root: Path, num_demos: int, demo_seed: int = 0) -> tuple[Path, Path, dict]:
    """The task's demo dataset and memory file, generated once (a partial directory from an interrupted
    generation, i.e. one without `meta/affordtraj_demos.json`, is removed and regenerated). Under a lock
    (`<demos_root>/<task>.lock`): a second cell of the same task started beside it waits for these demos
    instead of taking the half-written directory for an interrupted one.

    Returns (dataset root, memory file, the dataset's `affordtraj_demos.json`); the quickstart uses it too.
    """
    from .sim.maniskill.demos import generate_demos

    data = demos_root / task_name(task)
    memory_path = demos_root / f"{task_name(task)}_memory.safetensors"
    meta_path = data / "meta" / "affordtraj_demos.json"
    with exclusive_lock(demos_root / f"{task_name(task)}.lock", f"{task} demos being generated in {data}"):
        if meta_path.exists():
            meta = json.loads(meta_path.read_text())
            if len(meta["demo_seeds"]) != num_demos:  # more would train on all of them, silently
                raise ValueError(
                    f"{data} holds {len(meta['demo_seeds'])} demos, this run needs {num_demos}: use another "
                    "--output_dir (a demo set is never extended, cut or mixed)."
                )
        else:
            for path in (data, Path(f"{data}_memory"), Path(f"{data}_planner")):
                if path.exists():
                    logger.warning("removing %s (an interrupted demo generation)", path)
                    shutil.rmtree(path)
            report = generate_demos(task, data, num_demos, demo_seed)
            print(
                f"{task} demos: {report.succeeded}/{report.requested} ({report.attempted} attempts, "
                f"failed seeds {report.failed_seeds})",
                flush=True,
            )
            meta = json.loads(meta_path.read_text())
        if memory_path.exists():
            from .affordance.memory import load_memory

            if int(load_memory(memory_path).motion_length.min()) < 2:  # built before memories held motions
                logger.warning("rebuilding %s: it holds no demo motions (AffordDP replays them)", memory_path)
                memory_path.unlink()
        if not memory_path.exists():
            from lerobot.datasets.lerobot_dataset import LeRobotDataset

            from .affordance.image_encoders import make_image_encoder
            from .affordance.memory import save_memory
            from .cli.build_memory import build_memory_from_dataset

            memory_data = LeRobotDataset(f"local/{task_name(task)}_memory", root=f"{data}_memory")
            demos = LeRobotDataset(f"local/{task_name(task)}", root=data)
            memory = build_memory_from_dataset(
                memory_data,
                meta["camera"],
                [meta["source_segmentation_id"]],
                make_image_encoder("color_shape"),
                motion_dataset=demos,
            )
            tmp = memory_path.with_suffix(".tmp")
            save_memory(memory, tmp)
            tmp.rename(memory_path)
    return data, memory_path, meta


def train_command(
    task: str,
    method: str,
    seed: int,
    steps: int,
    settings: BenchmarkSettings,
    data: Path,
    memory_path: Path,
    meta: dict,
    train_dir: Path,
) -> list[str]:
    """The real `lerobot-train` of one cell."""
    bin_dir = Path(sys.executable).parent
    return [
        str(bin_dir / "lerobot-train"),
        "--policy.type=affordtraj",
        f"--policy.preset={settings.preset}",
        f"--policy.conditioning={method}",
        f"--dataset.repo_id=local/{task_name(task)}",
        f"--dataset.root={data}",
        f"--steps={steps}",
        f"--batch_size={settings.batch_size}",
        f"--num_workers={settings.num_workers}",
        f"--seed={seed}",
        f"--save_freq={min(settings.checkpoint_every, steps)}",
        "--log_freq=50",
        f"--output_dir={train_dir}",
        f"--policy.affordance_memory_path={memory_path}",
        f"--policy.anchor_camera={meta['camera']}",
        f"--policy.anchor_target_segmentation_ids=[{meta['source_segmentation_id']}]",
        f"--policy.anchor_mode={settings.anchor_mode}",
        f"--policy.prediction_type={settings.prediction_type}",
        f"--policy.trajectory_training_source={settings.trajectory_training_source}",
        f"--policy.pose_optimizer_lr={pose_lr(task, settings)}",
        f"--policy.pointcloud_frame={settings.pointcloud_frame}",
        *gripper_flags(task, settings),
        "--policy.push_to_hub=false",
        "--wandb.enable=false",
    ]


def gripper_flags(task: str, settings: BenchmarkSettings) -> list[str]:
    """`--policy.gripper_state_index` (the state's `tcp_x`) for the gripper frame, else nothing. The state's
    other points (PickCube's goal) stay absolute: as offsets (`--policy.gripper_state_points`) they changed
    nothing in the PickCube screening (docs/benchmark.md)."""
    if settings.pointcloud_frame != "gripper":
        return []
    return [f"--policy.gripper_state_index={TASKS[task].state_names.index(TCP_POSE_NAMES[0])}"]


def eval_command(
    task: str, method: str, checkpoint: Path, episodes: int, settings: BenchmarkSettings, eval_dir: Path
) -> list[str]:
    """The real `lerobot-eval` of one cell (episode i uses seed eval_seed + i)."""
    bin_dir = Path(sys.executable).parent
    perception = settings.anchor_mode == "perception" and method != "dp3"
    return [
        str(bin_dir / "lerobot-eval"),
        f"--policy.path={checkpoint}",
        "--env.type=maniskill",
        f"--env.task={task}",
        f"--env.perception={'true' if perception else 'false'}",
        f"--eval.n_episodes={episodes}",
        f"--eval.batch_size={settings.eval_batch_size}",
        f"--seed={settings.eval_seed}",
        f"--output_dir={eval_dir}",
    ]


_BAR_ELAPSED = re.compile(r"(\d+)/(\d+) \[(?:(\d+):)?(\d+):(\d+)<")
#: In a cell's directory: each training run (the first and every resume): its first step, when it started
#: and (once a later run resumed) the time of the checkpoint that run resumed from.
TRAIN_RUNS_FILE = "train_runs.json"
#: In each evaluation chunk's directory: the wall seconds of its `lerobot-eval` run.
CHUNK_SECONDS_FILE = "wall_seconds.txt"


def saved_training_step(
    cell_dir: Path,
    steps: int,
    seed: int,
    batch_size: int,
    prediction_type: str = "epsilon",
    trajectory_training_source: str = "ground_truth",
    pose_optimizer_lr: float | None = None,
    pointcloud_frame: str = "world",
) -> int:
    """The step of a cell's latest training checkpoint (`steps` when its training finished); 0 when there is
    none or its `train_config.json` has other steps, seed, batch size, prediction type, trajectory source or
    pose-model options (then the cell starts afresh).

    LeRobot points `checkpoints/last` at a checkpoint only after writing it whole, so the step it names was
    saved completely, with its optimizer, scheduler and RNG state.
    """
    last = cell_dir / "train" / "checkpoints" / "last"
    try:
        cfg = json.loads((last / "pretrained_model" / "train_config.json").read_text())
        step = int(json.loads((last / "training_state" / "training_step.json").read_text())["step"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0
    saved = (cfg.get("steps"), cfg.get("seed"), cfg.get("batch_size"))
    policy = cfg.get("policy") or {}
    saved_type = policy.get("prediction_type", KEY_DEFAULTS["prediction_type"])
    source = policy.get("trajectory_training_source", KEY_DEFAULTS["trajectory_training_source"])
    frame = policy.get("pointcloud_frame", LEGACY_FIELD_VALUES["pointcloud_frame"])
    if (
        saved != (steps, seed, batch_size)
        or saved_type != prediction_type
        or source != trajectory_training_source
        or frame != pointcloud_frame
        or _other_pose_model(policy, pose_optimizer_lr)
    ):
        return 0
    return min(step, steps)


def _other_pose_model(policy: dict, pose_optimizer_lr: float | None = None) -> bool:
    """Whether a checkpoint's saved policy config has a pose model trained otherwise than today's defaults
    (and `pose_optimizer_lr`) would train it (a field it predates counts with the value it was trained
    with): such a cell is not resumed across the change, its training starts afresh."""
    spec = CONDITIONING_MODES.get(policy.get("conditioning"))
    if spec is None or not spec.has_pose_model:
        return False
    rate = DEFAULT_POSE_LR if pose_optimizer_lr is None else pose_optimizer_lr
    return pose_options(policy) != pose_options() or policy.get(POSE_LR, LEGACY_FIELD_VALUES[POSE_LR]) != rate


def _bar_seconds(log: str, steps: int) -> float | None:
    """The training bar's final elapsed time in a `train.log` of one uninterrupted run, else None."""
    done = [m for m in _BAR_ELAPSED.finditer(log) if m.group(1) == m.group(2) == str(steps)]
    if not done:
        return None
    h, m, sec = (int(g or 0) for g in done[-1].groups()[2:])
    return float(3600 * h + 60 * m + sec)


def training_seconds(cell_dir: Path, steps: int) -> float | None:
    """Wall time of a cell's finished training, summed over its runs (`TRAIN_RUNS_FILE`): each run from its
    start to the checkpoint the next run resumed from (what it did after that checkpoint is lost and not
    counted), the last one to its final checkpoint. Cells trained before that file existed: the training
    bar's elapsed time."""
    runs_path = cell_dir / TRAIN_RUNS_FILE
    if not runs_path.exists():
        log = cell_dir / "train.log"
        return _bar_seconds(log.read_text(errors="replace"), steps) if log.exists() else None
    runs = json.loads(runs_path.read_text())
    final = cell_dir / "train" / "checkpoints" / f"{steps:06d}" / "training_state" / "training_step.json"
    if "end" not in runs[-1]:
        if not final.exists():
            return None
        runs[-1]["end"] = final.stat().st_mtime
    return sum(r["end"] - r["start"] for r in runs)


def prune_checkpoints(cell_dir: Path, steps: int) -> None:
    """Delete a finished training's intermediate checkpoints (the final one, `last`, stays)."""
    for ckpt in (cell_dir / "train" / "checkpoints").glob("[0-9]*"):
        if ckpt.name != f"{steps:06d}":
            shutil.rmtree(ckpt)


def train_cell(
    cell_dir: Path, cmd: list[str], steps: int, seed: int, settings: BenchmarkSettings
) -> tuple[str, float | None, int]:
    """Run, resume or reuse one cell's training; return (this and earlier runs' log text, training
    seconds, the step it resumed from: 0 for a fresh start, `steps` when it had finished)."""
    saved = saved_training_step(
        cell_dir,
        steps,
        seed,
        settings.batch_size,
        settings.prediction_type,
        settings.trajectory_training_source,
        settings.pose_optimizer_lr,
        settings.pointcloud_frame,
    )
    log_path = cell_dir / "train.log"
    if saved == steps:
        logger.warning("%s: reusing its finished training", cell_dir)
    else:
        if saved == 0:
            if cell_dir.exists():
                logger.warning(
                    "removing %s (an interrupted cell without a checkpoint); it starts afresh", cell_dir
                )
                shutil.rmtree(cell_dir)
            cell_dir.mkdir(parents=True)
        else:
            logger.warning("%s: resuming its training from step %d of %d", cell_dir, saved, steps)
            config = cell_dir / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
            cmd = [cmd[0], f"--config_path={config}", "--resume=true"]
            for evaluation in cell_dir.glob("eval*"):  # not this training's
                shutil.rmtree(evaluation)
            for ckpt in (cell_dir / "train" / "checkpoints").glob("[0-9]*"):
                if int(ckpt.name) > saved:  # being written when the run died
                    shutil.rmtree(ckpt)
        runs_path = cell_dir / TRAIN_RUNS_FILE
        runs = json.loads(runs_path.read_text()) if saved and runs_path.exists() else []
        if runs:  # the run that died counts up to the checkpoint this one resumes from
            state = cell_dir / "train" / "checkpoints" / "last" / "training_state" / "training_step.json"
            runs[-1]["end"] = state.stat().st_mtime
        runs.append({"from_step": saved, "start": time.time()})
        runs_path.write_text(json.dumps(runs))
        if saved:
            with open(log_path, "a") as log:
                log.write(f"{RESUME_MARK}{saved}\n")
        run_logged(cmd, log_path, env={**os.environ, ENV_VAR: "1"}, echo=False, append=saved > 0)
        prune_checkpoints(cell_dir, steps)
    seconds = training_seconds(cell_dir, steps)
    if seconds is None:
        raise RuntimeError(f"{cell_dir}: its training ended without a checkpoint at step {steps}")
    return log_path.read_text(errors="replace"), seconds, saved


def _chunk_successes(info_path: Path, episodes: int) -> list[bool] | None:
    """The per-episode successes in a chunk's `eval_info.json`, or None when it is missing or incomplete."""
    try:
        info = json.loads(info_path.read_text())
        found = [bool(s) for t in info["per_task"] for s in t["metrics"]["successes"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return found if len(found) == episodes else None


def evaluate_cell(
    eval_dir: Path, task: str, method: str, checkpoint: Path, episodes: int, settings: BenchmarkSettings
) -> tuple[list[bool], str, int, float]:
    """Evaluate a cell in chunks of `settings.eval_chunk` episodes, each a `lerobot-eval` run into
    `eval_dir/seeds_<first>-<last>` (its log beside it); a chunk finished earlier is kept.

    Returns (success of each episode, in seed order; the chunks' logs; how many chunks were kept; the
    chunks' `lerobot-eval` wall seconds, kept ones included).
    """
    eval_dir.mkdir(parents=True, exist_ok=True)
    chunks = []
    for first in range(0, episodes, settings.eval_chunk):
        n = min(settings.eval_chunk, episodes - first)
        chunks.append(
            (
                settings.eval_seed + first,
                n,
                f"seeds_{settings.eval_seed + first}-{settings.eval_seed + first + n - 1}",
            )
        )
    wanted = {name for *_, name in chunks} | {f"{name}.log" for *_, name in chunks}
    for entry in eval_dir.iterdir():  # an earlier layout or other chunking: not this evaluation's
        if entry.name not in wanted:
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    successes, logs, kept, seconds = [], [], 0, 0.0
    for first_seed, n, name in chunks:
        out, log_path = eval_dir / name, eval_dir / f"{name}.log"
        found = _chunk_successes(out / "eval_info.json", n)
        if found is None:
            shutil.rmtree(out, ignore_errors=True)
            chunk_settings = replace(settings, eval_seed=first_seed)
            t0 = time.perf_counter()
            run_logged(eval_command(task, method, checkpoint, n, chunk_settings, out), log_path, echo=False)
            found = _chunk_successes(out / "eval_info.json", n)
            if found is None:
                raise RuntimeError(f"lerobot-eval wrote no {n} episode results to {out}/eval_info.json")
            (out / CHUNK_SECONDS_FILE).write_text(f"{time.perf_counter() - t0:.1f}\n")
        else:
            kept += 1
        successes += found
        seconds += (
            float((out / CHUNK_SECONDS_FILE).read_text()) if (out / CHUNK_SECONDS_FILE).exists() else 0.0
        )
        logs.append(log_path.read_text(errors="replace") if log_path.exists() else "")
    return successes, "".join(logs), kept, seconds


def run_cell(task: str, method: str, seed: int, settings: BenchmarkSettings, output_dir: Path) -> dict:
    """Train and evaluate one cell; return its record (not yet written).

    An interrupted cell resumes (`train_cell`, `evaluate_cell`); the record says from which training step
    (`training_resumed_from`: 0 = trained in one run) and how many evaluation chunks were reused.
    """
    settings = replace(settings, pose_optimizer_lr=pose_lr(task, settings))  # the task's concrete rate
    values = resolve(task, settings)
    cell_dir = output_dir / "cells" / task_name(task) / cell_dir_name(task, method, settings) / f"seed{seed}"
    timings = {}
    t0 = time.perf_counter()
    data, memory_path, meta = ensure_demos(task, output_dir / "demos", values["num_demos"])
    timings["demos_s"] = time.perf_counter() - t0

    train_dir = cell_dir / "train"
    cmd = train_command(task, method, seed, values["steps"], settings, data, memory_path, meta, train_dir)
    log, timings["train_s"], resumed_from = train_cell(cell_dir, cmd, values["steps"], seed, settings)
    losses = parse_losses(log, log_freq=50)
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"

    successes, eval_log, chunks_reused, timings["eval_s"] = evaluate_cell(
        cell_dir / eval_dir_name(settings), task, method, checkpoint, values["eval_episodes"], settings
    )
    k, n = sum(successes), len(successes)
    overlap = set(range(settings.eval_seed, settings.eval_seed + n)) & set(
        meta["demo_seeds"] + meta["failed_seeds"]
    )
    if overlap:
        raise RuntimeError(
            f"{task}: evaluation seeds {sorted(overlap)} are demo seeds; choose another --eval_seed."
        )
    return {
        **cell_key(task, method, seed, settings),
        "successes": k,
        "episodes": n,
        "success_rate": k / max(n, 1),
        "wilson95": list(wilson_interval(k, n)),
        "per_seed": {str(settings.eval_seed + i): ok for i, ok in enumerate(successes)},
        "final_loss": losses[-1][1] if losses else None,
        "loss_curve": losses[:: max(len(losses) // 50, 1)],
        "timings_s": timings,
        # interrupted earlier: the training step it resumed from (`steps`: only evaluated again), and how
        # many evaluation chunks of `eval_chunk` episodes were kept
        "training_resumed_from": resumed_from,
        "eval_chunks_reused": chunks_reused,
        "git_commit": git_commit(),
        "settings": asdict(settings),
        **eval_events(eval_log),
        "demo_seeds": meta["demo_seeds"],
        "contact_label": meta.get("contact_label"),
        "policy_config": json.loads((checkpoint / "config.json").read_text()),
        "checkpoint": str(checkpoint),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "cpu_count": os.cpu_count(),
    }


def run_benchmark(
    tasks: list[str],
    methods: list[str],
    seeds: list[int],
    settings: BenchmarkSettings,
    output_dir: Path,
    results: Path,
) -> list[dict]:
    """Every missing cell of tasks × methods × seeds, in that order; each record is appended as it
    finishes."""
    from .affordance.anchor import ANCHOR_MODES

    for task in tasks:
        if task not in TASKS:
            raise ValueError(f"--tasks: {task!r} is not a task; choose from {list(TASKS)}.")
    for method in methods:
        if method not in CONDITIONING_MODES:
            raise ValueError(
                f"--methods: {method!r} is not a method; choose from {sorted(CONDITIONING_MODES)}."
            )
    for name, value, known in (
        ("prediction_type", settings.prediction_type, PREDICTION_TYPES),
        ("anchor_mode", settings.anchor_mode, ANCHOR_MODES),
        ("trajectory_training_source", settings.trajectory_training_source, TRAJECTORY_SOURCES),
        ("pointcloud_frame", settings.pointcloud_frame, POINTCLOUD_FRAMES),
    ):
        if value not in known:
            raise ValueError(f"--{name}={value!r}: choose from {list(known)}.")
    if settings.pose_optimizer_lr is not None and not settings.pose_optimizer_lr > 0:
        raise ValueError(f"--pose_optimizer_lr must be > 0, got {settings.pose_optimizer_lr}.")
    no_pose = [m for m in methods if not CONDITIONING_MODES[m].has_pose_model]
    if settings.trajectory_training_source != KEY_DEFAULTS["trajectory_training_source"] and no_pose:
        raise ValueError(
            f"--trajectory_training_source={settings.trajectory_training_source!r} applies to the methods "
            f"with a pose model (traj, spot, full), not {no_pose}: run those apart."
        )
    fields_ = cell_key(tasks[0], methods[0], 0, settings)
    keys = [{k: record_value(r, k) for k in fields_} for r in load_records(results)]
    cells = [(t, m, s) for t in tasks for s in seeds for m in methods]
    new = []
    for i, (task, method, seed) in enumerate(cells):
        key = cell_key(task, method, seed, settings)
        if key in keys:
            print(
                f"[{i + 1}/{len(cells)}] {task} {method} seed {seed}: done earlier (in {results})", flush=True
            )
            continue
        print(f"[{i + 1}/{len(cells)}] {task} {method} seed {seed}: running", flush=True)
        record = run_cell(task, method, seed, settings, output_dir)
        results.parent.mkdir(parents=True, exist_ok=True)
        with open(results, "a") as f:
            f.write(json.dumps(record) + "\n")
        lo, hi = record["wilson95"]
        print(
            f"[{i + 1}/{len(cells)}] {task} {method} seed {seed}: {record['successes']}/{record['episodes']} "
            f"[{100 * lo:.1f}, {100 * hi:.1f}] %, train {record['timings_s']['train_s']:.0f} s, "
            f"eval {record['timings_s']['eval_s']:.0f} s",
            flush=True,
        )
        new.append(record)
    return new


def run_steps_sweep(
    tasks: list[str],
    methods: list[str],
    seeds: list[int],
    grid: list[int],
    settings: BenchmarkSettings,
    output_dir: Path,
    results: Path,
) -> list[dict]:
    """The cells of `run_benchmark` once per training step count of `grid` (fewest first), evaluated on a
    validation seed range: what chooses `CPU_STEPS` (`steps_curve`). The final range (from
    `FINAL_EVAL_SEED`) is refused: it is used for nothing else. A step count equal to the protocol's reuses
    the protocol cell's training from the same `output_dir` (its evaluation goes to `eval-<seed>/`)."""
    if len(set(grid)) < 2 or any(s <= 0 for s in grid):
        raise ValueError(f"--steps_grid needs two or more positive step counts, got {grid}.")
    for task in tasks:
        episodes = resolve(task, settings)["eval_episodes"]
        if settings.eval_seed + episodes > FINAL_EVAL_SEED:
            raise ValueError(
                f"--steps_grid chooses the training steps, so it evaluates on validation seeds: seeds "
                f"{settings.eval_seed}-{settings.eval_seed + episodes - 1} reach the final range (from "
                f"{FINAL_EVAL_SEED}, used for nothing else); pass --eval_seed={VALIDATION_SEED}."
            )
    new = []
    for steps in sorted(set(grid)):
        new += run_benchmark(tasks, methods, seeds, replace(settings, steps=steps), output_dir, results)
    return new


def _steps_groups(records: list[dict]) -> dict[tuple, dict[int, dict]]:
    """Records that differ only in `steps`, by their other key fields, then by steps (two or more)."""
    groups: dict[tuple, dict[int, dict]] = {}
    for r in current_cells(records):
        groups.setdefault(key_without(r, "steps"), {})[r.get("steps")] = r
    return {k: v for k, v in groups.items() if len(v) > 1}


def chosen_steps(records: list[dict]) -> dict[str, int]:
    """Per task, the step count of a steps sweep (`run_steps_sweep`) with the most validation successes
    summed over its methods and training seeds (among the counts every one of them ran); ties: the protocol's
    count (`CPU_STEPS`) when it is one of them (a tie is no evidence to move; a sweep where every count
    scores 0 keeps it), else the fewest steps, the cheaper protocol."""
    return _choose_steps(_steps_groups(records))


def _choose_steps(groups: dict[tuple, dict[int, dict]]) -> dict[str, int]:
    """`chosen_steps` of the groups `_steps_groups` made."""
    by_task: dict[str, list[dict[int, dict]]] = {}
    for key, by_steps in groups.items():
        by_task.setdefault(dict(key)["task"], []).append(by_steps)
    chosen = {}
    for task, runs in by_task.items():
        common = set.intersection(*(set(r) for r in runs))
        if common:
            total = {n: sum(r[n]["successes"] for r in runs) for n in common}
            top = max(total.values())
            best = [n for n in sorted(common) if total[n] == top]
            chosen[task] = CPU_STEPS[task] if CPU_STEPS.get(task) in best else best[0]
    return chosen


def steps_curve(records: list[dict], out_dir: Path) -> tuple[Path, Path]:
    """`compare_steps.md` (each swept cell's validation successes, Wilson interval and final training loss
    per step count; the step count `chosen_steps` picks per task) and `compare_steps.png` (per task: the
    training loss of each method's longest run, and validation success against steps with Wilson
    whiskers) in `out_dir`. Refuses records evaluated on the final seed range."""
    from .plots import loss_curve, pyplot, save_figure

    groups = _steps_groups(records)
    if not groups:
        raise ValueError(
            "no cell was run at more than one step count (run a sweep: affordtraj-benchmark "
            f"--steps_grid=1200,2400,4800 --eval_seed={VALIDATION_SEED} ...)."
        )
    final = sorted(
        {
            dict(k)["task"]
            for k, v in groups.items()
            for r in v.values()
            if max(map(int, r["per_seed"])) >= FINAL_EVAL_SEED
        }
    )
    if final:
        raise ValueError(
            f"{final}: these step counts were evaluated on the final seed range (from {FINAL_EVAL_SEED}); "
            "choosing the steps on it would tune on the final numbers: sweep on "
            f"--eval_seed={VALIDATION_SEED}."
        )
    chosen = _choose_steps(groups)
    lines = [
        "| task | method | training seed | steps | successes | 95 % Wilson | final training loss |",
        "|---" * 7 + "|",
    ]
    tasks = sorted(
        {dict(k)["task"] for k in groups}, key=lambda t: TASK_ORDER.index(t) if t in TASK_ORDER else 99
    )
    rank = {m: i for i, m in enumerate(METHOD_NAMES)}  # table order, and each method's colour `C<rank>`

    def task_runs(task: str) -> list[tuple[dict, dict[int, dict]]]:
        """The task's swept cells in `METHOD_NAMES` order, then by training seed."""
        runs = [(dict(k), v) for k, v in groups.items() if dict(k)["task"] == task]
        return sorted(runs, key=lambda kv: (rank.get(kv[0]["method"], len(rank)), kv[0]["train_seed"]))

    for task in tasks:
        for key, by_steps in task_runs(task):
            for steps, r in sorted(by_steps.items()):
                lo, hi = r["wilson95"]
                loss = "—" if r.get("final_loss") is None else f"{r['final_loss']:.4f}"
                mark = " (chosen)" if chosen.get(task) == steps else ""
                lines.append(
                    f"| {task} | {METHOD_NAMES.get(key['method'], key['method'])} | {key['train_seed']} | "
                    f"{steps}{mark} | {r['successes']}/{r['episodes']} | "
                    f"[{100 * lo:.1f}, {100 * hi:.1f}] % | {loss} |"
                )
    seeds = sorted({int(s) for v in groups.values() for r in v.values() for s in r["per_seed"]})
    lines += [
        "",
        f"Validation seeds {seeds[0]}-{seeds[-1]}. Chosen per task: the step count with the most successes "
        "summed over the methods (ties: the protocol's count if tied, else the fewest steps): "
        + ", ".join(f"{t} {chosen[t]} (protocol today: {CPU_STEPS.get(t)})" for t in tasks if t in chosen)
        + ". Each step count is its own training run (the learning-rate schedule spans its steps).",
    ]
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "compare_steps.md"
    md.write_text("\n".join(lines) + "\n")

    plt = pyplot()
    fig, axes = plt.subplots(len(tasks), 2, figsize=(10, 3.2 * len(tasks)), squeeze=False)
    for row, task in zip(axes, tasks, strict=True):
        runs = task_runs(task)
        for j, (key, by_steps) in enumerate(runs):
            name = f"{METHOD_NAMES.get(key['method'], key['method'])} (seed {key['train_seed']})"
            color = f"C{rank.get(key['method'], len(rank))}"  # one per method on every task's row
            longest = by_steps[max(by_steps)]
            loss_curve(row[0], [tuple(p) for p in longest.get("loss_curve") or []], label=name, color=color)
            xs = np.array(sorted(by_steps), dtype=float)
            ks = np.array([by_steps[int(x)]["successes"] for x in xs])
            ns = np.array([by_steps[int(x)]["episodes"] for x in xs])
            bounds = np.array([wilson_interval(k, n) for k, n in zip(ks, ns, strict=True)])
            rate = 100 * ks / ns
            offset = (j - (len(runs) - 1) / 2) * 0.01 * xs.max()
            row[1].errorbar(
                xs + offset,
                rate,
                yerr=[rate - 100 * bounds[:, 0], 100 * bounds[:, 1] - rate],
                marker="o",
                capsize=3,
                color=color,
                label=name,
            )
        if task in CPU_STEPS:
            row[1].axvline(CPU_STEPS[task], color="grey", ls="--", lw=1, label="protocol steps today")
        if task in chosen:
            row[1].axvline(chosen[task], color="black", ls=":", lw=1.2, label=f"chosen: {chosen[task]}")
        row[0].set_title(f"{task}: training loss", fontsize=10)
        row[0].legend(fontsize=7)
        row[1].set_title(f"{task}: validation success, 95 % Wilson", fontsize=10)
        row[1].set_xlabel("training steps")
        row[1].set_ylabel("success (%)")
        row[1].set_ylim(-3, 103)
        row[1].grid(alpha=0.3)
        row[1].legend(fontsize=7)
    png = save_figure(fig, out_dir / "compare_steps.png")
    return md, png


def _fmt_cell(records: list[dict]) -> str:
    if len(records) == 1:
        r = records[0]
        lo, hi = r["wilson95"]
        return (
            f"{r['successes']}/{r['episodes']} = {100 * r['success_rate']:.0f} "
            f"[{100 * lo:.0f}, {100 * hi:.0f}]"
        )
    rates = np.array([100 * r["success_rate"] for r in records])
    return f"{rates.mean():.1f} ± {rates.std(ddof=1):.1f} ({len(records)} seeds)"


def protocol_steps_records(records: list[dict]) -> tuple[list[dict], list[dict]]:
    """Records for one table, and those left out: of a cell run at several training step counts on the final
    seeds, the one at the protocol's (`CPU_STEPS`) stays and the others (an earlier protocol's count) are
    left out. A cell run at several counts on validation seeds, or at none of them the protocol's, is a
    steps sweep (`run_steps_sweep`), not a table: refused."""
    groups = [(dict(key)["task"], runs) for key, runs in _steps_groups(records).items()]
    swept = sorted(
        {
            task
            for task, runs in groups
            if CPU_STEPS.get(task) not in runs or any(r["eval_seed"] < FINAL_EVAL_SEED for r in runs.values())
        }
    )
    if swept:
        raise ValueError(
            f"the records hold {swept} cells at several step counts (on validation seeds, or none at the "
            "protocol's `CPU_STEPS`): a steps sweep, not a table; render it with --compare=steps (the "
            "protocol table from the protocol's results file)."
        )
    left = [r for task, runs in groups for n, r in runs.items() if n != CPU_STEPS[task]]
    return [r for r in records if not any(r is x for x in left)], left


def report(records: list[dict], out_dir: Path, baseline: str = "dp3") -> tuple[Path, Path]:
    """`benchmark.md` (per task and average, paper beside ours, paired McNemar against `baseline`) and
    `benchmark.png` (grouped bars with Wilson whiskers) in `out_dir`."""
    from .plots import pyplot, save_figure, success_bars

    if not records:
        raise ValueError("no benchmark records to report (run some cells first).")
    records = current_cells(records)
    types = sorted({record_value(r, "prediction_type") for r in records})
    if len(types) > 1:
        raise ValueError(
            f"the records mix prediction types {types}: one table is one protocol; report them apart "
            "(affordtraj-benchmark --report --prediction_type=<type>)."
        )
    records, earlier_steps = protocol_steps_records(records)
    tasks = [t for t in TASK_ORDER if any(r["task"] == t for r in records)]
    tasks += sorted({r["task"] for r in records} - set(tasks))
    methods = [m for m in METHOD_NAMES if any(r["method"] == m for r in records)]
    by = {}
    for r in records:
        by.setdefault((r["task"], r["method"]), []).append(r)
    lines = ["| method | " + " | ".join(tasks) + " | average |", "|---" * (len(tasks) + 2) + "|"]
    for m in methods:
        cells, rates = [], []
        for t in tasks:
            rs = by.get((t, m), [])
            cells.append((_fmt_cell(rs) + ("" if all(map(is_current, rs)) else " †")) if rs else "—")
            if rs:
                rates.append(np.mean([r["success_rate"] for r in rs]))
        avg = f"{100 * np.mean(rates):.1f}" + (
            "" if len(rates) == len(tasks) else f" ({len(rates)} task{'s' if len(rates) > 1 else ''})"
        )
        lines.append(f"| {METHOD_NAMES.get(m, m)} (ours) | " + " | ".join(cells) + f" | {avg} |")
    for m in methods:
        if m in PAPER_RESULTS:
            vals = [PAPER_RESULTS[m].get(t) for t in tasks]
            cells = [f"{v[0]:.1f} ± {v[1]:.1f}" if v else "—" for v in vals]
            shown = np.mean([v[0] for v in vals if v])
            full = np.mean([PAPER_RESULTS[m][t][0] for t in TASK_ORDER])
            avg = f"{shown:.1f}" + ("" if len(tasks) == len(TASK_ORDER) else f" (all 6 tasks: {full:.1f})")
            lines.append(f"| {METHOD_NAMES[m]} (paper) | " + " | ".join(cells) + f" | {avg} |")
    legend = (
        "Ours: successes/episodes = % [95 % Wilson interval], evaluation seeds from each record's "
        f"`eval_seed`; several training seeds: mean ± std; action prediction type: {types[0]}. Paper: "
        "mean ± std over 5 seeds × 30 trials."
    )
    older = [r for r in records if not is_current(r)]
    if older:
        which = ", ".join(f"{r['task']} {r['method']} ({r['git_commit'][:7]})" for r in older)
        legend += (
            f" †: the cell's pose model trained under earlier pose options than today's ({pose_options()}): "
            f"{which}; re-running the cell replaces it here."
        )
    if earlier_steps:
        which = ", ".join(
            f"{r['task']} {r['method']} at {r['steps']} steps ({r['git_commit'][:7]})" for r in earlier_steps
        )
        legend += (
            f" Left out, run at an earlier protocol's training steps (today's: `CPU_STEPS`, chosen on "
            f"validation seeds): {which}."
        )
    lines += ["", legend, ""]
    tests = []
    for t in tasks:
        for base in by.get((t, baseline), []):
            for m in methods:
                for r in by.get((t, m), []):
                    if m == baseline or r["train_seed"] != base["train_seed"]:
                        continue
                    shared = sorted(set(r["per_seed"]) & set(base["per_seed"]), key=int)
                    if not shared:
                        continue
                    only_m, only_b, p = mcnemar_exact(
                        [r["per_seed"][s] for s in shared], [base["per_seed"][s] for s in shared]
                    )
                    tests.append(
                        f"| {t} | {METHOD_NAMES.get(m, m)} | {r['train_seed']} | {len(shared)} | {only_m} | "
                        f"{only_b} | {p:.3g} |"
                    )
    if tests:
        name = METHOD_NAMES.get(baseline, baseline)
        header = (
            "| task | method | training seed | paired episodes | only method succeeds "
            f"| only {name} succeeds | p |"
        )
        lines += [
            f"Paired exact McNemar against {name} on shared evaluation seeds:",
            "",
            header,
            "|---|---|---|---|---|---|---|",
            *tests,
            "",
        ]
    commits = sorted({r["git_commit"] for r in records})
    short = [c[:12] + ("-dirty" if c.endswith("-dirty") else "") for c in commits]
    lines.append(f"Cells ran at commit(s): {', '.join(short)}.")
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / "benchmark.md"
    md.write_text("\n".join(lines) + "\n")

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(tasks) + 2), 4))
    series, reference = {}, {}
    for m in methods:
        cells = []
        for t in tasks:
            rs = by.get((t, m), [])
            n = sum(r["episodes"] for r in rs)
            cells.append((sum(r["successes"] for r in rs), n) if n else None)
        series[METHOD_NAMES.get(m, m)] = cells
        if m in PAPER_RESULTS:
            reference[METHOD_NAMES.get(m, m)] = [PAPER_RESULTS[m].get(t, (None,))[0] for t in tasks]
    success_bars(ax, [task_name(t) for t in tasks], series, reference)
    ax.set_title("ManiSkill3 success, 95 % Wilson intervals (◆ paper)", fontsize=10)
    ax.legend(fontsize=8, ncol=min(len(methods), 4))
    png = save_figure(fig, out_dir / "benchmark.png")
    return md, png


def compare_variants(records: list[dict], field: str, out_dir: Path) -> Path:
    """`compare_<field>.md` in `out_dir`: for each cell (task, method, training seed, evaluation seeds and
    every other key field alike) run with several values of the key field `field`, each value's successes
    with its Wilson interval and, against the field's default setting, the paired exact McNemar test on the
    evaluation seeds both share. E.g. `field="trajectory_training_source"`: ground_truth vs noised vs
    predicted."""
    if not records:
        raise ValueError("no benchmark records to compare (run some cells first).")
    if field not in KEY_DEFAULTS:
        raise ValueError(
            f"--compare={field!r}: choose a varied key field, one of {sorted(KEY_DEFAULTS)}, or steps (a "
            "steps sweep: `steps_curve`)."
        )

    def reference_of(task: str):  # today's default (the pose model's rate: the task's protocol rate)
        if field == POSE_OPTIONS:
            return pose_options()
        return pose_lr(task, BenchmarkSettings()) if field == POSE_LR else getattr(BenchmarkSettings(), field)

    reference_name = {POSE_LR: "the protocol rate", POSE_OPTIONS: "today's pose options"}.get(
        field, getattr(BenchmarkSettings(), field, None)
    )
    groups: dict[tuple, dict] = {}
    for r in records:
        rest = key_without(r, field)
        groups.setdefault(rest, {})[record_value(r, field)] = r
    header = (
        f"| task | method | training seed | `{field}` | successes | 95 % Wilson | paired episodes "
        f"| only this succeeds | only {reference_name} succeeds | p |"
    )
    lines = [header, "|---" * 10 + "|"]
    for rest, by_value in groups.items():
        if len(by_value) < 2:
            continue
        key = dict(rest)
        reference = reference_of(key["task"])
        base = by_value.get(reference)
        others = sorted((v for v in by_value if v != reference), key=lambda v: (v is None, v or 0))
        for value in [reference] + others:
            r = by_value.get(value)
            if r is None:
                continue
            lo, hi = r["wilson95"]
            if base is not None and r is not base:
                shared = sorted(set(r["per_seed"]) & set(base["per_seed"]), key=int)
                only_r, only_b, p = mcnemar_exact(
                    [r["per_seed"][s] for s in shared], [base["per_seed"][s] for s in shared]
                )
                paired = f"{len(shared)} | {only_r} | {only_b} | {p:.3g}"
            else:
                paired = "— | — | — | —"
            name = METHOD_NAMES.get(key["method"], key["method"])
            lines.append(
                f"| {key['task']} | {name} | {key['train_seed']} | {value} | "
                f"{r['successes']}/{r['episodes']} | [{100 * lo:.1f}, {100 * hi:.1f}] % | {paired} |"
            )
    if len(lines) == 2:
        raise ValueError(f"no cell was run with more than one `{field}` value (nothing to compare).")
    seeds = sorted({int(s) for r in records for s in r["per_seed"]})
    legend = (
        f"Evaluation seeds {seeds[0]}-{seeds[-1]}; p: exact McNemar on the seeds both runs share, against "
        f"`{field}={reference}`."
    )
    lines += ["", legend]
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"compare_{field}.md"
    path.write_text("\n".join(lines) + "\n")
    return path
