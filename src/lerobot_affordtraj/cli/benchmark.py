"""`affordtraj-benchmark`: the paper's ManiSkill3 table, cell by cell, resumable.

    affordtraj-benchmark --tasks=PushCube-v1,StackCube-v1 --methods=dp3,full          # CPU protocol
    affordtraj-benchmark --tasks=PushCube-v1 --methods=dp3,full --num_demos=2 --steps=20 --eval_episodes=2
    affordtraj-benchmark --report                                                        # table + chart
    affordtraj-benchmark --tasks=PokeCube-v1 --steps_grid=1200,2400,4800 --eval_seed=150000 \
        --eval_episodes=20 --results=benchmarks/results/validation.jsonl                # choosing steps
    affordtraj-benchmark --compare=steps --results=benchmarks/results/validation.jsonl   # its curve

Each cell (task, method, training seed) generates or reuses the task's demos (the paper's counts: 30,
50 for Peg and Plug; shared by all methods), builds the memory, runs the real `lerobot-train` and
`lerobot-eval`, and appends one record to `--results`. Finished cells are skipped; an interrupted one
resumes its training from the latest checkpoint (every `--checkpoint_every` steps) and its evaluation from
the first unfinished chunk of `--eval_chunk` episodes. `--report` renders
`benchmark.md` and `benchmark.png` from the records.
See `lerobot_affordtraj.benchmark` for the protocol constants (seed ranges, steps, episodes).
"""

import logging
import sys
from dataclasses import dataclass, fields
from pathlib import Path

import draccus

from ..benchmark import (
    REPORT_FILTERS,
    BenchmarkSettings,
    compare_variants,
    current_cells,
    in_report,
    load_records,
    report,
    run_benchmark,
    run_steps_sweep,
    steps_curve,
)
from .help_text import documented


@documented
@dataclass
class BenchmarkConfig(BenchmarkSettings):
    """The cell settings (`benchmark.BenchmarkSettings`: num_demos, steps, eval_episodes, eval_seed, preset,
    batch_size, num_workers, eval_batch_size, anchor_mode, checkpoint_every, eval_chunk, prediction_type,
    trajectory_training_source, pose_optimizer_lr, pointcloud_frame) and which cells, where, and the report.

    Args:
        tasks: Comma-separated ManiSkill tasks (PickCube-v1, StackCube-v1, PegInsertionSide-v1,
            PlugCharger-v1, PushCube-v1, PokeCube-v1).
        methods: Comma-separated methods, `--policy.conditioning` values: dp3, center, contact, traj, spot,
            afforddp, full.
        train_seeds: Comma-separated training seeds (`lerobot-train --seed`).
        output_dir: Demos, cells (checkpoints, logs, eval videos) go here.
        results: The JSON-lines file of finished cells (default `<output_dir>/results.jsonl`).
        report: Render the report from `--results` instead of running cells.
        report_dir: Where `--report` writes `benchmark.md` and `benchmark.png` (default the results' folder).
        compare: A key field (e.g. trajectory_training_source): write `compare_<field>.md`, each cell's
            variants side by side with the paired McNemar test against the default, instead of running cells.
            `steps`: a steps sweep's `compare_steps.md` and `compare_steps.png` (validation success and
            training loss against steps, and the step count chosen per task).
        steps_grid: Comma-separated training step counts: run every cell once per count (instead of
            `--steps`), evaluated on validation seeds (`--eval_seed=150000`; the final range is refused):
            the sweep that chooses the protocol's steps per task. Give it its own `--results` file.
    """

    tasks: str = "PushCube-v1"
    methods: str = "dp3,full"
    train_seeds: str = "0"
    output_dir: str = "outputs/benchmark"
    results: str | None = None
    report: bool = False
    report_dir: str | None = None
    compare: str | None = None
    steps_grid: str | None = None


def _split(value: str, name: str) -> list[str]:
    items = [v.strip() for v in str(value).split(",") if v.strip()]
    if not items:
        raise ValueError(f"--{name} is empty; give a comma-separated list.")
    return items


def run(cfg: BenchmarkConfig) -> None:
    results = Path(cfg.results) if cfg.results else Path(cfg.output_dir) / "results.jsonl"
    out_dir = Path(cfg.report_dir) if cfg.report_dir else results.parent
    if cfg.compare == "steps":
        md, png = steps_curve(load_records(results), out_dir)
        print(md.read_text())
        print(f"table: {md.resolve()}\nchart: {png.resolve()}")
        return
    if cfg.compare:
        path = compare_variants(load_records(results), cfg.compare, out_dir)
        print(path.read_text())
        print(f"table: {path.resolve()}")
        return
    if cfg.report:
        records = load_records(results)
        shown = [r for r in records if in_report(r, {k: getattr(cfg, k) for k in REPORT_FILTERS})]
        if len(shown) < len(records):
            this = " ".join(f"--{k}={getattr(cfg, k)}" for k in REPORT_FILTERS if getattr(cfg, k) is not None)
            print(
                f"{len(records) - len(shown)} records of another protocol or variant left out "
                f"(this table: {this})"
            )
        current = current_cells(shown)
        if len(current) < len(shown):
            print(
                f"{len(shown) - len(current)} records left out: their cells were re-run at today's "
                "pose options"
            )
        md, png = report(current, out_dir)
        print(md.read_text())
        print(f"table: {md.resolve()}\nchart: {png.resolve()}")
        return
    try:
        seeds = [int(s) for s in _split(cfg.train_seeds, "train_seeds")]
    except ValueError as err:
        raise ValueError(f"--train_seeds must be comma-separated integers, got {cfg.train_seeds!r}.") from err
    settings = BenchmarkSettings(**{f.name: getattr(cfg, f.name) for f in fields(BenchmarkSettings)})
    cells = (_split(cfg.tasks, "tasks"), _split(cfg.methods, "methods"), seeds)
    if cfg.steps_grid is not None:
        if cfg.steps is not None:
            raise ValueError("give --steps (one count) or --steps_grid (a sweep), not both.")
        try:
            grid = [int(s) for s in _split(cfg.steps_grid, "steps_grid")]
        except ValueError as err:
            raise ValueError(
                f"--steps_grid must be comma-separated integers, got {cfg.steps_grid!r}."
            ) from err
        run_steps_sweep(*cells, grid, settings, Path(cfg.output_dir), results)
        print(f"results: {results.resolve()} (render with --compare=steps)")
        return
    run_benchmark(*cells, settings, Path(cfg.output_dir), results)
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
