"""Motion-planned demonstrations: ManiSkill's planner in its numpy-1 subprocess, ManiSkill's conversion to
pd_ee_delta_pos (StackCube) or none (PlugCharger stays in pd_joint_pos), open-loop replay in our env from
the same seed, recorded as a LeRobotDataset."""

import json

import numpy as np
import pytest

pytest.importorskip("mani_skill")


@pytest.fixture(scope="module")
def stackcube(tmp_path_factory):
    from lerobot_affordtraj.sim.maniskill.demos import generate_demos

    root = tmp_path_factory.mktemp("planned") / "stackcube"
    return root, generate_demos("StackCube-v1", root, num_demos=1)


def test_planned_stackcube_demo_is_recorded(stackcube):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.constants import ACTION, OBS_CONTACT_POINT, OBS_OBJECT_POSE

    root, report = stackcube
    assert report.demonstrator.startswith("motion planning") and report.planner is not None
    # every planned seed is accounted for: planned ok or failed, converted ok or failed, recorded ok or failed
    planned, tried = (int(x) for x in report.planner["planner"].split("/"))
    converted, _ = (int(x) for x in report.planner["conversion"].split("/"))
    assert tried == planned + len(report.planner["plan_failed_seeds"])
    assert converted == planned - len(report.planner["convert_failed_seeds"])
    assert report.succeeded == 1 and report.failed_seeds == [], report  # the replay in our env succeeds
    ds = LeRobotDataset("local/stackcube", root=root)
    assert ds.meta.total_episodes == 1 and ds.meta.features[ACTION]["shape"] == (4,)  # pd_ee_delta_pos
    frames = [ds[i] for i in range(len(ds))]
    # grasp contact label: an object-fixed point, near the picked cube (within its half-diagonal + fingers)
    contacts = np.stack([f[OBS_CONTACT_POINT].numpy() for f in frames])
    centres = np.stack([f[OBS_OBJECT_POSE].numpy()[:3] for f in frames])
    assert np.linalg.norm(contacts - centres, axis=1).max() < 0.05
    meta = json.loads((root / "meta" / "affordtraj_demos.json").read_text())
    assert meta["report"]["planner"]["planner"] == report.planner["planner"]
    assert (root.parent / "stackcube_planner" / "plan.log").exists()


def test_planned_plugcharger_demo_needs_no_conversion(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.constants import ACTION
    from lerobot_affordtraj.sim.maniskill.demos import generate_demos

    root = tmp_path / "plugcharger"
    # seed=3: the planner still starts at 0 (the pool is the same), only seeds >= 3 are recorded
    report = generate_demos("PlugCharger-v1", root, num_demos=1, seed=3)
    assert report.planner["conversion"] == "none needed", report.planner
    assert not (tmp_path / "plugcharger_planner" / "convert.log").exists()
    assert report.succeeded == 1, report
    seeds = json.loads((root / "meta" / "affordtraj_demos.json").read_text())["demo_seeds"]
    assert len(seeds) == 1 and seeds[0] >= 3, seeds
    ds = LeRobotDataset("local/plugcharger", root=root)
    assert ds.meta.features[ACTION]["shape"] == (8,)
    assert ds.meta.features[ACTION]["names"] == [*(f"joint_{i}" for i in range(1, 8)), "gripper"]
    actions = np.stack([ds[i][ACTION].numpy() for i in range(len(ds))])
    assert np.abs(actions[:, :7]).max() > 1.0  # absolute joint targets (rad), not normalised deltas


def test_planner_overlay_is_installed_once_when_two_demo_generations_start_together(tmp_path, monkeypatch):
    """Two benchmark cells generating demos side by side on a fresh machine: the second waits for the first's
    install (a lock) instead of running pip into the same directory and breaking the first's numpy."""
    import subprocess
    import threading
    import time

    from lerobot_affordtraj.sim.maniskill.solutions import planned

    installs = []

    def fake_pip(cmd, **kwargs):
        installs.append(cmd)
        (tmp_path / "overlay").mkdir()  # what pip --target does; a second install would fail here
        time.sleep(0.3)  # long enough for the other thread to reach the lock
        return subprocess.CompletedProcess(cmd, 0, "", "")

    monkeypatch.setattr(planned.subprocess, "run", fake_pip)
    target = tmp_path / "overlay"
    results = []
    threads = [
        threading.Thread(target=lambda: results.append(planned.planner_overlay(target))) for _ in range(2)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=10)
    assert results == [target, target]
    assert len(installs) == 1, installs
    assert planned.planner_overlay(target) == target and len(installs) == 1  # the marker is read, no pip
