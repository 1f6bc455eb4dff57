"""The `affordtraj_anchor` preprocessor step: retrieval + transfer at episode starts, per-episode state,
the memory file and command, and its bad-input behaviour."""

import logging

import numpy as np
import pytest
import torch
from lerobot.lerobot_types import TransitionKey

from lerobot_affordtraj.affordance.memory import load_memory, save_memory
from lerobot_affordtraj.constants import OBS_CONTACT_POINT, OBS_EPISODE_STEP, OBS_OBJECT_POSE, OBS_TARGET_POSE
from lerobot_affordtraj.processors.anchor_step import AffordTrajAnchorStep, AnchorSettings
from lerobot_affordtraj.synthetic import SEG_BOX, SYNTHETIC_TASK

from .helpers import CLI_TIMEOUT_S, make_step, run_step, scene_observation


def test_memory_file_round_trip(memory_file, tmp_path):
    memory = load_memory(memory_file)
    assert memory.tasks == [SYNTHETIC_TASK] and memory.encoder == "color_shape" and len(memory) == 3
    save_memory(memory, tmp_path / "copy.safetensors")
    again = load_memory(tmp_path / "copy.safetensors")
    for key, value in memory.state_dict().items():
        assert torch.equal(value, again.state_dict()[key])
    with pytest.raises(FileNotFoundError, match="affordtraj-build-memory"):
        load_memory(tmp_path / "missing.safetensors")


def test_build_memory_refuses_to_overwrite(camera_dataset, memory_file, tmp_path):
    import subprocess

    from .helpers import BIN, offline_env

    proc = subprocess.run(
        [
            str(BIN / "affordtraj-build-memory"),
            f"--dataset.repo_id={camera_dataset.repo_id}",
            f"--dataset.root={camera_dataset.root}",
            f"--output={memory_file}",
            f"--target_segmentation_ids=[{SEG_BOX}]",
        ],
        env=offline_env(tmp_path),
        check=False,  # the exit status is asserted with the output
        capture_output=True,
        text=True,
        timeout=CLI_TIMEOUT_S,
    )
    assert proc.returncode != 0 and "--overwrite=true" in proc.stderr


def test_perception_anchor_transfers_the_contact_to_new_scenes(memory_file):
    """Retrieval + SIFT/RANSAC transfer + depth back-projection on unseen scenes (other poses)."""
    step = make_step(memory_file)
    errors = []
    for seed in range(100, 106):
        scene, obs = scene_observation(seed)
        out = run_step(step, obs)
        assert step.anchors[0].method == "transfer"
        errors.append(float(np.linalg.norm(out[OBS_CONTACT_POINT][0].numpy() - scene.contact(0))))
        torch.testing.assert_close(out[OBS_TARGET_POSE][0], obs[OBS_OBJECT_POSE][0])
    print(
        f"perception anchor error over 6 scenes: mean {np.mean(errors) * 1000:.2f} mm, "
        f"max {np.max(errors) * 1000:.2f} mm"
    )
    assert max(errors) < 0.005  # 5 mm on a 10 cm box seen at 0.6 m (about 2.5 px)


def test_privileged_anchor_is_the_demo_contact_carried_by_the_pose(memory_file):
    step = make_step(memory_file, mode="privileged")
    scene, obs = scene_observation(7)
    out = run_step(step, obs)
    np.testing.assert_allclose(out[OBS_CONTACT_POINT][0].numpy(), scene.contact(0), atol=1e-5)
    # No camera at all: the task's medoid demo contact.
    step = AffordTrajAnchorStep(settings=AnchorSettings(mode="privileged"))
    step.set_memory(load_memory(memory_file))
    _, obs = scene_observation(8, camera=False)
    run_step(step, obs)
    assert step.anchors[0].method == "medoid"


def test_contact_follows_the_object_and_episodes_do_not_leak(memory_file):
    step = make_step(memory_file, mode="privileged")
    scene, obs = scene_observation(11, t=0)
    run_step(step, obs)
    first_anchor = step.anchors[0]
    for t in (1, 5):  # within the episode: the same anchor, carried by the current pose
        _, obs_t = scene_observation(11, t=t)
        out = run_step(step, obs_t)
        assert step.anchors[0] is first_anchor
        np.testing.assert_allclose(out[OBS_CONTACT_POINT][0].numpy(), scene.contact(t), atol=1e-5)
        np.testing.assert_allclose(out[OBS_TARGET_POSE][0].numpy(), scene.pose(0), atol=1e-6)
    # episode_step == 0 starts a new episode: new anchor, new target frame.
    other, obs2 = scene_observation(12, t=0)
    out = run_step(step, obs2)
    assert step.anchors[0] is not first_anchor
    np.testing.assert_allclose(out[OBS_TARGET_POSE][0].numpy(), other.pose(0), atol=1e-6)
    # Without episode_step, a pose jump marks the start; reset() forgets everything.
    _, obs3 = scene_observation(13, t=3)
    del obs3[OBS_EPISODE_STEP]
    out = run_step(step, obs3)
    np.testing.assert_allclose(out[OBS_TARGET_POSE][0].numpy(), obs3[OBS_OBJECT_POSE][0].numpy())
    step.reset()
    assert step.anchors == []


def test_batched_envs_restart_independently(memory_file):
    step = make_step(memory_file, mode="privileged")
    scenes = [scene_observation(s) for s in (21, 22)]
    obs = {k: torch.cat([scenes[0][1][k], scenes[1][1][k]]) for k in scenes[0][1]}
    step({TransitionKey.OBSERVATION: obs, TransitionKey.COMPLEMENTARY_DATA: {"task": [SYNTHETIC_TASK] * 2}})
    kept = step.anchors[1]
    restarted = scene_observation(23)[1]
    obs = {k: torch.cat([restarted[k], scene_observation(22, t=1)[1][k]]) for k in obs}
    step({TransitionKey.OBSERVATION: obs, TransitionKey.COMPLEMENTARY_DATA: {"task": [SYNTHETIC_TASK] * 2}})
    assert step.anchors[1] is kept


def test_labels_pass_through_untouched(memory_file):
    step = make_step(memory_file)
    _, obs = scene_observation(3)
    obs[OBS_CONTACT_POINT] = torch.ones(1, 3)
    obs[OBS_TARGET_POSE] = torch.tensor([[0.0, 0, 0, 1, 0, 0, 0]])
    out = run_step(step, obs)
    assert out[OBS_CONTACT_POINT] is obs[OBS_CONTACT_POINT] and step.anchors == []


# ---------- bad input ----------


@pytest.mark.parametrize(
    "pose, match",
    [([0.0, 0, 0, float("nan"), 0, 0, 0], "NaN"), ([0.0, 0, 0, 2, 0, 0, 0], "non-unit quaternions")],
)
def test_bad_poses_are_refused(memory_file, pose, match):
    step = make_step(memory_file)
    _, obs = scene_observation(1)
    obs[OBS_OBJECT_POSE] = torch.tensor([pose])
    with pytest.raises(ValueError, match=match):
        run_step(step, obs)


def test_an_occluded_object_falls_back_to_the_medoid_contact_or_raises(memory_file, caplog):
    """No pixel of the object at the episode start (occluded): nothing to retrieve with, so the task's
    medoid demo's contact, one fallback event logged; with transfer_fallback="error" a clear error."""
    from lerobot_affordtraj.affordance.anchor import medoid_entry
    from lerobot_affordtraj.progress import ANCHOR_FALLBACK_EVENT

    _, obs = scene_observation(1)
    empty = dict(
        obs, **{"observation.top_segmentation": torch.zeros_like(obs["observation.top_segmentation"])}
    )
    step = make_step(memory_file)
    with caplog.at_level(logging.INFO):
        out = run_step(step, empty)
    anchor = step.anchors[0]
    assert anchor.method == "medoid" and anchor.entry == medoid_entry(step.memory, SYNTHETIC_TASK)
    assert "occluded" in anchor.fallback_reason and f"{ANCHOR_FALLBACK_EVENT} medoid" in caplog.text
    assert torch.isfinite(out[OBS_CONTACT_POINT]).all()
    with pytest.raises(ValueError, match="empty object mask.*occluded or out of view"):
        run_step(make_step(memory_file, transfer_fallback="error"), empty)


def test_unknown_task_and_missing_keys(memory_file):
    step = make_step(memory_file)
    _, obs = scene_observation(1)
    with pytest.raises(ValueError, match="Task 'pour water' has no entry.*known tasks"):
        run_step(step, obs, task="pour water")
    step.reset()
    with pytest.raises(ValueError, match="observation.top_depth"):
        run_step(step, {k: v for k, v in obs.items() if k != "observation.top_depth"})
    step.reset()
    with pytest.raises(ValueError, match="observation.object_pose"):
        run_step(step, {k: v for k, v in obs.items() if k != OBS_OBJECT_POSE})
    no_memory = AffordTrajAnchorStep(
        settings=AnchorSettings(camera="top", target_segmentation_ids=(SEG_BOX,))
    )
    with pytest.raises(ValueError, match="memory is empty.*affordtraj-build-memory"):
        run_step(no_memory, obs)


def test_zero_depth_at_the_match_falls_back_or_raises(memory_file, caplog):
    _, obs = scene_observation(5)
    holes = dict(obs, **{"observation.top_depth": torch.zeros_like(obs["observation.top_depth"])})
    step = make_step(memory_file)
    with caplog.at_level(logging.WARNING):
        out = run_step(step, holes)
    assert step.anchors[0].method == "memory_contact" and "zero/invalid depth" in caplog.text
    assert torch.isfinite(out[OBS_CONTACT_POINT]).all()
    strict = make_step(memory_file, transfer_fallback="error")
    with pytest.raises(ValueError, match="zero/invalid depth at the matched pixel"):
        run_step(strict, holes)


def test_step_state_round_trips_through_safetensors(memory_file, tmp_path):
    from lerobot.processor import PolicyProcessorPipeline

    step = make_step(memory_file)
    PolicyProcessorPipeline(steps=[step], name="pre").save_pretrained(tmp_path)
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="pre.json").steps[0]
    assert isinstance(loaded, AffordTrajAnchorStep)
    for key, value in step.state_dict().items():
        assert torch.equal(value, loaded.state_dict()[key])
    assert loaded.memory.tasks == [SYNTHETIC_TASK]


def test_rgbd_view_reads_lerobot_millimetre_depth_as_metres():
    """LeRobot's stored depth ((1, H, W) mm from a dataset, (H, W, 1) from a robot) gives the same view as
    the processors' metric depth; memory datasets written before the change (metres) still read."""
    from lerobot_affordtraj.affordance.anchor import rgbd_view
    from lerobot_affordtraj.constants import CameraKeys

    _, obs = scene_observation(2)
    obs = {k: v[0] if torch.is_tensor(v) and v.ndim > 0 else v for k, v in obs.items()}
    keys = CameraKeys("top")
    metres = rgbd_view(obs, "top", 0, [SEG_BOX])
    depth_m = torch.as_tensor(obs.pop(keys.depth)).reshape(metres.depth.shape)
    for mm in ((depth_m * 1000).round()[None], (depth_m * 1000).round()[..., None]):
        view = rgbd_view({**obs, keys.image_depth: mm}, "top", 0, [SEG_BOX])
        np.testing.assert_allclose(view.depth, metres.depth, atol=5e-4)
    with pytest.raises(ValueError, match="observation.images.top_depth.*millimetres"):
        rgbd_view(obs, "top", 0, [SEG_BOX])


@pytest.mark.parametrize("case", ["millimetres as metres", "metres as millimetres"])
def test_depth_in_the_wrong_unit_is_refused_not_transferred(memory_file, case):
    """The silent failure this guards against: mm depth under the metres key put the contact ~600 m away,
    reported as a transfer. Now the anchor step refuses the view, naming the key and both conventions."""
    from lerobot_affordtraj.constants import CameraKeys

    keys = CameraKeys("top")
    _, obs = scene_observation(3)
    depth_m = obs[keys.depth]
    if case == "millimetres as metres":
        bad, match = (
            {keys.depth: depth_m * 1000},
            r"'observation.top_depth' has a median depth of \d{3}\.\d m: that is millimetres read as metres",
        )
    else:
        obs = {k: v for k, v in obs.items() if k != keys.depth}
        bad, match = (
            {keys.image_depth: depth_m[:, None]},
            r"'observation.images.top_depth' .* metres read as millimetres",
        )
    for fallback in ("memory_contact", "error"):  # a unit error is refused whatever the transfer fallback
        step = make_step(memory_file, transfer_fallback=fallback)
        with pytest.raises(ValueError, match=match):
            run_step(step, {**obs, **bad})


def test_transferred_contact_off_the_object_falls_back(memory_file, caplog, monkeypatch):
    """A match whose back-projected point is not on the object's points (here: the matcher returns a pixel
    on the table) is not used: the retrieved demo's contact, with a warning; or an error with "error"."""
    from lerobot_affordtraj.affordance import transfer

    _, obs = scene_observation(4)
    monkeypatch.setattr(transfer.SiftRansacMatcher, "match", lambda self, *a, **k: np.array([0.0, 0.0]))
    step = make_step(memory_file)
    seg = obs["observation.top_segmentation"][0].numpy()
    assert seg[0, 0] != SEG_BOX  # the crop's corner pixel, mapped back, lies off the box
    with caplog.at_level(logging.WARNING):
        run_step(step, obs)
    assert step.anchors[0].method == "memory_contact" and "from the target object's points" in caplog.text
    with pytest.raises(ValueError, match=r"lies \d+\.\d cm from the target object's points"):
        run_step(make_step(memory_file, transfer_fallback="error"), obs)


@pytest.mark.parametrize(
    "episodes, match", [([], "selection is empty"), ([0, 7], r"episodes \[7\] are out of range.*0\.\.2")]
)
def test_build_memory_refuses_bad_episode_selections(camera_dataset, episodes, match):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_affordtraj.affordance.image_encoders import ColorShapeEncoder
    from lerobot_affordtraj.cli.build_memory import build_memory_from_dataset

    data = LeRobotDataset(camera_dataset.repo_id, root=camera_dataset.root)
    with pytest.raises(ValueError, match=match):
        build_memory_from_dataset(data, "top", [SEG_BOX], ColorShapeEncoder(), episodes=episodes)
    # the object `make_synthetic_dataset` returns was written, never reloaded: no episode index yet
    with pytest.raises(ValueError, match="reload it with LeRobotDataset"):
        build_memory_from_dataset(camera_dataset, "top", [SEG_BOX], ColorShapeEncoder())


def test_fallback_warnings_are_sparse_and_counted(memory_file, caplog):
    """Twelve episodes whose transfer falls back: a WARNING at the 1st and the 10th, with the count, not
    12; each fallback is one event line the evaluation summaries count (INFO for the others)."""
    from lerobot_affordtraj.benchmark import eval_events

    _, obs = scene_observation(5)
    holes = dict(obs, **{"observation.top_depth": torch.zeros_like(obs["observation.top_depth"])})
    step = make_step(memory_file)
    with caplog.at_level(logging.DEBUG, logger="lerobot_affordtraj.processors.anchor_step"):
        for _ in range(12):
            step.reset()  # a new episode, as lerobot-rollout does between episodes
            run_step(step, holes)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 2, warnings
    assert "1 of 1 episode starts" in warnings[0] and "10 of 10 episode starts" in warnings[1]
    assert step.method_counts == {"memory_contact": 12} and step.transfer_fallbacks == 12
    assert len([r for r in caplog.records if r.levelno == logging.INFO]) == 10  # the other fallbacks
    assert eval_events(caplog.text)["anchor_fallbacks"] == {"memory_contact": 12}


def test_log_level_env_var_shows_debug_lines_and_rejects_typos(monkeypatch, capsys):
    from lerobot_affordtraj.progress import configure_log_level_from_env

    package = logging.getLogger("lerobot_affordtraj")
    saved = package.level, package.propagate, list(package.handlers)
    try:
        monkeypatch.setenv("AFFORDTRAJ_LOG_LEVEL", "debug")
        configure_log_level_from_env()
        configure_log_level_from_env()  # idempotent: one handler
        logging.getLogger("lerobot_affordtraj.processors.anchor_step").debug("affordtraj anchor: probe")
        assert capsys.readouterr().err.count("affordtraj anchor: probe") == 1
        monkeypatch.setenv("AFFORDTRAJ_LOG_LEVEL", "LOUD")
        with pytest.raises(ValueError, match="AFFORDTRAJ_LOG_LEVEL='LOUD'"):
            configure_log_level_from_env()
    finally:
        package.setLevel(saved[0])
        package.propagate = saved[1]
        package.handlers[:] = saved[2]


def test_stored_depth_layouts_convert_to_metres():
    from lerobot_affordtraj.geometry.camera import stored_depth_to_metres

    mm = np.array([[0, 600], [1250, 65535]], np.uint16)
    expected = np.array([[0.0, 0.6], [1.25, 65.535]], np.float32)
    for layout in (
        mm,
        mm[..., None],
        mm[None],
        mm.astype(np.float32),
        torch.as_tensor(mm.astype(np.float32)),
    ):
        np.testing.assert_array_equal(stored_depth_to_metres(layout), expected)
    np.testing.assert_array_equal(stored_depth_to_metres(mm.reshape(-1), (2, 2)), expected)
    with pytest.raises(ValueError, match="millimetres"):
        stored_depth_to_metres(np.zeros((2, 2, 3)))
