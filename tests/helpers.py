"""Test helpers: run this venv's CLIs offline, and build policies the way LeRobot's factory does (no shortcuts
around it). Fixtures live in `conftest.py`."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.lerobot_types import TransitionKey
from lerobot.policies.factory import make_policy, make_pre_post_processors
from safetensors.torch import load_file

from lerobot_affordtraj.affordance.memory import load_memory
from lerobot_affordtraj.configuration_affordtraj import AffordTrajConfig
from lerobot_affordtraj.constants import OBS_EPISODE_STEP
from lerobot_affordtraj.processors.anchor_step import (
    ANCHOR_SETTING_NAMES,
    AffordTrajAnchorStep,
    AnchorSettings,
)
from lerobot_affordtraj.synthetic import SEG_BOX, SYNTHETIC_TASK, SyntheticScene

REPO_ID = "local/affordtraj_synthetic"
BIN = Path(sys.executable).parent


def offline_env(tmp_root: Path) -> dict:
    """Environment for CLI subprocesses: no network, no wandb, a private HF cache."""
    env = dict(os.environ)
    env.update(
        HF_HUB_OFFLINE="1",
        HF_DATASETS_OFFLINE="1",
        WANDB_MODE="disabled",
        HF_HOME=str(tmp_root / "hf_home"),
        PYTHONUNBUFFERED="1",
    )
    return env


#: Time limits of the subprocesses tests start. They guard against hangs and are not speed checks: the suite
#: must pass on a 2-core machine that is also training (it then runs 2-4x slower than on an idle one).
CLI_TIMEOUT_S = 2400  # a CLI run: lerobot-train, lerobot-eval, the benchmark, pip
PROBE_TIMEOUT_S = 600  # a short `python -c` probe (an import, a --help)


def run_cli(
    name: str,
    args: list[str],
    tmp_root: Path,
    timeout: float = CLI_TIMEOUT_S,
    extra_env: dict | None = None,
) -> subprocess.CompletedProcess:
    """Run an installed console script (e.g. `lerobot-train`) of this venv; fail with its output."""
    proc = subprocess.run(  # noqa: PLW1510  (the exit status is checked below, with the output)
        [str(BIN / name), *args],
        env={**offline_env(tmp_root), **(extra_env or {})},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if proc.returncode != 0:
        pytest.fail(
            f"{name} {' '.join(args)} exited {proc.returncode}\n--- stdout\n{proc.stdout[-6000:]}\n"
            f"--- stderr\n{proc.stderr[-6000:]}"
        )
    return proc


#: A very small network for fast unit tests (the presets are tested separately).
TINY = {
    "preset": "small",
    "down_dims": (16, 32),
    "diffusion_step_embed_dim": 16,
    "pointcloud_encoder_dims": (16, 32),
    "pointcloud_feature_dim": 16,
    "state_mlp_dims": (16, 16),
    "static_affordance_hidden_dim": 32,
    "static_affordance_feature_dim": 16,
    "trajectory_d_model": 16,
    "trajectory_ff_dim": 32,
    "device": "cpu",
}


def make_tiny_policy(dataset, **overrides):
    cfg = AffordTrajConfig(**{**TINY, **overrides})
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    return policy, pre, post


def frame_observation(dataset, index: int) -> dict:
    """One unbatched observation (what an env or robot adapter hands the preprocessor)."""
    item = dataset[index]
    return {k: v for k, v in item.items() if k.startswith("observation.")}


def training_batch(dataset, policy, indices=(0, 5, 30, 40)) -> dict:
    """A collated training batch with the policy's delta timestamps, as lerobot-train builds it."""
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    delta = resolve_delta_timestamps(policy.config, dataset.meta)
    ds = LeRobotDataset(dataset.repo_id, root=dataset.root, delta_timestamps=delta)
    items = [ds[i] for i in indices]
    return torch.utils.data.default_collate(items)


INFERENCE_FILES = {
    "config.json",
    "model.safetensors",
    "policy_preprocessor.json",
    "policy_preprocessor_step_4_normalizer_processor.safetensors",
    "policy_preprocessor_step_5_affordtraj_geometry_normalizer.safetensors",
    "policy_postprocessor.json",
    "policy_postprocessor_step_0_unnormalizer_processor.safetensors",
}


def assert_state_dict_keys_match(policy: torch.nn.Module, checkpoint_dir: Path) -> None:
    """Fail on any missing or unexpected key (LeRobot's from_pretrained only warns)."""
    saved = set(load_file(str(checkpoint_dir / "model.safetensors")))
    expected = set(policy.state_dict())
    missing, unexpected = sorted(expected - saved), sorted(saved - expected)
    assert not missing and not unexpected, f"missing keys {missing}, unexpected keys {unexpected}"


def scene_observation(seed: int, t: int = 0, camera: bool = True) -> tuple[SyntheticScene, dict]:
    """A batch-1 observation of a fresh scene (what preprocess_observation hands the preprocessor)."""
    scene = SyntheticScene.sample(np.random.default_rng(seed))
    frame = scene.frame(t, scene.ee0, 64, camera=camera)
    obs = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)).unsqueeze(0) for k, v in frame.items()}
    if camera:
        obs["observation.images.top"] = obs["observation.images.top"].permute(0, 3, 1, 2) / 255.0
    obs[OBS_EPISODE_STEP] = torch.tensor([[float(t)]])
    return scene, obs


def run_step(step, obs, task=SYNTHETIC_TASK):
    out = step({TransitionKey.OBSERVATION: obs, TransitionKey.COMPLEMENTARY_DATA: {"task": [task]}})
    return out[TransitionKey.OBSERVATION]


def make_step(memory_file, **kwargs):
    """An anchor step on the synthetic scene's top camera; `kwargs` are `AnchorSettings` or step fields."""
    settings = {k: kwargs.pop(k) for k in list(kwargs) if k in ANCHOR_SETTING_NAMES}
    step = AffordTrajAnchorStep(
        settings=AnchorSettings(camera="top", target_segmentation_ids=(SEG_BOX,), **settings), **kwargs
    )
    step.set_memory(load_memory(memory_file))
    return step
