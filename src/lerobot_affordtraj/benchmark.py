"""The ManiSkill3 benchmark: cells (task, method, training seed) of demos → memory → `lerobot-train` →
`lerobot-eval`, one JSON record per finished cell, and the report (markdown table + bar chart).

A cell's record holds everything needed to trust and repeat it: successes per evaluation seed, the Wilson
interval, steps, wall times, the git commit, the benchmark settings and the trained policy's config.
Records are appended to one JSON-lines file; a cell whose key (`cell_key`) is already there is never run
again, and a cell that was interrupted (its directory exists without a record) is deleted and restarted.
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
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .configuration_affordtraj import METHOD_NAMES
from .fast_dataset import ENV_VAR
from .progress import LOG_INTERVAL_S
from .sim.maniskill.tasks import ALL_TASKS, PAPER_DEMO_COUNTS, TASKS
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
#: CPU protocol training steps per task at batch 32: provisionally the quickstart's 2400 everywhere, until
#: each task's validation curve (`VALIDATION_SEED`) is measured (docs/benchmark.md).
CPU_STEPS = {task: 2400 for task in TASK_ORDER}
#: Seed ranges. Final numbers: from `FINAL_EVAL_SEED`, never used for anything else (not for choosing steps,
#: not for tuning). Validation (choosing steps): from `VALIDATION_SEED`. Demos use 0, 1, ...
FINAL_EVAL_SEED = 200_000
#: What `ManiSkillEnv` logs for a frame that reused the previous cloud (counted per cell).
EMPTY_CLOUD_WARNING = "Reusing the previous frame's cloud"
VALIDATION_SEED = 150_000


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
    }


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
    log_freq * (i + 1) instead.
    """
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


def run_logged(cmd: list[str], log_path: Path, env: dict | None = None, echo: bool = True) -> str:
    """Run a CLI, streaming its output to `log_path` (and the terminal); raise with the tail on failure.

    The CLI's tqdm bars (LeRobot's training and rollout bars) write to a pipe here: they are throttled through
    tqdm's `TQDM_MININTERVAL` default (one redraw every `progress.LOG_INTERVAL_S`); the redraws a bar makes
    within one line collapse to its last state (`collapse_progress`), and lines that are only a bar's redraw
    (nested bars such as LeRobot's rollout bar redraw at every step through `set_postfix`, a line below the
    outer bar) are written once per `LOG_INTERVAL_S` per bar, plus each bar's last state at the end. So a log
    holds every message of the CLI and a bar state every 30 s, not one line per update.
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

    with (
        open(log_path, "w", buffering=1) as log,  # line-buffered: `tail -f` shows progress as it comes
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
    generation, i.e. one without `meta/affordtraj_demos.json`, is removed and regenerated).

    Returns (dataset root, memory file, the dataset's `affordtraj_demos.json`); the quickstart uses it too.
    """
    from .sim.maniskill.demos import generate_demos

    data = demos_root / task_name(task)
    memory_path = demos_root / f"{task_name(task)}_memory.safetensors"
    meta_path = data / "meta" / "affordtraj_demos.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        if len(meta["demo_seeds"]) < num_demos:
            raise ValueError(
                f"{data} holds {len(meta['demo_seeds'])} demos, the cell needs {num_demos}: use another "
                "--output_dir (the benchmark never mixes demo sets)."
            )
    else:
        for path in (data, Path(f"{data}_memory"), Path(f"{data}_planner")):
            if path.exists():
                logger.warning("removing %s (an interrupted demo generation)", path)
                shutil.rmtree(path)
        demos_root.mkdir(parents=True, exist_ok=True)
        report = generate_demos(task, data, num_demos, demo_seed)
        print(
            f"{task} demos: {report.succeeded}/{report.requested} ({report.attempted} attempts, failed seeds "
            f"{report.failed_seeds})",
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
        f"--save_freq={steps}",
        "--log_freq=50",
        f"--output_dir={train_dir}",
        f"--policy.affordance_memory_path={memory_path}",
        f"--policy.anchor_camera={meta['camera']}",
        f"--policy.anchor_target_segmentation_ids=[{meta['source_segmentation_id']}]",
        f"--policy.anchor_mode={settings.anchor_mode}",
        "--policy.push_to_hub=false",
        "--wandb.enable=false",
    ]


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


def finished_training(cell_dir: Path, steps: int, seed: int, batch_size: int) -> float | None:
    """Seconds a cell's finished training took, when `cell_dir` holds one for these settings; else None.

    Finished: `train.log` says "End of training" and the last checkpoint's `train_config.json` has these
    steps, seed and batch size. The time is the training bar's final elapsed time (the log's last bar state).
    """
    config = cell_dir / "train" / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    log_path = cell_dir / "train.log"
    if not (config.exists() and log_path.exists()):
        return None
    log = log_path.read_text(errors="replace")
    try:
        cfg = json.loads(config.read_text())
    except json.JSONDecodeError:
        return None
    if "End of training" not in log or (cfg.get("steps"), cfg.get("seed"), cfg.get("batch_size")) != (
        steps,
        seed,
        batch_size,
    ):
        return None
    done = [m for m in _BAR_ELAPSED.finditer(log) if m.group(1) == m.group(2) == str(steps)]
    if not done:
        return None
    h, m, sec = (int(g or 0) for g in done[-1].groups()[2:])
    return float(3600 * h + 60 * m + sec)


def run_cell(task: str, method: str, seed: int, settings: BenchmarkSettings, output_dir: Path) -> dict:
    """Train and evaluate one cell; return its record (not yet written).

    A cell interrupted during its evaluation keeps its finished training (`finished_training`) and only
    evaluates again (the record says `training_reused`); any other interrupted cell restarts from scratch.
    """
    values = resolve(task, settings)
    cell_dir = output_dir / "cells" / task_name(task) / method / f"seed{seed}"
    timings = {}
    reused = finished_training(cell_dir, values["steps"], seed, settings.batch_size)
    if reused is not None:
        logger.warning("%s: reusing its finished training; only the evaluation runs again", cell_dir)
        shutil.rmtree(cell_dir / "eval", ignore_errors=True)
    elif cell_dir.exists():
        logger.warning("removing %s (an interrupted cell); it restarts from scratch", cell_dir)
        shutil.rmtree(cell_dir)
    cell_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    data, memory_path, meta = ensure_demos(task, output_dir / "demos", values["num_demos"])
    timings["demos_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    train_dir = cell_dir / "train"
    if reused is None:
        cmd = train_command(task, method, seed, values["steps"], settings, data, memory_path, meta, train_dir)
        log = run_logged(cmd, cell_dir / "train.log", env={**os.environ, ENV_VAR: "1"}, echo=False)
        timings["train_s"] = time.perf_counter() - t0
    else:
        log = (cell_dir / "train.log").read_text(errors="replace")
        timings["train_s"] = reused
    losses = parse_losses(log, log_freq=50)
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"

    t0 = time.perf_counter()
    eval_dir = cell_dir / "eval"
    eval_log = run_logged(
        eval_command(task, method, checkpoint, values["eval_episodes"], settings, eval_dir),
        cell_dir / "eval.log",
        echo=False,
    )
    timings["eval_s"] = time.perf_counter() - t0
    info = json.loads((eval_dir / "eval_info.json").read_text())
    successes = [bool(s) for t in info["per_task"] for s in t["metrics"]["successes"]]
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
        "training_reused": reused is not None,  # trained earlier, evaluated after an interruption
        "git_commit": git_commit(),
        "settings": asdict(settings),
        # frames whose cloud came out empty and reused the previous one (ManiSkillEnv warns on each)
        "empty_cloud_frames": eval_log.count(EMPTY_CLOUD_WARNING),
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
    from .configuration_affordtraj import CONDITIONING_MODES

    for task in tasks:
        if task not in TASKS:
            raise ValueError(f"--tasks: {task!r} is not a task; choose from {list(TASKS)}.")
    for method in methods:
        if method not in CONDITIONING_MODES:
            raise ValueError(
                f"--methods: {method!r} is not a method; choose from {sorted(CONDITIONING_MODES)}."
            )
    keys = [{k: r.get(k) for k in cell_key(tasks[0], methods[0], 0, settings)} for r in load_records(results)]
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


def report(records: list[dict], out_dir: Path, baseline: str = "dp3") -> tuple[Path, Path]:
    """`benchmark.md` (per task and average, paper beside ours, paired McNemar against `baseline`) and
    `benchmark.png` (grouped bars with Wilson whiskers) in `out_dir`."""
    from .plots import pyplot, save_figure, success_bars

    if not records:
        raise ValueError("no benchmark records to report (run some cells first).")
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
            cells.append(_fmt_cell(rs) if rs else "—")
            if rs:
                rates.append(np.mean([r["success_rate"] for r in rs]))
        avg = f"{100 * np.mean(rates):.1f}" + ("" if len(rates) == len(tasks) else f" ({len(rates)} tasks)")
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
        "`eval_seed`; several training seeds: mean ± std. Paper: mean ± std over 5 seeds × 30 trials."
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
