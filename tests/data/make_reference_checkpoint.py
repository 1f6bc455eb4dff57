"""Regenerate `tests/data/reference_checkpoint/`: a tiny `full` checkpoint trained by the real `lerobot-train`
(20 fixed-seed steps on the synthetic dataset, with an affordance memory) and `reference_io.safetensors`:
10 raw observations of a synthetic episode and the actions this checkpoint chose for them.

`tests/test_reference_checkpoint.py` loads the committed files with today's code and asserts the same actions:
checkpoints saved before a refactoring keep loading and acting the same. Regenerate only when a change is
*meant* to alter saved checkpoints, and say so in the commit. Run from the repository root:

    OMP_NUM_THREADS=1 .venv/bin/python tests/data/make_reference_checkpoint.py
    OMP_NUM_THREADS=1 .venv/bin/python tests/data/make_reference_checkpoint.py --check   # retrain, compare

Both with one thread, as the committed files were made: float reductions depend on the thread count
(two threads differ from the committed weights by up to 4e-7 after 20 steps).

`--check` retrains the 20 steps with today's code and compares the weights with the committed ones tensor
by tensor: a refactoring that should not change training must print "bit-identical".
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import torch
from safetensors.torch import save_file

HERE = Path(__file__).resolve().parent
OUT = HERE / "reference_checkpoint"
IO_FILE = HERE / "reference_io.safetensors"
BIN = Path(sys.executable).parent
#: The tiny network of the unit tests, as lerobot-train flags.
TINY_FLAGS = [
    "--policy.preset=small",
    "--policy.down_dims=[16,32]",
    "--policy.diffusion_step_embed_dim=16",
    "--policy.pointcloud_encoder_dims=[16,32]",
    "--policy.pointcloud_feature_dim=16",
    "--policy.state_mlp_dims=[16,16]",
    "--policy.static_affordance_hidden_dim=32",
    "--policy.static_affordance_feature_dim=16",
    "--policy.trajectory_d_model=16",
    "--policy.trajectory_ff_dim=32",
    "--policy.pose_mlp_hidden_dim=32",
    "--policy.pose_mlp_num_blocks=1",
    "--policy.pose_step_embed_dim=16",
]
#: The camera keys are read once, at the episode start: the file keeps frame 0's and every frame reuses them.
CAMERA_KEYS = (
    "observation.images.top",
    "observation.top_depth",
    "observation.top_segmentation",
    "observation.top_intrinsics",
    "observation.top_cam_to_world",
)
STEPS, SEED, EPISODE_SEED, FRAMES = 20, 1000, 4242, 10  # 10 frames: two action chunks (n_action_steps=8)


def train(tmp: Path) -> Path:
    from lerobot_affordtraj.synthetic import SEG_BOX, make_synthetic_dataset

    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_DATASETS_OFFLINE": "1",
        "WANDB_MODE": "disabled",
        "HF_HOME": str(tmp / "hf"),
    }
    data = make_synthetic_dataset(
        tmp / "data", repo_id="local/reference", num_episodes=3, episode_length=24, num_points=64, camera=True
    )
    memory = tmp / "memory.safetensors"
    subprocess.run(
        [
            str(BIN / "affordtraj-build-memory"),
            f"--dataset.repo_id={data.repo_id}",
            f"--dataset.root={data.root}",
            "--camera=top",
            f"--target_segmentation_ids=[{SEG_BOX}]",
            f"--output={memory}",
        ],
        env=env,
        check=True,
    )
    subprocess.run(
        [
            str(BIN / "lerobot-train"),
            "--policy.type=affordtraj",
            *TINY_FLAGS,
            f"--dataset.repo_id={data.repo_id}",
            f"--dataset.root={data.root}",
            f"--policy.affordance_memory_path={memory}",
            "--policy.anchor_camera=top",
            f"--policy.anchor_target_segmentation_ids=[{SEG_BOX}]",
            f"--steps={STEPS}",
            "--batch_size=4",
            "--num_workers=0",
            f"--seed={SEED}",
            f"--output_dir={tmp / 'out'}",
        ],
        env=env,
        check=True,
    )
    return tmp / "out" / "checkpoints" / f"{STEPS:06d}" / "pretrained_model"


def record_io(checkpoint: Path) -> dict[str, torch.Tensor]:
    """Drive a synthetic episode with the checkpoint; keep every raw observation and the chosen action."""
    from lerobot.envs.utils import preprocess_observation
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_affordtraj.modeling_affordtraj import AffordTrajPolicy
    from lerobot_affordtraj.sim.synthetic_env import SyntheticReachEnv

    policy = AffordTrajPolicy.from_pretrained(checkpoint, strict=True)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    env = SyntheticReachEnv(num_points=policy.config.num_points)
    obs, _ = env.reset(seed=EPISODE_SEED)
    torch.manual_seed(0)
    tensors: dict[str, torch.Tensor] = {}
    camera: dict[str, torch.Tensor] = {}
    for t in range(FRAMES):
        raw = {
            k: (v[None] if not isinstance(v, dict) else {c: i[None] for c, i in v.items()})
            for k, v in obs.items()
        }
        observation = preprocess_observation(raw)
        camera = camera or {k: observation[k] for k in CAMERA_KEYS}
        observation.update(camera)
        for key, value in observation.items():
            if key not in CAMERA_KEYS:
                tensors[f"{t}/{key}"] = value.contiguous()
        action = post(policy.select_action(pre({**observation, "task": [env.task_description]})))
        tensors[f"{t}/action"] = action.contiguous()
        obs, *_ = env.step(action[0].numpy())
    images = camera["observation.images.top"] * 255  # preprocess_observation's uint8 / 255, undone exactly
    assert torch.equal(images.round().to(torch.uint8).float() / 255, camera["observation.images.top"])
    tensors["camera/observation.images.top"] = images.round().to(torch.uint8).contiguous()
    for key in CAMERA_KEYS[1:]:
        tensors[f"camera/{key}"] = camera[key].contiguous()
    return tensors


def check() -> None:
    from safetensors.torch import load_file

    with tempfile.TemporaryDirectory() as tmp:
        fresh = load_file(str(train(Path(tmp)) / "model.safetensors"))
    committed = load_file(str(OUT / "model.safetensors"))
    if set(fresh) != set(committed):
        raise SystemExit(f"different tensors: {sorted(set(fresh) ^ set(committed))}")
    worst = max(float((fresh[k].double() - committed[k].double()).abs().max()) for k in committed)
    same = all(torch.equal(fresh[k], committed[k]) for k in committed)
    print(
        "bit-identical" if same else f"differs: max |w - w_committed| = {worst:.3e}",
        f"({len(committed)} tensors)",
    )


def main() -> None:
    from lerobot_affordtraj.sim.synthetic_env import SyntheticReachEnv

    if "--check" in sys.argv[1:]:
        check()
        return
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint = train(Path(tmp))
        if OUT.exists():
            shutil.rmtree(OUT)
        shutil.copytree(checkpoint, OUT)
    (OUT / "train_config.json").unlink(missing_ok=True)  # machine-specific paths; not needed to load
    tensors = record_io(OUT)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    meta = {
        "frames": str(FRAMES),
        "task": SyntheticReachEnv().task_description,
        "seed": str(EPISODE_SEED),
        "made_at_commit": commit,
    }
    save_file(tensors, IO_FILE, metadata=meta)
    size = sum(p.stat().st_size for p in OUT.iterdir()) + IO_FILE.stat().st_size
    print(json.dumps({**meta, "files": sorted(p.name for p in OUT.iterdir()), "bytes": size}))


if __name__ == "__main__":
    main()
