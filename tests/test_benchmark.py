"""`affordtraj-benchmark`: statistics, records, the report, and one real end-to-end run (ManiSkill3 PushCube,
real `lerobot-train` / `lerobot-eval`), resumed without re-running and restarting an interrupted cell."""

import json
import math

import pytest

from lerobot_affordtraj.benchmark import load_records, report
from lerobot_affordtraj.stats import mcnemar_exact, wilson_interval


def test_exact_mcnemar_and_wilson():
    # 8 discordant pairs all one way: p = 2 / 2^8
    a, b = [True] * 8 + [True, False], [False] * 8 + [True, False]
    assert mcnemar_exact(a, b) == (8, 0, pytest.approx(2 / 256))
    assert mcnemar_exact(a, a)[2] == 1.0
    only_a, only_b, p = mcnemar_exact([True, True, False], [False, True, True])
    assert (only_a, only_b, p) == (1, 1, 1.0)
    with pytest.raises(ValueError, match="equal length"):
        mcnemar_exact([True], [True, False])
    lo, hi = wilson_interval(47, 50)
    assert math.isclose(lo, 0.838, abs_tol=1e-3) and math.isclose(hi, 0.979, abs_tol=1e-3)


def _record(task, method, seed, outcomes, commit="abc123"):
    k = sum(outcomes)
    return {
        "task": task,
        "method": method,
        "train_seed": seed,
        "successes": k,
        "episodes": len(outcomes),
        "success_rate": k / len(outcomes),
        "wilson95": list(wilson_interval(k, len(outcomes))),
        "per_seed": {str(200000 + i): ok for i, ok in enumerate(outcomes)},
        "git_commit": commit,
    }


def test_report_table_and_chart(tmp_path):
    records = [
        _record("PushCube-v1", "dp3", 0, [True] * 5 + [False] * 5),
        _record("PushCube-v1", "full", 0, [True] * 10),
        _record("StackCube-v1", "dp3", 0, [False] * 10),
    ]
    md, png = report(records, tmp_path)
    text = md.read_text()
    assert (
        "| DP3 (ours) | 10/10" not in text and "| DP3 (ours) | 0/10 = 0 [0, 28] | 5/10 = 50 [24, 76]" in text
    )
    assert "| AffordTrajDP (ours) | — | 10/10 = 100 [72, 100] | 100.0 (1 tasks) |" in text
    assert "| AffordTrajDP (paper) | 92.0 ± 8.7 | 100.0 ± 0.0 | 96.0 (all 6 tasks: 70.0) |" in text
    assert "| PushCube-v1 | AffordTrajDP | 0 | 10 | 5 | 0 | 0.0625 |" in text  # paired McNemar vs DP3
    assert png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="no benchmark records"):
        report([], tmp_path)


def test_a_torn_last_line_is_skipped(tmp_path, caplog):
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps({"task": "PushCube-v1"}) + "\n" + '{"task": "Pu')
    assert load_records(path) == [{"task": "PushCube-v1"}]
    assert "not a JSON record" in caplog.text
    assert load_records(tmp_path / "missing.jsonl") == []


@pytest.mark.slow
def test_benchmark_end_to_end_resumes_and_reports(tmp_path):
    pytest.importorskip("mani_skill")
    from .helpers import run_cli

    out = tmp_path / "bench"
    # An interrupted earlier run of the `full` cell: its directory exists without a record.
    stale = out / "cells" / "pushcube" / "full" / "seed0" / "train"
    stale.mkdir(parents=True)
    (stale / "half-written").write_text("x")
    args = [
        "--tasks=PushCube-v1",
        "--methods=dp3,full",
        "--num_demos=2",
        "--steps=20",
        "--eval_episodes=2",
        f"--output_dir={out}",
    ]
    run_cli("affordtraj-benchmark", args, tmp_path)
    records = load_records(out / "results.jsonl")
    assert [(r["task"], r["method"], r["train_seed"]) for r in records] == [
        ("PushCube-v1", "dp3", 0),
        ("PushCube-v1", "full", 0),
    ]
    for r in records:
        assert r["episodes"] == 2 and r["steps"] == 20 and r["num_demos"] == 2 and r["demo_seeds"] == [0, 1]
        assert sorted(r["per_seed"]) == ["200000", "200001"] and len(r["wilson95"]) == 2
        assert r["policy_config"]["conditioning"] == r["method"] and r["git_commit"]
        assert set(r["timings_s"]) == {"demos_s", "train_s", "eval_s"}
    assert not (stale / "half-written").exists()
    # Run again: nothing re-runs.
    again = run_cli("affordtraj-benchmark", args, tmp_path)
    assert again.stdout.count("done earlier") == 2 and len(load_records(out / "results.jsonl")) == 2
    shown = run_cli("affordtraj-benchmark", ["--report", f"--output_dir={out}"], tmp_path)
    assert "| DP3 (ours) |" in shown.stdout and (out / "benchmark.png").exists()


def test_a_cell_interrupted_in_its_evaluation_keeps_its_finished_training(tmp_path):
    """`finished_training`: a cell whose training ended (log + last checkpoint with the same settings) is
    only evaluated again; a different step count, seed or an unfinished log means a fresh start."""
    import json

    from lerobot_affordtraj.benchmark import finished_training

    cell = tmp_path / "seed0"
    ckpt = cell / "train" / "checkpoints" / "last" / "pretrained_model"
    ckpt.mkdir(parents=True)
    (ckpt / "train_config.json").write_text(json.dumps({"steps": 2400, "seed": 0, "batch_size": 32}))
    bar = "Training: 100%|##########| 2400/2400 [2:23:45<00:00,  3.59s/step]"
    (cell / "train.log").write_text(f"step:2K loss:0.06\n{bar}\nINFO ot_train.py:770 End of training\n")
    assert finished_training(cell, 2400, 0, 32) == 2 * 3600 + 23 * 60 + 45
    assert finished_training(cell, 1200, 0, 32) is None
    assert finished_training(cell, 2400, 1, 32) is None
    (cell / "train.log").write_text(f"{bar.replace('2400/2400', '1200/2400')}\n")
    assert finished_training(cell, 2400, 0, 32) is None
    assert finished_training(tmp_path / "missing", 2400, 0, 32) is None
