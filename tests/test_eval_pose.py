"""`affordtraj-eval-pose` on a checkpoint trained by the real `lerobot-train`: the pose model must beat
holding the last pose on the frames where the object moves, also when it moves only in the last
frames of each episode (which LeRobot's sampler drops for the action model)."""

import json

import numpy as np
import pytest
import torch

from lerobot_affordtraj.geometry.se3 import constant_velocity
from lerobot_affordtraj.pose_eval import EpisodePoses, episode_errors, hold_last, summarize
from lerobot_affordtraj.synthetic import make_synthetic_dataset

from .helpers import run_cli

LENGTH, ONSET = 24, 17  # the box rests for 17 steps, then slides (frames 18..23 move)


def test_trivial_predictors_and_frame_sets():
    """Hold / constant velocity are exact on their own kind of motion; moving and onset frames are found."""
    n, h = 12, 4
    x = np.where(np.arange(n) >= 6, (np.arange(n) - 6) * 0.005, 0.0)  # rest, then 5 mm/step from frame 6
    poses = np.zeros((n, 7))
    poses[:, 0], poses[:, 3] = x, 1.0
    episode = EpisodePoses(0, poses, np.tile(poses[0], (n, 1)), np.zeros((n, 2)))
    # A "model" that knows the future exactly.
    future = np.minimum(np.arange(n)[:, None] + np.arange(1, h + 1)[None], n - 1)
    exact = lambda hist, target, state: torch.as_tensor(poses[future])
    e = episode_errors(episode, h, exact, moving_mm=2.0)
    assert np.nanmax(e.translation_mm["model"]) < 1e-9
    assert e.moving.tolist() == [False] * 3 + [True] * 8 + [False]  # frames 3..10 see motion within 4 steps
    assert e.onset.tolist() == [False] * 3 + [True] * 8 + [False]  # first moved frame 7: frames 3..10
    # Constant velocity is exact once the history moves (frame 8 on), hold-last is exact before the onset.
    assert np.nanmax(e.translation_mm["constant_velocity"][8:]) < 1e-9
    assert np.nanmax(e.translation_mm["hold"][:2]) < 1e-9
    s = summarize([e, e], h, n_boot=50)
    assert s["moving"]["translation_mm"]["k=1"]["model-hold"]["hi"] < 0
    hist = torch.as_tensor(poses[[4, 5]])[None]
    assert torch.equal(hold_last(hist, h)[0, :, 0], torch.zeros(4, dtype=torch.float64))
    assert torch.allclose(
        constant_velocity(torch.as_tensor(poses[[8, 9]])[None], 2)[0, :, 0],
        torch.tensor([0.02, 0.025], dtype=torch.float64),
    )


@pytest.mark.slow
def test_pose_model_trained_by_lerobot_train_beats_hold_last_on_late_motion(tmp_path):
    data = make_synthetic_dataset(
        tmp_path / "late",
        repo_id="local/late",
        num_episodes=12,
        episode_length=LENGTH,
        num_points=32,
        motion_onset=ONSET,
    )
    heldout = make_synthetic_dataset(
        tmp_path / "late_heldout",
        repo_id="local/late_heldout",
        num_episodes=4,
        episode_length=LENGTH,
        num_points=32,
        motion_onset=ONSET,
        seed=1,
    )
    out = tmp_path / "train"
    run_cli(
        "lerobot-train",
        [
            "--policy.type=affordtraj",
            "--policy.preset=small",
            "--policy.down_dims=[32,64]",
            "--policy.diffusion_step_embed_dim=32",
            f"--dataset.repo_id={data.repo_id}",
            f"--dataset.root={data.root}",
            "--steps=300",
            "--batch_size=32",
            "--num_workers=0",
            "--policy.optimizer_lr=1e-3",
            "--policy.scheduler_warmup_steps=20",
            "--save_freq=300",
            "--log_freq=100",
            f"--output_dir={out}",
        ],
        tmp_path,
        extra_env={"AFFORDTRAJ_FAST_DATASET": "1"},
    )
    ckpt = out / "checkpoints" / "000300" / "pretrained_model"
    report = tmp_path / "eval_pose"
    proc = run_cli(
        "affordtraj-eval-pose",
        [
            f"--policy.path={ckpt}",
            f"--dataset.repo_id={heldout.repo_id}",
            f"--dataset.root={heldout.root}",
            f"--output_dir={report}",
            "--bootstrap=200",
        ],
        tmp_path,
    )
    print(proc.stdout[-3000:])
    record = json.loads((report / "pose_eval.json").read_text())
    assert (report / "pose_eval.png").stat().st_size > 10_000 and (report / "pose_eval.md").exists()
    assert record["tracked_history"] == {"ground-truth": False, "noisy (2 mm, 1 deg)": True}
    moving = record["results"]["ground-truth"]["moving"]
    assert moving["frames"] >= 4 * 5
    for k in range(1, 5):
        cell = moving["translation_mm"][f"k={k}"]
        assert cell["model-hold"]["hi"] < 0, (k, cell)  # paired interval below 0: better than hold-last


def test_checkpoint_without_pose_model_is_refused(synthetic_dataset, tmp_path):
    from lerobot_affordtraj.cli.eval_pose import PosePredictor

    from .helpers import make_tiny_policy

    policy, pre, _ = make_tiny_policy(synthetic_dataset, conditioning="dp3")
    policy.save_pretrained(tmp_path / "ckpt")
    pre.save_pretrained(tmp_path / "ckpt")
    with pytest.raises(ValueError, match="conditioning='dp3'.*no pose model"):
        PosePredictor(str(tmp_path / "ckpt"))
    with pytest.raises(ValueError, match="not a directory"):
        PosePredictor(str(tmp_path / "missing"))


def test_summary_table_bolds_what_beats_both_and_lists_the_misses():
    """`summary_table` (benchmarks/pose_table.py): the model's mean in bold only where both paired intervals
    lie below 0; every (task, history, metric) it misses is listed with the k."""
    from lerobot_affordtraj.pose_eval import summary_table

    def cell(model, hold, cv, hi_hold, hi_cv):
        m = lambda v: {"mean": v, "lo": v - 0.1, "hi": v + 0.1}
        diff = lambda hi: {"mean": hi - 0.1, "lo": hi - 0.2, "hi": hi}
        return {
            "model": m(model),
            "hold": m(hold),
            "constant_velocity": m(cv),
            "model-hold": diff(hi_hold),
            "model-constant_velocity": diff(hi_cv),
        }

    evaluation = {
        "results": {
            "ground-truth": {
                "moving": {
                    "frames": 12,
                    "translation_mm": {
                        "k=1": cell(0.5, 8, 1.1, -7, -0.4),
                        "k=2": cell(1.4, 16, 1.2, -14, 0.3),
                    },
                    "rotation_deg": {
                        "k=1": cell(0.2, 0.3, 0.5, -0.05, -0.2),
                        "k=2": cell(0.3, 0.4, 1, -0.1, -0.6),
                    },
                }
            }
        }
    }
    table, misses = summary_table({"PushCube": evaluation})
    assert (
        "| PushCube | ground-truth | 12 | **0.50** / 1.40 | 8.00 / 16.00 | 1.10 / 1.20 | **0.20** / **0.30** "
        in table
    )
    assert misses == ["PushCube, ground-truth history, translation_mm: not at k=2"]
