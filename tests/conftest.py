"""Shared fixtures: a real synthetic LeRobotDataset and helpers to run LeRobot's own CLIs."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_affordtraj.synthetic import make_synthetic_dataset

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


def run_cli(name: str, args: list[str], tmp_root: Path, timeout: float = 600,
            extra_env: dict | None = None) -> subprocess.CompletedProcess:
    """Run an installed console script (e.g. `lerobot-train`) of this venv; fail with its output."""
    proc = subprocess.run(
        [str(BIN / name), *args],
        env={**offline_env(tmp_root), **(extra_env or {})},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if proc.returncode != 0:
        pytest.fail(f"{name} {' '.join(args)} exited {proc.returncode}\n--- stdout\n{proc.stdout[-6000:]}\n"
                    f"--- stderr\n{proc.stderr[-6000:]}")
    return proc


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """A 2-episode synthetic affordtraj dataset (64-point clouds, H=4) on disk."""
    root = tmp_path_factory.mktemp("data") / "synthetic"
    return make_synthetic_dataset(root, repo_id=REPO_ID, num_episodes=2, episode_length=24, num_points=64)


@pytest.fixture(scope="session")
def camera_dataset(tmp_path_factory):
    """A 3-episode synthetic dataset with the top RGB-D camera (images, depth, segmentation, K, extrinsics)."""
    root = tmp_path_factory.mktemp("data") / "synthetic_rgbd"
    return make_synthetic_dataset(root, repo_id="local/affordtraj_rgbd", num_episodes=3, episode_length=24,
                                  num_points=64, camera=True)


@pytest.fixture(scope="session")
def memory_file(camera_dataset, tmp_path_factory):
    """The affordance memory built by the real `affordtraj-build-memory` command from `camera_dataset`."""
    from lerobot_affordtraj.synthetic import SEG_BOX

    tmp = tmp_path_factory.mktemp("memory")
    out = tmp / "memory.safetensors"
    proc = run_cli(
        "affordtraj-build-memory",
        [f"--dataset.repo_id={camera_dataset.repo_id}", f"--dataset.root={camera_dataset.root}", "--camera=top",
         f"--target_segmentation_ids=[{SEG_BOX}]", f"--output={out}"],
        tmp,
    )
    assert "3 entries" in proc.stdout
    return out
