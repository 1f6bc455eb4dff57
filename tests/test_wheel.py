"""The built wheel installs and trains: `python -m build` -> a fresh venv -> `pip install <wheel>` ->
`pip check` -> a 2-step `lerobot-train --policy.type=affordtraj` that finds the plugin in the wheel's
install.

The fresh venv sees this environment's already-installed dependencies through a path entry (every
site-packages entry except this project's own editable install), so pip resolves the wheel's requirements
against them without downloading 3 GB of torch again; a requirement they do not satisfy would make pip
install it or `pip check` fail.
"""

import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from .helpers import CLI_TIMEOUT_S, REPO_ID, offline_env

REPO = Path(__file__).resolve().parents[1]
OWN = (
    "lerobot_policy_affordtraj",
    "__editable__.lerobot_policy_affordtraj",
    "__editable___lerobot_policy_affordtraj",
)


def _run(cmd, env, cwd=None, timeout=CLI_TIMEOUT_S):
    proc = subprocess.run(
        [str(c) for c in cmd], env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False
    )
    if proc.returncode != 0:
        pytest.fail(
            f"{' '.join(map(str, cmd))} exited {proc.returncode}\n"
            f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
        )
    return proc


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_trains(synthetic_dataset, tmp_path):
    env = offline_env(tmp_path)
    env.pop("PYTHONPATH", None)
    # Build from a clean export of the committed tree plus the working files (what `git archive` would ship).
    src = tmp_path / "src_tree"
    files = _run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"], env, cwd=REPO
    ).stdout.split()
    for rel in files:
        if (REPO / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            (src / rel).write_bytes((REPO / rel).read_bytes())
    _run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", tmp_path / "dist", src], env
    )
    (wheel,) = (tmp_path / "dist").glob("lerobot_policy_affordtraj-*-py3-none-any.whl")

    base = tmp_path / "base_site"
    base.mkdir()
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.startswith(OWN) and entry.name != "__pycache__":
            (base / entry.name).symlink_to(entry)
    venv = tmp_path / "venv"
    _run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", venv], env)
    py = venv / "bin" / "python"
    site = Path(
        _run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], env).stdout.strip()
    )
    (site / "_base_site.pth").write_text(f"{base}\n")

    install = _run([py, "-m", "pip", "install", "--no-input", wheel], env)
    assert "Successfully installed lerobot-policy-affordtraj" in install.stdout
    assert "Downloading" not in install.stdout, install.stdout  # every dependency was already satisfied
    _run([py, "-m", "pip", "check"], env)
    where = _run([py, "-c", "import lerobot_affordtraj; print(lerobot_affordtraj.__file__)"], env).stdout
    assert where.startswith(str(site)), where  # the wheel's copy, not this checkout's src/
    assert (venv / "bin" / "affordtraj-benchmark").exists()

    out = tmp_path / "train"
    _run(
        [
            py,
            "-m",
            "lerobot.scripts.lerobot_train",
            "--policy.type=affordtraj",
            "--policy.preset=small",
            f"--dataset.repo_id={REPO_ID}",
            f"--dataset.root={synthetic_dataset.root}",
            "--steps=2",
            "--batch_size=2",
            "--num_workers=0",
            f"--output_dir={out}",
            "--wandb.enable=false",
        ],
        env,
        timeout=CLI_TIMEOUT_S,
    )
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").exists()
