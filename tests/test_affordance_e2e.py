"""End to end: `affordtraj-build-memory` -> `lerobot-train` -> the checkpoint alone (fresh process)
runs retrieval, transfer and propagation -> two consecutive `lerobot-eval` episodes -> `affordtraj-show`."""

import json
import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
from safetensors import safe_open

from lerobot_affordtraj.synthetic import SEG_BOX, SyntheticScene

from .helpers import CLI_TIMEOUT_S, REPO_ID, offline_env, run_cli

pytestmark = pytest.mark.slow  # real CLIs end to end

EVAL_SEED = 10_000


@pytest.fixture(scope="module")
def checkpoint(synthetic_dataset, memory_file, tmp_path_factory):
    """A small `full` policy trained by the real CLI with the memory built from another (RGB-D) dataset."""
    tmp = tmp_path_factory.mktemp("train")
    out = tmp / "out"
    run_cli(
        "lerobot-train",
        [
            "--policy.type=affordtraj",
            "--policy.preset=small",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            f"--policy.affordance_memory_path={memory_file}",
            "--policy.anchor_camera=top",
            f"--policy.anchor_target_segmentation_ids=[{SEG_BOX}]",
            "--steps=10",
            "--batch_size=4",
            "--num_workers=0",
            f"--output_dir={out}",
        ],
        tmp,
    )
    return out / "checkpoints" / "000010" / "pretrained_model"


def test_memory_and_pose_model_are_in_the_checkpoint_safetensors(checkpoint):
    steps = json.loads((checkpoint / "policy_preprocessor.json").read_text())["steps"]
    anchor = next(s for s in steps if s["registry_name"] == "affordtraj_anchor")
    assert anchor["config"]["settings"]["camera"] == "top" and anchor["config"]["memory_tasks"]
    with safe_open(str(checkpoint / anchor["state_file"]), framework="pt") as f:
        assert {"memory.embedding", "memory.contact", "memory.crop"} <= set(f.keys())
        assert f.get_tensor("memory.embedding").shape[0] == 3
    with safe_open(str(checkpoint / "model.safetensors"), framework="pt") as f:
        assert any(k.startswith("model.pose_model.") for k in f.keys())  # noqa: SIM118  (safe_open is not iterable)


FRESH_PROCESS = r"""
import sys, numpy as np, torch
from lerobot.envs.utils import preprocess_observation
from lerobot.policies.factory import make_pre_post_processors
from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy
from lerobot_affordtraj.sim.synthetic_env import SyntheticReachEnv
from lerobot_affordtraj.synthetic import SyntheticScene

ckpt = sys.argv[1]
policy = AffordTrajPolicy.from_pretrained(ckpt, strict=True)
pre, post = make_pre_post_processors(policy.config, pretrained_path=ckpt)
env = SyntheticReachEnv(num_points=policy.config.num_points)
obs, _ = env.reset(seed=4242)
for t in range(3):
    raw = {
        k: (v[None] if not isinstance(v, dict) else {c: i[None] for c, i in v.items()})
        for k, v in obs.items()
    }
    batch = pre({**preprocess_observation(raw), "task": [env.task_description]})
    action, tau = policy.select_action_and_trajectory(batch)
    action = post(action)[0].numpy()
    assert np.isfinite(action).all()
    obs, *_ = env.step(action)
anchor = next(s for s in pre.steps if type(s).__name__ == "AffordTrajAnchorStep").anchors[0]
scene = SyntheticScene.sample(np.random.default_rng(4242))
from lerobot_affordtraj.geometry.se3 import pose_apply
c = pose_apply(torch.tensor(scene.pose(0), dtype=torch.float32), torch.tensor(anchor.contact_in_object))
print(f"RESULT method={anchor.method} error_mm={np.linalg.norm(c.numpy() - scene.contact(0)) * 1000:.3f} "
      f"tau_shape={tuple(tau.shape)} tau_finite={bool(torch.isfinite(tau).all())}")
"""


def test_checkpoint_alone_runs_retrieval_and_propagation_in_a_fresh_process(checkpoint, tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS, str(checkpoint)],
        env=offline_env(tmp_path),
        check=False,  # the exit status is asserted with the output
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = re.search(
        r"RESULT method=(\w+) error_mm=([\d.]+) tau_shape=\(1, 4, 3\) tau_finite=True", proc.stdout
    )
    assert result, proc.stdout[-2000:]
    print(proc.stdout.strip().splitlines()[-1])
    assert result.group(1) == "transfer" and float(result.group(2)) < 5.0


ANCHOR_LOG = re.compile(
    r"affordtraj anchor: episode start env=0 .*method=(\w+) contact=\[([^\]]+)\] first_pose=\[([^\]]+)\]"
)


def test_two_consecutive_lerobot_eval_episodes_carry_no_state(checkpoint, tmp_path):
    """lerobot-eval never resets processors: each episode must still get its own anchor and target frame."""
    proc = run_cli(
        "lerobot-eval",
        [
            f"--policy.path={checkpoint}",
            "--env.type=affordtraj_synthetic",
            "--eval.n_episodes=2",
            "--eval.batch_size=1",
            f"--seed={EVAL_SEED}",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        tmp_path,
        extra_env={"AFFORDTRAJ_LOG_LEVEL": "DEBUG"},  # each episode's anchor is logged at DEBUG
    )
    starts = ANCHOR_LOG.findall(proc.stdout + proc.stderr)
    assert len(starts) == 2, (proc.stdout + proc.stderr)[-3000:]
    for episode, (method, contact, first_pose) in enumerate(starts):
        scene = SyntheticScene.sample(np.random.default_rng(EVAL_SEED + episode))
        contact = np.array([float(v) for v in contact.split(",")])
        first_pose = np.array([float(v) for v in first_pose.split(",")])
        print(
            f"episode {episode}: anchor via {method}, "
            f"error {np.linalg.norm(contact - scene.contact(0)) * 1000:.2f} mm"
        )
        assert np.linalg.norm(contact - scene.contact(0)) < 0.005
        np.testing.assert_allclose(first_pose, scene.pose(0), atol=2e-4)
    assert "'n_episodes': 2" in proc.stdout + proc.stderr
    assert len(list((tmp_path / "eval" / "videos").rglob("*.mp4"))) == 2


def test_show_draws_a_dataset_frame_and_an_eval_episode(checkpoint, camera_dataset, tmp_path):
    png = tmp_path / "frame.png"
    run_cli(
        "affordtraj-show",
        [
            f"--dataset.repo_id={camera_dataset.repo_id}",
            f"--dataset.root={camera_dataset.root}",
            "--episode=1",
            "--frame=3",
            f"--policy.path={checkpoint}",
            f"--output={png}",
        ],
        tmp_path,
    )
    image = cv2.imread(str(png))
    assert image is not None and image.shape[0] > 100 and image.std() > 5
    mp4 = tmp_path / "episode.mp4"
    proc = run_cli(
        "affordtraj-show",
        [
            "--env.type=affordtraj_synthetic",
            f"--seed={EVAL_SEED}",
            f"--policy.path={checkpoint}",
            f"--output={mp4}",
        ],
        tmp_path,
    )
    assert mp4.stat().st_size > 1000 and "episode seed 10000" in proc.stdout
