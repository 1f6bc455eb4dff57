"""The open-loop generalisation check (`action_check`, `benchmarks/open_loop_actions.py`) on tiny datasets."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_affordtraj.action_check import DEMOS_META, check_held_out, markdown, run_check
from lerobot_affordtraj.synthetic import make_synthetic_dataset

from .helpers import REPO_ID, make_tiny_policy

ROOT = Path(__file__).resolve().parents[1]


def write_seeds(root: Path, seeds: list[int]) -> None:
    path = root / DEMOS_META
    path.write_text(json.dumps({"demo_seeds": seeds}))


@pytest.fixture(scope="module")
def check_setup(tmp_path_factory):
    """A tiny `dp3` checkpoint saved as lerobot-train saves one, 3 training episodes, 2 held-out ones."""
    base = tmp_path_factory.mktemp("check")
    train = make_synthetic_dataset(base / "train", repo_id=REPO_ID, num_episodes=3, episode_length=20)
    held = make_synthetic_dataset(base / "held", repo_id=REPO_ID, num_episodes=2, episode_length=20, seed=7)
    write_seeds(Path(train.root), [0, 1, 2])
    write_seeds(Path(held.root), [7000, 7001])
    policy, pre, post = make_tiny_policy(train, conditioning="dp3", prediction_type="sample")
    ckpt = base / "ckpt"
    for part in (policy, pre, post):
        part.save_pretrained(ckpt)
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(train.root)}}))
    return ckpt, Path(train.root), Path(held.root)


def test_check_reports_both_demo_sets_trivial_answers_and_swaps(check_setup):
    ckpt, train, held = check_setup
    results = run_check(ckpt, train, held, REPO_ID)
    assert set(results) == {"training", "held-out"}
    for r in results.values():
        assert r.policy.shape == r.mean_action.shape == r.previous_action.shape
        assert np.isfinite(r.policy).all() and (r.policy > 0).all()
        assert set(r.swap) == {"observation.pointcloud", "observation.state"}
        assert all((v >= 0).all() for v in r.swap.values())
        assert r.previous_frames < r.frames  # no previous action at an episode's first frame
    assert results["training"].frames == 60 and results["held-out"].frames == 40
    again = run_check(ckpt, train, held, REPO_ID)  # fixed noise: the same numbers
    np.testing.assert_array_equal(again["held-out"].policy, results["held-out"].policy)
    table = markdown(results, ["a0", "a1", "a2", "a3"])
    assert "| held-out | change, pointcloud swapped |" in table and "| training | mean action |" in table


def test_held_out_demos_sharing_a_seed_or_on_evaluation_seeds_are_refused(check_setup, tmp_path):
    _, train, _ = check_setup
    with pytest.raises(ValueError, match="is the training dataset"):
        check_held_out(train, train)
    overlap = tmp_path / "overlap"
    (overlap / "meta").mkdir(parents=True)
    write_seeds(overlap, [2, 7000])
    with pytest.raises(ValueError, match=r"shares demo seeds \[2\]"):
        check_held_out(train, overlap)
    write_seeds(overlap, [150003])
    with pytest.raises(ValueError, match="evaluation seeds"):
        check_held_out(train, overlap)
    with pytest.raises(ValueError, match="affordtraj_demos.json does not exist"):
        check_held_out(train, tmp_path / "nothing")


def test_dataset_whose_features_differ_from_the_checkpoint_is_refused(check_setup, tmp_path):
    ckpt, train, _ = check_setup
    other = make_synthetic_dataset(tmp_path / "other", repo_id=REPO_ID, num_episodes=1, num_points=32)
    write_seeds(Path(other.root), [9000])
    with pytest.raises(ValueError, match=r"'observation.pointcloud' has shape \(32, 6\)"):
        run_check(ckpt, train, other.root, REPO_ID)


def test_command_prints_the_table_and_refuses_with_a_message(check_setup, tmp_path):
    import subprocess

    ckpt, train, held = check_setup
    script = ROOT / "benchmarks" / "open_loop_actions.py"
    args = [sys.executable, str(script), "--policy", str(ckpt), "--repo_id", REPO_ID]
    run = {"capture_output": True, "text": True, "timeout": 300}
    proc = subprocess.run([*args, "--held_out_root", str(held)], check=False, **run)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "| held-out | policy chunk |" in proc.stdout
    proc = subprocess.run([*args, "--held_out_root", str(train)], check=False, **run)
    assert proc.returncode == 1 and "is the training dataset" in proc.stderr
