"""Shared fixtures: real synthetic LeRobotDatasets and an affordance memory built by the real CLI."""

import pytest

from lerobot_affordtraj.synthetic import make_synthetic_dataset

from .helpers import REPO_ID, run_cli


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """A 2-episode synthetic affordtraj dataset (64-point clouds, H=4) on disk."""
    root = tmp_path_factory.mktemp("data") / "synthetic"
    return make_synthetic_dataset(root, repo_id=REPO_ID, num_episodes=2, episode_length=24, num_points=64)


@pytest.fixture(scope="session")
def camera_dataset(tmp_path_factory):
    """A 3-episode synthetic dataset with the top RGB-D camera (images, depth, segmentation, K,
    extrinsics)."""
    root = tmp_path_factory.mktemp("data") / "synthetic_rgbd"
    return make_synthetic_dataset(
        root, repo_id="local/affordtraj_rgbd", num_episodes=3, episode_length=24, num_points=64, camera=True
    )


@pytest.fixture(scope="session")
def memory_file(camera_dataset, tmp_path_factory):
    """The affordance memory built by the real `affordtraj-build-memory` command from `camera_dataset`."""
    from lerobot_affordtraj.synthetic import SEG_BOX

    tmp = tmp_path_factory.mktemp("memory")
    out = tmp / "memory.safetensors"
    proc = run_cli(
        "affordtraj-build-memory",
        [
            f"--dataset.repo_id={camera_dataset.repo_id}",
            f"--dataset.root={camera_dataset.root}",
            "--camera=top",
            f"--target_segmentation_ids=[{SEG_BOX}]",
            f"--output={out}",
        ],
        tmp,
    )
    assert "3 entries" in proc.stdout
    return out
