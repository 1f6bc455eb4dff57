"""Two-process CPU training: `torchrun --nproc_per_node 2 lerobot-train --policy.type=affordtraj` (gloo)."""

import pytest
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

from .helpers import BIN, CLI_TIMEOUT_S, REPO_ID, assert_state_dict_keys_match, frame_observation, run_cli


@pytest.mark.slow
def test_torchrun_two_processes_train_a_checkpoint_that_loads_and_acts(synthetic_dataset, tmp_path):
    out = tmp_path / "out"
    proc = run_cli(
        "torchrun",
        [
            "--standalone",
            "--nproc_per_node=2",
            str(BIN / "lerobot-train"),
            "--policy.type=affordtraj",
            "--policy.preset=small",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            "--steps=6",
            "--batch_size=2",
            "--num_workers=0",
            "--save_freq=6",
            f"--output_dir={out}",
            "--wandb.enable=false",
        ],
        tmp_path,
        timeout=CLI_TIMEOUT_S,
        extra_env={"OMP_NUM_THREADS": "1"},
    )
    log = proc.stdout + proc.stderr
    assert "2 x 2 = 4" in log, log[-3000:]  # LeRobot's "effective batch size: <per process> x <processes>"
    ckpt = out / "checkpoints" / "000006" / "pretrained_model"
    policy = AffordTrajPolicy.from_pretrained(ckpt, strict=True)
    assert_state_dict_keys_match(policy, ckpt)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    action = post(policy.select_action(pre(frame_observation(synthetic_dataset, 0))))
    assert action.shape == (1, 4) and torch.isfinite(action).all()
