"""`affordtraj-benchmark`: statistics, records, the report, and one real end-to-end run (ManiSkill3 PushCube,
real `lerobot-train` / `lerobot-eval`), resumed without re-running and restarting an interrupted cell."""

import json
import math
import shutil
from dataclasses import replace

import pytest

from lerobot_affordtraj.benchmark import POSE_OPTIONS, load_records, pose_options, report
from lerobot_affordtraj.configuration_affordtraj import CONDITIONING_MODES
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
    """A record as today's code writes it (its pose model, if any, under today's pose options)."""
    k = sum(outcomes)
    options = {POSE_OPTIONS: pose_options()} if CONDITIONING_MODES[method].has_pose_model else {}
    return {
        **options,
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
    assert "| AffordTrajDP (ours) | — | 10/10 = 100 [72, 100] | 100.0 (1 task) |" in text
    assert "| AffordTrajDP (paper) | 92.0 ± 8.7 | 100.0 ± 0.0 | 96.0 (all 6 tasks: 70.0) |" in text
    assert "| PushCube-v1 | AffordTrajDP | 0 | 10 | 5 | 0 | 0.0625 |" in text  # paired McNemar vs DP3
    assert png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="no benchmark records"):
        report([], tmp_path)
    # one table is one protocol: records without the field are epsilon ones
    sample = {**_record("PushCube-v1", "dp3", 0, [True] * 10), "prediction_type": "sample"}
    with pytest.raises(ValueError, match=r"mix prediction types \['epsilon', 'sample'\]"):
        report([*records, sample], tmp_path)
    assert "prediction type: sample" in report([sample], tmp_path)[0].read_text()


def test_a_torn_last_line_is_skipped(tmp_path, caplog):
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps({"task": "PushCube-v1"}) + "\n" + '{"task": "Pu')
    assert load_records(path) == [{"task": "PushCube-v1"}]
    assert "not a JSON record" in caplog.text
    assert load_records(tmp_path / "missing.jsonl") == []


def _kill_when_checkpointed(proc, cell, timeout_s):
    """Kill `proc` (the benchmark and its `lerobot-train`) once the cell's first checkpoint is saved."""
    import os
    import signal
    import time

    last = cell / "train" / "checkpoints" / "last" / "training_state" / "training_step.json"
    deadline = time.monotonic() + timeout_s
    while not last.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail(f"the benchmark ended or hung before {last} was saved:\n{proc.stdout.read()[-4000:]}")
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


@pytest.mark.slow
def test_benchmark_end_to_end_resumes_and_reports(tmp_path):
    """Two cells; the `full` one is killed after its first checkpoint and resumes from it; one of its
    evaluation chunks is lost and only that one runs again; a third run re-runs nothing."""
    pytest.importorskip("mani_skill")
    import subprocess

    from .helpers import BIN, CLI_TIMEOUT_S, offline_env, run_cli

    out = tmp_path / "bench"
    full = out / "cells" / "pushcube" / "full-steps20" / "seed0"  # not the protocol's 2400 steps
    # An interrupted earlier run of the `full` cell without a checkpoint: its directory is removed.
    stale = full / "train"
    stale.mkdir(parents=True)
    (stale / "half-written").write_text("x")
    args = [
        "--tasks=PushCube-v1",
        "--methods=dp3,full",
        "--num_demos=2",
        "--steps=20",
        "--checkpoint_every=5",
        "--eval_episodes=2",
        "--eval_chunk=1",
        f"--output_dir={out}",
    ]
    proc = subprocess.Popen(  # the first run, killed once the `full` cell has saved a checkpoint
        [str(BIN / "affordtraj-benchmark"), *args],
        env=offline_env(tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    _kill_when_checkpointed(proc, full, CLI_TIMEOUT_S)
    assert not (stale / "half-written").exists()
    assert [r["method"] for r in load_records(out / "results.jsonl")] == ["dp3"]

    run_cli("affordtraj-benchmark", args, tmp_path)  # dp3: done earlier; full: resumes
    records = load_records(out / "results.jsonl")
    assert [(r["task"], r["method"], r["train_seed"]) for r in records] == [
        ("PushCube-v1", "dp3", 0),
        ("PushCube-v1", "full", 0),
    ]
    for r in records:
        assert r["episodes"] == 2 and r["steps"] == 20 and r["num_demos"] == 2 and r["demo_seeds"] == [0, 1]
        assert sorted(r["per_seed"]) == ["200000", "200001"] and len(r["wilson95"]) == 2
        assert r["policy_config"]["conditioning"] == r["method"] and r["git_commit"]
        assert set(r["timings_s"]) == {"demos_s", "train_s", "eval_s"} and r["timings_s"]["train_s"] > 0
    assert records[0]["training_resumed_from"] == 0 and 0 < records[1]["training_resumed_from"] < 20
    assert sorted(p.name for p in (full / "train" / "checkpoints").iterdir()) == ["000020", "last"]
    assert sorted(p.name for p in (full / "eval").iterdir() if p.is_dir()) == [
        "seeds_200000-200000",
        "seeds_200001-200001",
    ]

    # The `full` cell's record and its second evaluation chunk are lost: only that chunk runs again.
    results = out / "results.jsonl"
    results.write_text(results.read_text().splitlines(keepends=True)[0])
    first_success = records[1]["per_seed"]["200000"]
    shutil.rmtree(full / "eval" / "seeds_200001-200001")
    run_cli("affordtraj-benchmark", args, tmp_path)
    again = load_records(results)[1]
    assert again["training_resumed_from"] == 20 and again["eval_chunks_reused"] == 1
    assert again["per_seed"]["200000"] == first_success

    rerun = run_cli("affordtraj-benchmark", args, tmp_path)  # nothing re-runs
    assert rerun.stdout.count("done earlier") == 2 and len(load_records(results)) == 2
    shown = run_cli("affordtraj-benchmark", ["--report", f"--output_dir={out}"], tmp_path)
    assert "| DP3 (ours) |" in shown.stdout and (out / "benchmark.png").exists()


def _checkpoint(cell, step, steps=2400, seed=0, batch_size=32):
    ckpts = cell / "train" / "checkpoints"
    (ckpts / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    (ckpts / f"{step:06d}" / "training_state").mkdir()
    cfg = {"steps": steps, "seed": seed, "batch_size": batch_size}
    (ckpts / f"{step:06d}" / "pretrained_model" / "train_config.json").write_text(json.dumps(cfg))
    (ckpts / f"{step:06d}" / "training_state" / "training_step.json").write_text(json.dumps({"step": step}))
    (ckpts / "last").unlink(missing_ok=True)
    (ckpts / "last").symlink_to(f"{step:06d}")
    return ckpts / f"{step:06d}" / "training_state" / "training_step.json"


def test_an_interrupted_cell_resumes_from_its_latest_checkpoint(tmp_path):
    """`saved_training_step` reads `checkpoints/last` (other settings: start afresh); `training_seconds` sums
    each run up to the checkpoint the next resumed from; `parse_losses` continues a resumed log at its step;
    `prune_checkpoints` keeps the final one."""
    import os

    from lerobot_affordtraj.benchmark import (
        RESUME_MARK,
        TRAIN_RUNS_FILE,
        parse_losses,
        prune_checkpoints,
        saved_training_step,
        training_seconds,
    )
    from lerobot_affordtraj.configuration_affordtraj import LEGACY_FIELD_VALUES, AffordTrajConfig

    cell = tmp_path / "seed0"
    assert saved_training_step(cell, 2400, 0, 32) == 0
    _checkpoint(cell, 400)
    assert saved_training_step(cell, 2400, 0, 32) == 400
    assert saved_training_step(cell, 1200, 0, 32) == 0  # other steps, seed or batch: not this cell's
    assert saved_training_step(cell, 2400, 1, 32) == 0 and saved_training_step(cell, 2400, 0, 64) == 0
    assert saved_training_step(cell, 2400, 0, 32, "sample") == 0  # an epsilon training is not a sample one
    state = json.loads((cell / "train/checkpoints/last/pretrained_model/train_config.json").read_text())
    for policy, resumes in (
        ({"conditioning": "full"}, False),  # a pose model trained before today's pose-model defaults
        ({"conditioning": "dp3"}, True),  # no pose model: those options do not matter
        ({"conditioning": "full", **{f: getattr(AffordTrajConfig(), f) for f in LEGACY_FIELD_VALUES}}, True),
    ):
        (cell / "train/checkpoints/last/pretrained_model/train_config.json").write_text(
            json.dumps({**state, "policy": policy})
        )
        assert saved_training_step(cell, 2400, 0, 32) == (400 if resumes else 0), policy
    _checkpoint(cell, 800)
    at_2400 = _checkpoint(cell, 2400)
    assert saved_training_step(cell, 2400, 0, 32) == 2400
    # Two runs: the first from t=1000 saved step 800 at t=1500 (and died later), the second from t=2000
    # ended at t=2600 with the final checkpoint.
    runs = [{"from_step": 0, "start": 1000.0, "end": 1500.0}, {"from_step": 800, "start": 2000.0}]
    (cell / TRAIN_RUNS_FILE).write_text(json.dumps(runs))
    os.utime(at_2400, (2600, 2600))
    assert training_seconds(cell, 2400) == 500 + 600
    prune_checkpoints(cell, 2400)
    kept = sorted(p.name for p in (cell / "train" / "checkpoints").iterdir())
    assert kept == ["002400", "last"] and saved_training_step(cell, 2400, 0, 32) == 2400

    def line(loss):
        return f"INFO ot_train.py:641 step:1K smpl:1K loss:{loss} grdn:1.0\n"

    log = line(1.0) + line(0.9) + line(0.8) + f"{RESUME_MARK}100\n" + line(0.7) + line(0.6)
    assert parse_losses(log, log_freq=50) == [(50, 1.0), (100, 0.9), (150, 0.7), (200, 0.6)]


def test_a_cell_trained_before_runs_were_recorded_times_its_bar(tmp_path):
    """A training from before `TRAIN_RUNS_FILE`: its time is the training bar's final elapsed time."""
    from lerobot_affordtraj.benchmark import saved_training_step, training_seconds

    cell = tmp_path / "seed0"
    _checkpoint(cell, 2400)
    bar = "Training: 100%|##########| 2400/2400 [2:23:45<00:00,  3.59s/step]"
    (cell / "train.log").write_text(f"step:2K loss:0.06\n{bar}\nINFO ot_train.py:770 End of training\n")
    assert saved_training_step(cell, 2400, 0, 32) == 2400
    assert training_seconds(cell, 2400) == 2 * 3600 + 23 * 60 + 45
    (cell / "train.log").write_text(f"{bar.replace('2400/2400', '1200/2400')}\n")
    assert training_seconds(cell, 2400) is None


def test_a_record_from_before_prediction_type_is_an_epsilon_cell(tmp_path, capsys):
    """Records written before `prediction_type` joined the cell key count as epsilon cells: done for
    epsilon settings, not for `sample` (the default); an unknown value is refused before anything runs."""
    from lerobot_affordtraj.benchmark import BenchmarkSettings, cell_key, run_benchmark

    settings = BenchmarkSettings(steps=20, eval_episodes=2, prediction_type="epsilon")
    old = {k: v for k, v in cell_key("PushCube-v1", "dp3", 0, settings).items() if k != "prediction_type"}
    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps(old) + "\n")
    assert run_benchmark(["PushCube-v1"], ["dp3"], [0], settings, tmp_path, results) == []
    assert "done earlier" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--prediction_type='noise'"):
        run_benchmark(
            ["PushCube-v1"], ["dp3"], [0], replace(settings, prediction_type="noise"), tmp_path, results
        )
    sample = cell_key("PushCube-v1", "dp3", 0, replace(settings, prediction_type="sample"))
    assert sample != {**old, "prediction_type": "epsilon"}


def test_a_demo_set_of_another_size_is_refused_not_cut_or_used_whole(tmp_path):
    """A demos directory generated for another `--num_demos` is an error naming both counts: more demos would
    otherwise train on all of them, fewer cannot be extended without mixing generations."""
    from lerobot_affordtraj.benchmark import ensure_demos

    meta = tmp_path / "demos" / "pushcube" / "meta"
    meta.mkdir(parents=True)
    (meta / "affordtraj_demos.json").write_text(json.dumps({"demo_seeds": [0, 1, 2]}))
    for wanted in (2, 4):
        with pytest.raises(
            ValueError, match=f"holds 3 demos, this run needs {wanted}: use another --output_dir"
        ):
            ensure_demos("PushCube-v1", tmp_path / "demos", wanted)


def test_two_cells_of_one_task_started_together_generate_its_demos_once(tmp_path):
    """Two benchmark runs side by side on a fresh output dir (two lanes of `benchmarks/cpu_protocol.sh`): the
    second waits for the first's demos instead of removing its half-written directory as an interrupted
    generation (or writing into it), and both get the same, whole demo set (real ManiSkill3 PushCube)."""
    import subprocess
    import sys

    pytest.importorskip("mani_skill")
    code = (
        "import sys; from pathlib import Path; from lerobot_affordtraj.benchmark import ensure_demos; "
        "print(ensure_demos('PushCube-v1', Path(sys.argv[1]), 1)[2]['demo_seeds'])"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(tmp_path / "demos")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in outs]
    assert [out.strip().splitlines()[-1] for out, _ in outs] == ["[0]", "[0]"]
    errs = [err for _, err in outs]
    assert not any("interrupted demo generation" in e for e in errs), errs
    assert sum("waiting for another process: PushCube-v1 demos" in e for e in errs) == 1, errs


def test_trajectory_source_variants_are_cells_of_their_own_compared_paired(tmp_path):
    """`--trajectory_training_source` is a key field with its own cell folder, refused for methods without a
    pose model; `--compare` sets a cell's variants side by side, McNemar-paired against ground truth."""
    from lerobot_affordtraj.benchmark import (
        BenchmarkSettings,
        cell_dir_name,
        cell_key,
        compare_variants,
        run_benchmark,
        train_command,
    )

    noised = BenchmarkSettings(trajectory_training_source="noised")
    assert (
        cell_dir_name("PushCube-v1", "full", BenchmarkSettings()) == "full"
        and cell_dir_name("PushCube-v1", "full", noised) == "full-noised"
    )
    assert cell_key("PushCube-v1", "full", 0, noised)["trajectory_training_source"] == "noised"
    meta = {"camera": "base_camera", "source_segmentation_id": 1}
    cmd = train_command("PushCube-v1", "full", 0, 20, noised, tmp_path, tmp_path / "m", meta, tmp_path / "t")
    assert "--policy.trajectory_training_source=noised" in cmd
    with pytest.raises(ValueError, match=r"applies to the methods with a pose model .* not \['dp3'\]"):
        run_benchmark(["PushCube-v1"], ["dp3", "full"], [0], noised, tmp_path, tmp_path / "r.jsonl")

    gt = _record("PushCube-v1", "full", 0, [True] * 6 + [False] * 4)
    variants = [
        gt,  # written before the field existed: ground truth
        {**_record("PushCube-v1", "full", 0, [True] * 10), "trajectory_training_source": "noised"},
        {**_record("PushCube-v1", "full", 0, [False] * 10), "trajectory_training_source": "predicted"},
        _record("PushCube-v1", "dp3", 0, [True] * 10),  # one variant only: not in the table
    ]
    text = compare_variants(variants, "trajectory_training_source", tmp_path).read_text()
    assert "| PushCube-v1 | AffordTrajDP | 0 | ground_truth | 6/10 | [31.3, 83.2] % | — | — | — | — |" in text
    assert (
        "| PushCube-v1 | AffordTrajDP | 0 | noised | 10/10 | [72.2, 100.0] % | 10 | 4 | 0 | 0.125 |" in text
    )
    assert "| predicted | 0/10 |" in text and "DP3" not in text
    with pytest.raises(ValueError, match="nothing to compare"):
        compare_variants([gt], "trajectory_training_source", tmp_path)


def test_the_pose_models_rate_is_a_key_field_of_the_pose_methods(tmp_path, capsys, monkeypatch):
    """`--pose_optimizer_lr` keys the cells of the methods with a pose model (not dp3's), passes to
    `lerobot-train`, gets its own folder when not the default; a record from before the option reads the rate
    from its policy config (None: the shared rate), so a re-run at today's rate is a new cell and `--report`
    shows one rate's pose-model cells beside every dp3 cell."""
    from lerobot_affordtraj.benchmark import (
        CPU_POSE_LR,
        DEFAULT_POSE_LR,
        POSE_LR,
        REPORT_FILTERS,
        BenchmarkSettings,
        cell_dir_name,
        cell_key,
        compare_variants,
        in_report,
        record_value,
        run_benchmark,
        train_command,
    )

    # a protocol rate of its own for one task (none today: the mechanism is what is tested)
    monkeypatch.setitem(CPU_POSE_LR, "StackCube-v1", 1e-4)
    slow = BenchmarkSettings(pose_optimizer_lr=1e-4)
    assert cell_key("PushCube-v1", "full", 0, slow)[POSE_LR] == 1e-4
    assert cell_key("PushCube-v1", "dp3", 0, slow)[POSE_LR] is None
    assert cell_dir_name("PushCube-v1", "full", slow) == "full-poselr0.0001"
    assert cell_dir_name("PushCube-v1", "dp3", slow) == "dp3"
    assert cell_dir_name("PushCube-v1", "full", BenchmarkSettings()) == "full"
    # the protocol's own rate for StackCube (CPU_POSE_LR), unless one is given for every task
    protocol = BenchmarkSettings()
    assert (
        cell_key("StackCube-v1", "full", 0, protocol)[POSE_LR]
        == CPU_POSE_LR["StackCube-v1"]
        != DEFAULT_POSE_LR
    )
    assert cell_key("PushCube-v1", "full", 0, protocol)[POSE_LR] == DEFAULT_POSE_LR
    assert cell_dir_name("StackCube-v1", "full", protocol) == "full-poselr0.0001"
    fast = BenchmarkSettings(pose_optimizer_lr=DEFAULT_POSE_LR)
    assert cell_key("StackCube-v1", "full", 0, fast)[POSE_LR] == DEFAULT_POSE_LR
    stack = {**_record("StackCube-v1", "full", 0, [True] * 10), "prediction_type": "sample"}
    stack = {**stack, POSE_LR: CPU_POSE_LR["StackCube-v1"]}
    stack_fast = {**stack, POSE_LR: DEFAULT_POSE_LR, "per_seed": {str(200000 + i): i < 5 for i in range(10)}}
    per_task = {k: getattr(protocol, k) for k in REPORT_FILTERS}
    assert [in_report(r, per_task) for r in (stack, stack_fast)] == [True, False]
    assert [in_report(r, {**per_task, POSE_LR: DEFAULT_POSE_LR}) for r in (stack, stack_fast)] == [
        False,
        True,
    ]
    # --compare pairs every rate against the task's protocol rate (StackCube: 1e-4), older records last
    stack_fast = {**stack_fast, "successes": 5, "wilson95": [0.237, 0.763]}
    text = compare_variants([stack, stack_fast, {**stack, POSE_LR: None}], POSE_LR, tmp_path).read_text()
    rows = [line for line in text.splitlines() if line.startswith("| StackCube-v1")]
    assert [row.split(" | ")[3] for row in rows] == ["0.0001", "0.001", "None"], rows
    assert "| 10 | 0 | 5 | 0.0625 |" in rows[1] and "only the protocol rate succeeds" in text
    meta = {"camera": "base_camera", "source_segmentation_id": 1}
    cmd = train_command("PushCube-v1", "full", 0, 20, slow, tmp_path, tmp_path / "m", meta, tmp_path / "t")
    assert "--policy.pose_optimizer_lr=0.0001" in cmd

    before = _record("PushCube-v1", "full", 0, [True] * 10)  # no key field, no rate in its policy config
    stamped = {**_record("PushCube-v1", "full", 0, [True] * 10), "policy_config": {POSE_LR: DEFAULT_POSE_LR}}
    dp3 = _record("PushCube-v1", "dp3", 0, [True] * 10)
    assert record_value(before, POSE_LR) is None and record_value(stamped, POSE_LR) == DEFAULT_POSE_LR
    today = {**{k: getattr(BenchmarkSettings(), k) for k in REPORT_FILTERS}, "prediction_type": "epsilon"}
    assert [in_report(r, today) for r in (before, stamped, dp3)] == [False, True, True]

    settings = BenchmarkSettings(steps=20, eval_episodes=2, prediction_type="epsilon")
    key = cell_key("PushCube-v1", "full", 0, settings)
    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps({**key, POSE_LR: DEFAULT_POSE_LR}) + "\n")
    assert run_benchmark(["PushCube-v1"], ["full"], [0], settings, tmp_path, results) == []
    assert "done earlier" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--pose_optimizer_lr must be > 0"):
        run_benchmark(
            ["PushCube-v1"], ["full"], [0], replace(settings, pose_optimizer_lr=0.0), tmp_path, results
        )


def test_a_cell_run_under_earlier_pose_options_is_run_again_and_replaced_in_the_report(
    tmp_path, capsys, monkeypatch
):
    """A pose-model cell whose checkpoint trained under other pose options than today's defaults (read from
    the record's policy config; a field it predates: the value it trained with) is another experiment: the
    cell runs again, and `report` shows the re-run, marking a cell it holds only the earlier run of."""
    from lerobot_affordtraj import benchmark
    from lerobot_affordtraj.benchmark import (
        BenchmarkSettings,
        cell_key,
        compare_variants,
        current_cells,
        is_current,
        record_value,
        run_benchmark,
    )

    settings = BenchmarkSettings()
    key = cell_key("PegInsertionSide-v1", "full", 0, settings)
    assert key[POSE_OPTIONS] == pose_options() and "pose_exact_history_scale=True" in pose_options()
    assert cell_key("PegInsertionSide-v1", "dp3", 0, settings)[POSE_OPTIONS] is None
    older = {  # written before the key field, by a checkpoint that predates pose_exact_history_scale
        **{k: v for k, v in key.items() if k != POSE_OPTIONS},
        **_record("PegInsertionSide-v1", "full", 0, [False] * 10, commit="0ld0ptions"),
        "policy_config": {"pose_rotation_reference": "hold", "pose_optimizer_lr": 1e-3},
    }
    del older[POSE_OPTIONS]
    options = record_value(older, POSE_OPTIONS)
    assert "pose_exact_history_scale=False" in options and "pose_rotation_reference=hold" in options
    assert not is_current(older) and is_current(_record("PegInsertionSide-v1", "dp3", 0, [True]))

    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps(older) + "\n")
    rerun = {**key, **_record("PegInsertionSide-v1", "full", 0, [True] * 5 + [False] * 5, commit="t0day")}
    rerun["timings_s"] = {"train_s": 1.0, "eval_s": 1.0}
    ran = []
    monkeypatch.setattr(benchmark, "run_cell", lambda *args: ran.append(args) or rerun)
    assert run_benchmark(["PegInsertionSide-v1"], ["full"], [0], settings, tmp_path, results) == [rerun]
    assert len(ran) == 1 and "running" in capsys.readouterr().out
    assert run_benchmark(["PegInsertionSide-v1"], ["full"], [0], settings, tmp_path, results) == []
    assert "done earlier" in capsys.readouterr().out and len(ran) == 1

    dp3 = {
        **cell_key("PegInsertionSide-v1", "dp3", 0, settings),
        **_record("PegInsertionSide-v1", "dp3", 0, [False] * 10),
    }
    records = [dp3, *load_records(results)]
    assert current_cells(records) == [dp3, rerun]
    assert current_cells([dp3, rerun, older]) == [dp3, rerun]  # a later-written older run does not win
    text = report(records, tmp_path / "new")[0].read_text()
    assert "| AffordTrajDP (ours) | 5/10 = 50 [24, 76] |" in text and "†" not in text
    text = report([dp3, older], tmp_path / "old")[0].read_text()
    assert "| AffordTrajDP (ours) | 0/10 = 0 [0, 28] † |" in text
    assert "PegInsertionSide-v1 full (0ld0pti)" in text
    compared = compare_variants(records, POSE_OPTIONS, tmp_path).read_text()
    assert "only today's pose options succeeds" in compared and "| 10 | 0 | 5 | 0.0625 |" in compared


def test_a_steps_sweep_runs_on_validation_seeds_and_chooses_the_steps_per_task(tmp_path, monkeypatch):
    """`--steps_grid` runs each cell once per step count (its own folder), refuses the final seed range;
    `--compare=steps` tables and plots validation success against steps (methods in `METHOD_NAMES` order)
    and picks the step count with the most successes over the methods (ties: the protocol's, else fewer);
    `--report` refuses a sweep, and of a cell run at several counts on the final seeds shows the
    protocol's (`CPU_STEPS`), naming the others."""
    from lerobot_affordtraj import benchmark as bench
    from lerobot_affordtraj.benchmark import (
        VALIDATION_SEED,
        BenchmarkSettings,
        cell_dir_name,
        chosen_steps,
        eval_dir_name,
        steps_curve,
    )
    from lerobot_affordtraj.cli.benchmark import main

    monkeypatch.setitem(bench.CPU_STEPS, "PokeCube-v1", 2400)  # the test's protocol count, whatever today's

    def swept(method, steps, k, n=10, seed0=VALIDATION_SEED):
        r = _record("PokeCube-v1", method, 0, [True] * k + [False] * (n - k))
        r["per_seed"] = {str(seed0 + i): ok for i, ok in enumerate(r["per_seed"].values())}
        return {**r, "steps": steps, "eval_seed": seed0, "loss_curve": [[50, 1.0], [steps, 0.1]]}

    records = [swept("dp3", 1200, 2), swept("full", 1200, 3), swept("dp3", 2400, 5), swept("full", 2400, 4)]
    records += [swept("dp3", 4800, 6), swept("full", 4800, 3)]  # 9 successes, as at 2400: the protocol's
    assert chosen_steps(records) == {"PokeCube-v1": 2400}
    with monkeypatch.context() as moved:  # tied counts without the protocol's: the fewer steps
        moved.setitem(bench.CPU_STEPS, "PokeCube-v1", 1200)
        assert chosen_steps(records) == {"PokeCube-v1": 2400}
    zeros = [swept(m, n, 0) for m in ("dp3", "full") for n in (1200, 2400, 4800)]
    assert chosen_steps(zeros) == {"PokeCube-v1": 2400}  # nothing solved at any count: no evidence to move
    md, png = steps_curve(records[::-1], tmp_path)
    text = md.read_text()
    assert "| PokeCube-v1 | DP3 | 0 | 2400 (chosen) | 5/10 |" in text and "PokeCube-v1 2400" in text
    assert text.index("| DP3 |") < text.index("| AffordTrajDP |")  # METHOD_NAMES order, whatever came first
    assert png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="several step counts.*--compare=steps"):
        report(records, tmp_path)
    # once the sweep moves a task's protocol count, the table shows the cells at it and names the others
    final = [
        swept(m, n, k, seed0=200000) for m, n, k in [("dp3", 2400, 4), ("full", 2400, 5), ("full", 4800, 8)]
    ]
    with monkeypatch.context() as moved:
        moved.setitem(bench.CPU_STEPS, "PokeCube-v1", 4800)
        text = report(final, tmp_path / "moved")[0].read_text()
    assert "8/10 = 80" in text and "5/10" not in text and "4/10 = 40" in text
    assert (
        "Left out, run at an earlier protocol's training steps" in text and "PokeCube-v1 full at 2400" in text
    )
    with pytest.raises(ValueError, match="several step counts"):
        report([final[2], swept("full", 1200, 2, seed0=200000)], tmp_path)  # neither at the protocol's
    on_final = [swept("dp3", 1200, 2, seed0=200000), swept("dp3", 2400, 5, seed0=200000)]
    with pytest.raises(ValueError, match="final seed range"):
        steps_curve(on_final, tmp_path)
    with pytest.raises(ValueError, match="more than one step count"):
        steps_curve(records[:1], tmp_path)

    # each step count is a cell of its own folder; the protocol's count shares the protocol cell's training
    assert cell_dir_name("PokeCube-v1", "full", BenchmarkSettings(steps=1200)) == "full-steps1200"
    assert cell_dir_name("PokeCube-v1", "full", BenchmarkSettings(steps=2400)) == "full"
    assert eval_dir_name(BenchmarkSettings()) == "eval"
    assert eval_dir_name(BenchmarkSettings(eval_seed=VALIDATION_SEED)) == f"eval-{VALIDATION_SEED}"

    ran = []
    monkeypatch.setattr(
        bench,
        "run_cell",
        lambda t, m, s, settings, out: (
            ran.append(settings.steps)
            or {
                **swept(m, settings.steps, 1),
                **bench.cell_key(t, m, s, settings),
                "timings_s": {"train_s": 1, "eval_s": 1},
            }
        ),
    )
    results = tmp_path / "validation.jsonl"
    common = ["--tasks=PokeCube-v1", "--methods=dp3", f"--results={results}", f"--output_dir={tmp_path}"]
    with pytest.raises(SystemExit, match="final range.*--eval_seed=150000"):
        main([*common, "--steps_grid=1200,2400"])
    with pytest.raises(SystemExit, match="not both"):
        main([*common, "--steps_grid=1200,2400", "--steps=20", f"--eval_seed={VALIDATION_SEED}"])
    with pytest.raises(SystemExit, match="two or more positive"):
        main([*common, "--steps_grid=1200", f"--eval_seed={VALIDATION_SEED}"])
    main([*common, "--steps_grid=2400,1200", f"--eval_seed={VALIDATION_SEED}", "--eval_episodes=10"])
    assert ran == [1200, 2400] and [r["steps"] for r in load_records(results)] == [1200, 2400]
    main([*common, "--steps_grid=2400,1200", f"--eval_seed={VALIDATION_SEED}", "--eval_episodes=10"])
    assert ran == [1200, 2400]  # resumable: nothing re-runs


def test_the_gripper_frame_is_a_key_field_with_its_own_cells_and_flags(tmp_path, capsys):
    """`--pointcloud_frame=gripper`: its own cell folder and key; records written before the field are
    world-frame cells (still done); training gets the frame and the state's `tcp_x` index."""
    from lerobot_affordtraj.benchmark import (
        BenchmarkSettings,
        cell_dir_name,
        cell_key,
        record_value,
        run_benchmark,
        train_command,
    )

    world = BenchmarkSettings(steps=20, eval_episodes=2)
    gripper = replace(world, pointcloud_frame="gripper")
    old = {k: v for k, v in cell_key("PushCube-v1", "dp3", 0, world).items() if k != "pointcloud_frame"}
    assert record_value(old, "pointcloud_frame") == "world"
    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps(old) + "\n")
    assert run_benchmark(["PushCube-v1"], ["dp3"], [0], world, tmp_path, results) == []
    assert "done earlier" in capsys.readouterr().out
    assert cell_key("PickCube-v1", "dp3", 0, gripper)["pointcloud_frame"] == "gripper"
    assert cell_dir_name("PickCube-v1", "dp3", gripper).startswith("dp3-gripper")
    assert cell_dir_name("PickCube-v1", "dp3", replace(world, steps=None)) == "dp3"
    cmd = train_command(
        "PickCube-v1",
        "dp3",
        0,
        20,
        gripper,
        tmp_path,
        tmp_path / "m",
        {"camera": "c", "source_segmentation_id": 1},
        tmp_path / "t",
    )
    assert "--policy.pointcloud_frame=gripper" in cmd and "--policy.gripper_state_index=9" in cmd
    assert "--policy.gripper_state_index=9" not in train_command(
        "PickCube-v1",
        "dp3",
        0,
        20,
        world,
        tmp_path,
        tmp_path / "m",
        {"camera": "c", "source_segmentation_id": 1},
        tmp_path / "t",
    )
    with pytest.raises(ValueError, match="--pointcloud_frame='camera'"):
        run_benchmark(
            ["PushCube-v1"], ["dp3"], [0], replace(world, pointcloud_frame="camera"), tmp_path, results
        )


def test_the_committed_records_render_the_committed_report(tmp_path):
    """A new policy or benchmark field must not turn the committed cells into other experiments: `--report`
    and `--compare=steps` on the committed records give the committed files, byte for byte."""
    from pathlib import Path

    from .helpers import run_cli

    results = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    run_cli(
        "affordtraj-benchmark",
        ["--report", f"--results={results / 'cpu_protocol.jsonl'}", f"--report_dir={tmp_path}"],
        tmp_path,
    )
    assert (tmp_path / "benchmark.md").read_text() == (results / "benchmark.md").read_text()
    run_cli(
        "affordtraj-benchmark",
        ["--compare=steps", f"--results={results / 'validation.jsonl'}", f"--report_dir={tmp_path}"],
        tmp_path,
    )
    assert (tmp_path / "compare_steps.md").read_text() == (results / "compare_steps.md").read_text()
