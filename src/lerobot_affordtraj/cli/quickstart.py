"""`affordtraj-quickstart`: the whole loop on ManiSkill3 PushCube, on this machine, in one command.

    affordtraj-quickstart                         # AffordTrajDP (conditioning=full)
    affordtraj-quickstart --conditioning=dp3      # the DP3 baseline: same demos, same eval seeds

1. scripted PushCube demos -> LeRobotDataset (`affordtraj-maniskill-demos`; reused when present),
2. the affordance memory from their first frames (`affordtraj-build-memory`),
3. `lerobot-train --policy.type=affordtraj --policy.preset=small` (the real CLI),
4. `lerobot-eval --env.type=maniskill` on `eval_episodes` held-out seeds (from `eval_seed`, disjoint from
   the demo seeds),
5. prints the success rate with a 95 % Wilson interval, where the videos are, and a plot
   (training loss and per-episode success), and writes `summary.json`.
"""

import json
import logging
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import draccus

from ..benchmark import ensure_demos, eval_events, parse_losses, run_logged
from ..fast_dataset import ENV_VAR
from ..model_card import build_model_card
from ..plots import loss_curve, per_seed_strip, pyplot, save_figure, success_bars
from ..stats import wilson_interval
from .help_text import documented

logger = logging.getLogger(__name__)


@documented
@dataclass
class QuickstartConfig:
    """Args:
    task: ManiSkill task (a scripted demonstrator must exist).
    conditioning: Policy conditioning (full = AffordTrajDP, dp3 = the baseline, or center/contact/traj).
    num_demos: Demonstrations to generate.
    demo_seed: First demo seed.
    steps: Training steps.
    batch_size: Training batch size.
    num_workers: Data-loader workers. 0 (load in the training process) is the fastest on a 2-core machine,
        where worker processes compete with training for the cores (docs/maniskill.md, "Training speed").
    eval_episodes: Held-out evaluation episodes.
    eval_seed: First evaluation seed (demo seeds start at demo_seed; keep them disjoint).
    anchor_mode: "perception" (RGB-D retrieval + transfer at eval; needs env.perception) or "privileged".
    output_dir: Where data, memory, checkpoints, eval results and the plot go.
    """

    task: str = "PushCube-v1"
    conditioning: str = "full"
    num_demos: int = 30
    demo_seed: int = 0
    steps: int = 2400
    batch_size: int = 32
    num_workers: int = 0
    eval_episodes: int = 50
    eval_seed: int = 10_000
    anchor_mode: str = "perception"
    output_dir: str = "outputs/quickstart"


def plot_results(
    losses: list[tuple[int, float]],
    successes: list[bool],
    path: Path,
    title: str,
    seeds: list[int] | None = None,
) -> Path:
    """One PNG: training loss against step (left), the success rate with its 95 % Wilson interval (middle),
    and the outcome of every evaluation seed (right)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), gridspec_kw={"width_ratios": [3, 1.2, 3]})
    loss_curve(axes[0], losses)
    axes[0].set_title("training loss", fontsize=10)
    k, n = sum(successes), len(successes)
    success_bars(axes[1], [title], {"success": [(k, n) if n else None]})
    lo, hi = wilson_interval(k, n)
    axes[1].set_title(f"{k}/{n} = {100 * k / max(n, 1):.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]", fontsize=10)
    per_seed_strip(axes[2], seeds if seeds is not None else list(range(n)), successes)
    axes[2].set_title("per evaluation episode", fontsize=10)
    return save_figure(fig, path)


def write_model_card(checkpoint: Path, dataset_repo_id: str, result: dict) -> Path:
    """The Hub card (`model_card.py`) with this run's measured success, as `README.md` in the checkpoint, so
    `huggingface-cli upload <repo> <checkpoint>` publishes it with the weights."""
    from lerobot.configs.policies import PreTrainedConfig

    config = PreTrainedConfig.from_pretrained(checkpoint)
    card = build_model_card(config, dataset_repo_id, results=[result], env_task=result["task"])
    card.save(str(checkpoint / "README.md"))
    return checkpoint / "README.md"


@draccus.wrap()
def main(cfg: QuickstartConfig) -> None:
    logging.basicConfig(level=logging.INFO)
    run_quickstart(cfg)


def run_quickstart(cfg: QuickstartConfig) -> dict:
    """The quickstart (module docstring); returns the summary written to `summary.json`."""
    bin_dir = Path(sys.executable).parent
    out = Path(cfg.output_dir)
    name = cfg.task.split("-")[0].lower()
    run_dir = out / cfg.conditioning
    if run_dir.exists():
        raise FileExistsError(
            f"{run_dir} exists (an earlier run); move it away or pass another --output_dir."
        )
    run_dir.mkdir(parents=True)
    timings, t_start = {}, time.perf_counter()

    t0 = time.perf_counter()
    data, memory_path, meta = ensure_demos(cfg.task, out / "data", cfg.num_demos, cfg.demo_seed)
    timings["demos_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    train_dir = run_dir / "train"
    train_cmd = [
        str(bin_dir / "lerobot-train"),
        "--policy.type=affordtraj",
        "--policy.preset=small",
        f"--policy.conditioning={cfg.conditioning}",
        f"--dataset.repo_id=local/{name}",
        f"--dataset.root={data}",
        f"--steps={cfg.steps}",
        f"--batch_size={cfg.batch_size}",
        f"--num_workers={cfg.num_workers}",
        f"--save_freq={max(cfg.steps // 2, 1)}",
        "--log_freq=50",
        f"--output_dir={train_dir}",
        f"--policy.affordance_memory_path={memory_path}",
        f"--policy.anchor_camera={meta['camera']}",
        f"--policy.anchor_target_segmentation_ids=[{meta['source_segmentation_id']}]",
        f"--policy.anchor_mode={cfg.anchor_mode}",
        "--wandb.enable=false",
    ]
    # LeRobot 0.6.1's per-key delta queries dominate training here (fast_dataset.py): use the fast path.
    train_log = run_logged(train_cmd, run_dir / "train.log", env={**os.environ, ENV_VAR: "1"})
    losses = parse_losses(train_log, log_freq=50)
    timings["train_s"] = time.perf_counter() - t0
    ckpt = train_dir / "checkpoints" / "last" / "pretrained_model"

    t0 = time.perf_counter()
    eval_dir = run_dir / "eval"
    env_perception = cfg.anchor_mode == "perception" and cfg.conditioning != "dp3"
    eval_cmd = [
        str(bin_dir / "lerobot-eval"),
        f"--policy.path={ckpt}",
        "--env.type=maniskill",
        f"--env.task={cfg.task}",
        f"--env.perception={'true' if env_perception else 'false'}",
        f"--eval.n_episodes={cfg.eval_episodes}",
        "--eval.batch_size=1",
        f"--seed={cfg.eval_seed}",
        f"--output_dir={eval_dir}",
    ]
    eval_log = run_logged(eval_cmd, run_dir / "eval.log")
    timings["eval_s"] = time.perf_counter() - t0
    info = json.loads((eval_dir / "eval_info.json").read_text())
    successes = [bool(s) for task in info["per_task"] for s in task["metrics"]["successes"]]
    k, n = sum(successes), len(successes)
    lo, hi = wilson_interval(k, n)
    plot = plot_results(
        losses,
        successes,
        run_dir / "quickstart.png",
        f"{cfg.task} {cfg.conditioning}",
        seeds=list(range(cfg.eval_seed, cfg.eval_seed + n)),
    )
    timings["total_s"] = time.perf_counter() - t_start
    card = write_model_card(
        ckpt,
        f"local/{name}",
        {
            "task": cfg.task,
            "successes": k,
            "episodes": n,
            "wilson95": [lo, hi],
            "eval_seeds": [cfg.eval_seed, cfg.eval_seed + n - 1],
        },
    )
    overlap = set(range(cfg.eval_seed, cfg.eval_seed + n)) & set(meta["demo_seeds"] + meta["failed_seeds"])
    summary = {
        "config": asdict(cfg),
        "success_rate": k / max(n, 1),
        "successes": k,
        "episodes": n,
        "wilson95": [lo, hi],
        "eval_seeds": [cfg.eval_seed, cfg.eval_seed + n - 1],
        "eval_demo_seed_overlap": sorted(overlap),
        "final_loss": losses[-1][1] if losses else None,
        "timings_s": timings,
        "videos": info["overall"].get("video_paths", [])[:3],
        "plot": str(plot.resolve()),
        "checkpoint": str(ckpt.resolve()),
        "model_card": str(card.resolve()),
        **eval_events(eval_log),
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(
        f"\n{cfg.task} [{cfg.conditioning}]: success {k}/{n} = {100 * k / max(n, 1):.1f} % "
        f"(95 % Wilson interval {100 * lo:.1f}-{100 * hi:.1f} %), {timings['total_s'] / 60:.1f} min total "
        f"(demos {timings['demos_s']:.0f} s, train {timings['train_s']:.0f} s, "
        f"eval {timings['eval_s']:.0f} s)\n"
        f"videos: {eval_dir / 'videos'}\nplot: {plot.resolve()}\n"
        f"summary: {(run_dir / 'summary.json').resolve()}"
    )
    return summary


if __name__ == "__main__":
    main()
