"""`affordtraj-benchmark`: the paper's ManiSkill3 table, cell by cell, resumable.

    affordtraj-benchmark --tasks=PushCube-v1,StackCube-v1 --methods=dp3,full          # CPU protocol
    affordtraj-benchmark --tasks=PushCube-v1 --methods=dp3,full --num_demos=2 --steps=20 --eval_episodes=2
    affordtraj-benchmark --report                                                        # table + chart

Each cell (task, method, training seed) generates or reuses the task's demos (the paper's counts: 30,
50 for Peg and Plug; shared by all methods), builds the memory, runs the real `lerobot-train` and
`lerobot-eval`, and appends one record to `--results`. Finished cells are skipped; an interrupted one
restarts from scratch. `--report` renders `benchmark.md` and `benchmark.png` from the records.
See `lerobot_affordtraj.benchmark` for the protocol constants (seed ranges, steps, episodes).
"""

import logging
import sys
from dataclasses import dataclass
from pathlib import Path

import draccus

from ..benchmark import FINAL_EVAL_SEED, BenchmarkSettings, load_records, report, run_benchmark


@dataclass
class BenchmarkConfig:
    """Args:
    tasks: Comma-separated ManiSkill tasks (PickCube-v1, StackCube-v1, PegInsertionSide-v1, PlugCharger-v1,
        PushCube-v1, PokeCube-v1).
    methods: Comma-separated methods, `--policy.conditioning` values: dp3, center, contact, traj, spot, full.
    train_seeds: Comma-separated training seeds (`lerobot-train --seed`).
    num_demos: Demonstrations per task; default the paper's (30; 50 for Peg and Plug).
    steps: Training steps; default the CPU protocol's per task (`benchmark.CPU_STEPS`).
    eval_episodes: Evaluation episodes per cell; default 50 (30 for Peg and Plug).
    eval_seed: First evaluation seed (episode i uses eval_seed + i). The default is the final range, used for
        nothing else; choose steps on `benchmark.VALIDATION_SEED` instead.
    preset: Policy preset, "small" (CPU) or "paper".
    batch_size: Training batch size.
    num_workers: Data-loader workers (0 on a 2-core machine).
    eval_batch_size: `lerobot-eval --eval.batch_size` (parallel envs).
    anchor_mode: "perception" (RGB-D retrieval and transfer at evaluation) or "privileged".
    output_dir: Demos, cells (checkpoints, logs, eval videos) go here.
    results: The JSON-lines file of finished cells (default `<output_dir>/results.jsonl`).
    report: Render the report from `--results` instead of running cells.
    report_dir: Where `--report` writes `benchmark.md` and `benchmark.png` (default the results' folder).
    """

    tasks: str = "PushCube-v1"
    methods: str = "dp3,full"
    train_seeds: str = "0"
    num_demos: int | None = None
    steps: int | None = None
    eval_episodes: int | None = None
    eval_seed: int = FINAL_EVAL_SEED
    preset: str = "small"
    batch_size: int = 32
    num_workers: int = 0
    eval_batch_size: int = 1
    anchor_mode: str = "perception"
    output_dir: str = "outputs/benchmark"
    results: str | None = None
    report: bool = False
    report_dir: str | None = None


def _split(value: str, name: str) -> list[str]:
    items = [v.strip() for v in str(value).split(",") if v.strip()]
    if not items:
        raise ValueError(f"--{name} is empty; give a comma-separated list.")
    return items


def run(cfg: BenchmarkConfig) -> None:
    results = Path(cfg.results) if cfg.results else Path(cfg.output_dir) / "results.jsonl"
    if cfg.report:
        md, png = report(load_records(results), Path(cfg.report_dir) if cfg.report_dir else results.parent)
        print(md.read_text())
        print(f"table: {md.resolve()}\nchart: {png.resolve()}")
        return
    try:
        seeds = [int(s) for s in _split(cfg.train_seeds, "train_seeds")]
    except ValueError as err:
        raise ValueError(f"--train_seeds must be comma-separated integers, got {cfg.train_seeds!r}.") from err
    settings = BenchmarkSettings(
        num_demos=cfg.num_demos, steps=cfg.steps, eval_episodes=cfg.eval_episodes, eval_seed=cfg.eval_seed,
        preset=cfg.preset, batch_size=cfg.batch_size, num_workers=cfg.num_workers,
        eval_batch_size=cfg.eval_batch_size, anchor_mode=cfg.anchor_mode,
    )
    run_benchmark(_split(cfg.tasks, "tasks"), _split(cfg.methods, "methods"), seeds, settings,
                  Path(cfg.output_dir), results)
    print(f"results: {results.resolve()} (render with --report)")


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    # `--report` alone means `--report=true` (draccus wants a value for booleans).
    args = ["--report=true" if a == "--report" else a for a in (sys.argv[1:] if argv is None else argv)]
    cfg = draccus.parse(config_class=BenchmarkConfig, args=args)
    try:
        run(cfg)
    except (ValueError, FileExistsError) as err:
        raise SystemExit(f"affordtraj-benchmark: {err}") from None


if __name__ == "__main__":
    main()
