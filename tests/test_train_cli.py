"""The real `lerobot-train` CLI trains `affordtraj` from a plugin install, for every conditioning switch."""

import json
import shutil

import pytest
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_affordtraj.configuration_affordtraj import CONDITIONING_MODES
from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy

from .helpers import (
    CLI_TIMEOUT_S,
    INFERENCE_FILES,
    REPO_ID,
    assert_state_dict_keys_match,
    frame_observation,
    run_cli,
)


def _pretrained_dir(output_dir, step=20):
    return output_dir / "checkpoints" / f"{step:06d}" / "pretrained_model"


@pytest.mark.slow
def test_lerobot_train_with_no_other_flags_writes_complete_checkpoint(synthetic_dataset, tmp_path):
    """Exactly the documented command: paper preset (262 M parameters), 5 steps, batch 4."""
    out = tmp_path / "out"
    proc = run_cli(
        "lerobot-train",
        [
            "--policy.type=affordtraj",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            "--steps=5",
            "--batch_size=4",
            f"--output_dir={out}",
        ],
        tmp_path,
        timeout=CLI_TIMEOUT_S,
    )
    assert "End of training" in proc.stdout + proc.stderr
    ckpt = _pretrained_dir(out, step=5)
    files = {p.name for p in ckpt.iterdir()}
    assert INFERENCE_FILES | {"train_config.json"} <= files, sorted(files)
    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "affordtraj"
    assert config["preset"] == "paper" and config["down_dims"] == [512, 1024, 2048]
    assert config["diffusion_step_embed_dim"] == 128 and config["conditioning"] == "full"
    assert config["push_to_hub"] is False
    assert config["horizon"] == 16 and config["n_action_steps"] == 8 and config["n_obs_steps"] == 2
    shutil.rmtree(out / "checkpoints" / "000005" / "training_state")  # 2 GB of optimizer state


@pytest.mark.slow
@pytest.mark.parametrize("conditioning", sorted(CONDITIONING_MODES))
def test_each_conditioning_trains_through_the_cli(synthetic_dataset, tmp_path, conditioning):
    out = tmp_path / "out"
    run_cli(
        "lerobot-train",
        [
            "--policy.type=affordtraj",
            "--policy.preset=small",
            f"--policy.conditioning={conditioning}",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            "--steps=20",
            "--batch_size=4",
            "--num_workers=0",
            f"--output_dir={out}",
        ],
        tmp_path,
    )
    ckpt = _pretrained_dir(out)
    config = json.loads((ckpt / "config.json").read_text())
    assert config["conditioning"] == conditioning and config["down_dims"] == [64, 128, 256]
    policy = AffordTrajPolicy.from_pretrained(ckpt, strict=True)
    assert_state_dict_keys_match(policy, ckpt)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    action = post(policy.select_action(pre(frame_observation(synthetic_dataset, 0))))
    assert action.shape == (1, 4) and torch.isfinite(action).all()
