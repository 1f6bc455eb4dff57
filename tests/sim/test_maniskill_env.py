"""The ManiSkill3 adapter: task specs, the shared observation function, the env, the `maniskill` EnvConfig.

Real CPU simulation and rendering (SAPIEN on llvmpipe); one env at a time, closed after each test.
"""

import subprocess
import sys

import numpy as np
import pytest
import torch

from lerobot_affordtraj.geometry.se3 import quat_to_matrix
from lerobot_affordtraj.sim.maniskill.tasks import TASKS, get_task_spec

pytest.importorskip("mani_skill")  # guard only: CI installs the [sim] extra, so these tests run there

from lerobot.envs.utils import NEW_ROLLOUT_OPTION, env_to_policy_features, preprocess_observation
from lerobot.scripts.lerobot_eval import rollout

from lerobot_affordtraj.sim.maniskill import env as env_module
from lerobot_affordtraj.sim.maniskill import observation
from lerobot_affordtraj.sim.maniskill.config import ManiSkillEnvConfig
from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv
from lerobot_affordtraj.sim.maniskill.tasks.push_cube import PushCubeSolution

from ..helpers import PROBE_TIMEOUT_S

NUM_POINTS = 256


class ScriptedPushPolicy(torch.nn.Module):
    """Stands in for a policy in LeRobot's `rollout`: the scripted PushCube solution on the env's state."""

    def __init__(self, env: ManiSkillEnv):
        super().__init__()
        self.env, self.solution, self.seen = env, PushCubeSolution(), {}

    def reset(self):
        self.solution.reset(self.env)

    def select_action(self, batch: dict) -> torch.Tensor:
        self.seen = {k: tuple(v.shape) if hasattr(v, "shape") else v for k, v in batch.items()}
        return torch.from_numpy(self.solution.act(self.env))[None]


def check_frame(env: ManiSkillEnv, frame: dict) -> None:
    spec = env.task_spec
    assert env.observation_space.contains(frame), {k: getattr(v, "shape", None) for k, v in frame.items()}
    assert set(frame) == set(env.observation_space.spaces)
    cloud = frame["pointcloud"]
    assert cloud.shape == (NUM_POINTS, 6) and cloud.dtype == np.float32
    assert np.isfinite(cloud).all()
    assert (cloud[:, :3] >= np.array(spec.workspace_min) - 1e-6).all()
    assert (cloud[:, :3] <= np.array(spec.workspace_max) + 1e-6).all()
    assert (cloud[:, 3:] >= 0).all() and (cloud[:, 3:] <= 1).all()
    assert frame["agent_pos"].shape == (spec.state_dim,)
    for key in ("object_pose", "target_pose"):
        pose = frame[key]
        assert pose.shape == (7,) and pose.dtype == np.float32 and np.isfinite(pose).all()
        assert abs(np.linalg.norm(pose[3:]) - 1) < 1e-5 and pose[3] >= 0
    np.testing.assert_array_equal(frame["object_center"], frame["object_pose"][:3])
    for key, value in frame.items():
        if key != "pixels":
            assert value.dtype == np.float32 and np.isfinite(value).all(), key


def back_project(images: dict, v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """World points (n, 3) of pixels (v, u) from `camera_images`' depth, K and camera-to-world pose."""
    k, z = images["intrinsics"].astype(np.float64), images["depth"][v, u].astype(np.float64)
    cam = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z, np.ones_like(z)], -1)
    return (cam @ images["cam_to_world"].T.astype(np.float64))[:, :3]


def assert_images_match_cloud(env: ManiSkillEnv, camera: str) -> None:
    """The camera's depth image back-projects onto its own rows of ManiSkill's cloud (to ~1 mm)."""
    images = observation.camera_images(env._raw_obs, env.maniskill_env, camera)
    start, h, w = observation.camera_layout(env._raw_obs, env.maniskill_env)[camera]
    xyzw = env._raw_obs["pointcloud"]["xyzw"][0, start : start + h * w].numpy().reshape(h, w, 4)
    v, u = np.nonzero(images["depth"] > 0)
    assert v.size > 0.2 * h * w
    assert np.linalg.norm(back_project(images, v, u) - xyzw[v, u, :3], axis=1).max() < 0.003
    np.testing.assert_array_equal(
        images["rgb"], observation.camera_rgb(env._raw_obs, env.maniskill_env, camera)
    )


@pytest.mark.parametrize("task", sorted(TASKS))
def test_adapter_steps_every_task(task):
    spec = get_task_spec(task)
    env = ManiSkillEnv(task, num_points=NUM_POINTS)
    try:
        assert env.action_space.shape == (spec.action_dim(),) == (len(spec.action_names()),)
        if spec.control_mode.startswith("pd_ee_delta"):
            assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
        assert env._max_episode_steps == spec.max_episode_steps
        assert env.task == task and env.task_description == spec.description
        frame, info = env.reset(seed=0, options={NEW_ROLLOUT_OPTION: True})
        assert info["is_success"] is False
        check_frame(env, frame)
        assert frame["episode_step"][0] == 0
        first_pose = frame["object_pose"].copy()
        # The cloud keeps the task actors (ids as documented) and the gripper links, nothing else.
        base = env.maniskill_env
        ids = observation.cloud_segmentation_ids(env.maniskill_env, spec)
        for attr, expected in spec.expected_segmentation_ids.items():
            assert int(getattr(base, attr).per_scene_id[0]) == expected, attr
        names = {base.segmentation_id_map[i].name for i in ids}
        assert not any("camera" in n or n.startswith(("table", "ground")) for n in names), names
        assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= names

        rng = np.random.default_rng(0)
        for step in range(1, 6):
            action = rng.uniform(env.action_space.low, env.action_space.high)  # pd_joint_pos: joint limits
            frame, reward, _, truncated, info = env.step(action)
            check_frame(env, frame)
            assert isinstance(info["is_success"], bool) and isinstance(reward, float)
            assert not truncated and frame["episode_step"][0] == step
        if spec.single_object:
            np.testing.assert_array_equal(frame["target_pose"], first_pose)
        else:
            np.testing.assert_allclose(frame["target_pose"], observation.actor_pose(base, spec.target_actor))
        # The adapter's frame is the shared function's output on the same raw observation.
        assert env_module.maniskill_frame is observation.maniskill_frame
        again = observation.maniskill_frame(
            env._raw_obs, base, spec, num_points=NUM_POINTS, first_object_pose=first_pose
        )
        assert set(again) == set(frame)
        for key in frame:
            np.testing.assert_array_equal(again[key], frame[key])
        image = env.render()
        assert image.shape == (spec.camera_size, spec.camera_size, 3) and image.dtype == np.uint8
        if task == "PlugCharger-v1":  # two cameras: each one's images are its own slice of the cloud
            for camera in ("base_camera", "hand_camera"):
                assert_images_match_cloud(env, camera)
    finally:
        env.close()


def test_perception_images_back_project_onto_the_cube():
    env = ManiSkillEnv("PushCube-v1", num_points=NUM_POINTS, perception=True)
    try:
        frame, _ = env.reset(seed=3)
        check_frame(env, frame)
        cam = "base_camera"
        assert frame["pixels"][cam].shape == (256, 256, 3)
        np.testing.assert_array_equal(frame["pixels"][cam], env.render())
        seg = frame[f"{cam}_segmentation"]
        images = {name: frame[f"{cam}_{name}"] for name in ("depth", "intrinsics", "cam_to_world")}
        cube_id = int(env.maniskill_env.obj.per_scene_id[0])
        v, u = np.nonzero(seg == cube_id)
        assert v.size > 30  # ≈90 cube pixels at 256x256
        world = back_project(images, v, u)
        # Every back-projected cube pixel lies on the cube (within 1 cm of its box).
        pose = frame["object_pose"].astype(np.float64)
        rot = quat_to_matrix(torch.from_numpy(pose[3:])).numpy()
        local = (world - pose[:3]) @ rot
        half = env.maniskill_env.cube_half_size
        assert np.abs(local).max() < half + 0.01
        # And the whole image reproduces ManiSkill's own world points to ~1 mm (pixel centres at (u, v)).
        assert_images_match_cloud(env, cam)
        frame, *_ = env.step(np.zeros(4, dtype=np.float32))
        check_frame(env, frame)
    finally:
        env.close()


def test_single_object_frame_needs_the_first_pose():
    env = ManiSkillEnv("PushCube-v1", num_points=NUM_POINTS)
    try:
        env.reset(seed=1)
        env.step(np.zeros(4))
        with pytest.raises(ValueError, match="first_object_pose"):
            observation.maniskill_frame(env._raw_obs, env.maniskill_env, env.task_spec, num_points=NUM_POINTS)
        with pytest.raises(ValueError, match="action has shape"):
            env.step(np.zeros(7))
    finally:
        env.close()


def test_converter_path_gives_the_adapters_frames():
    """A raw env from `make_maniskill_env` + `maniskill_frame` (what a
    converter runs) = the adapter's frames."""
    spec = get_task_spec("PokeCube-v1")
    env = ManiSkillEnv(spec.env_id, num_points=NUM_POINTS)
    raw = env_module.make_maniskill_env(spec)
    try:
        frame, _ = env.reset(seed=7)
        raw_obs, _ = raw.reset(seed=7)
        first = observation.maniskill_frame(raw_obs, raw, spec, num_points=NUM_POINTS)
        frames = [(frame, first)]
        for action in np.random.default_rng(1).uniform(-1, 1, (3, 4)).astype(np.float32):
            frame, *_ = env.step(action)
            raw_obs, *_ = raw.step(action[None])
            frames.append(
                (
                    frame,
                    observation.maniskill_frame(
                        raw_obs, raw, spec, num_points=NUM_POINTS, first_object_pose=first["object_pose"]
                    ),
                )
            )
        for ours, theirs in frames:
            assert set(ours) == set(theirs)
            for key in ours:
                np.testing.assert_allclose(ours[key], theirs[key], atol=1e-5, err_msg=key)
    finally:
        raw.close()
        env.close()


def test_env_config_builds_a_vector_env_for_lerobot_eval():
    cfg = ManiSkillEnvConfig(task="PushCube-v1", num_points=NUM_POINTS)
    assert cfg.type == "maniskill"
    policy_features = env_to_policy_features(cfg)
    assert policy_features["observation.pointcloud"].shape == (NUM_POINTS, 6)
    assert policy_features["observation.state"].shape == (16,)
    assert policy_features["action"].shape == (4,)
    envs = cfg.create_envs(n_envs=1)
    vec = envs["maniskill"][0]
    try:
        assert vec.call("_max_episode_steps") == (100,)
        assert vec.call("task_description")[0].startswith("Push the cube")
        assert vec.metadata["render_fps"] == 20
        obs, _ = vec.reset(seed=[10_000], options={NEW_ROLLOUT_OPTION: True})
        batch = preprocess_observation(obs)
        expected = {
            "observation.pointcloud": (1, NUM_POINTS, 6),
            "observation.state": (1, 16),
            "observation.object_pose": (1, 7),
            "observation.target_pose": (1, 7),
            "observation.object_center": (1, 3),
            "observation.episode_step": (1, 1),
        }
        assert {k: tuple(v.shape) for k, v in batch.items()} == expected
        for key, feature in policy_features.items():
            if key != "action":
                assert tuple(batch[key].shape[1:]) == feature.shape, key
        # LeRobot's own rollout loop, with a scripted "policy" (it reads the simulator's ground truth).
        policy = ScriptedPushPolicy(vec.envs[0].unwrapped)
        env_pre, env_post = cfg.get_env_processors()
        frames = []
        result = rollout(
            vec,
            policy,
            env_pre,
            env_post,
            preprocessor=lambda obs: obs,
            postprocessor=lambda action: action,
            seeds=[10_001],
            render_callback=lambda env: frames.append(env.envs[0].render()),
        )
        assert result["success"].any() and result["done"][0, -1]
        assert policy.seen["observation.pointcloud"] == (1, NUM_POINTS, 6) and policy.seen["task"]
        assert len(frames) == result["action"].shape[1] + 1 and frames[0].shape == (256, 256, 3)
    finally:
        vec.close()


def test_env_config_validation_and_perception_features():
    with pytest.raises(ValueError, match="task"):
        ManiSkillEnvConfig(task="NoSuchTask-v1")
    with pytest.raises(ValueError, match="fps"):
        ManiSkillEnvConfig(fps=30)
    with pytest.raises(ValueError, match="control_mode"):
        ManiSkillEnvConfig(control_mode="pd_joint_vel")
    cfg = ManiSkillEnvConfig(task="PegInsertionSide-v1", perception=True, camera_size=128)
    assert cfg.features["action"].shape == (7,)
    assert cfg.features["pixels/base_camera"].shape == (128, 128, 3)
    assert env_to_policy_features(cfg)["observation.images.base_camera"].shape == (3, 128, 128)
    assert ManiSkillEnvConfig(task="PickCube-v1").features["agent_pos"].shape == (19,)


def test_plugin_import_stays_light():
    code = (
        "import sys, lerobot_affordtraj; from lerobot.envs.configs import EnvConfig; "
        "assert 'maniskill' in EnvConfig.get_known_choices(); "
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('mani_skill', 'sapien')]; "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=PROBE_TIMEOUT_S)


def test_an_empty_cloud_frame_reuses_the_previous_cloud_and_is_counted(caplog):
    """An evaluation never dies on one frame whose points all leave the filters (here: a workspace box that
    excludes everything after the first frame); demo recording (`empty_cloud="error"`) refuses it."""
    import dataclasses
    import logging

    from lerobot_affordtraj.benchmark import eval_events
    from lerobot_affordtraj.geometry.pointcloud import EmptyCloudError
    from lerobot_affordtraj.sim.maniskill.env import ManiSkillEnv

    for mode in ("previous", "error"):
        env = ManiSkillEnv("PushCube-v1", empty_cloud=mode, max_episode_steps=2)
        try:
            first, info = env.reset(seed=3)
            assert info["empty_cloud_frames"] == 0
            spec = env.task_spec
            env.task_spec = dataclasses.replace(
                spec, workspace_min=(5.0, 5.0, 5.0), workspace_max=(6.0, 6.0, 6.0)
            )
            if mode == "error":
                with pytest.raises(EmptyCloudError, match="no valid point left"):
                    env.step(np.zeros(4, np.float32))
                continue
            with caplog.at_level(logging.WARNING):
                frame, _, _, _, info = env.step(np.zeros(4, np.float32))
            assert info["empty_cloud_frames"] == 1 and "Reusing the previous frame's cloud" in caplog.text
            np.testing.assert_array_equal(frame["pointcloud"], first["pointcloud"])
            assert frame["episode_step"][0] == 1  # the rest of the frame is this step's
            with caplog.at_level(logging.WARNING):
                *_, truncated, info = env.step(np.zeros(4, np.float32))
            assert truncated and info["empty_cloud_frames"] == 2
            # the episode's end logs the count the benchmark and the quickstart record
            assert eval_events(caplog.text)["empty_cloud_frames"] == 2
            env.task_spec = spec
            env.reset(seed=4)
            assert env._empty_cloud_frames == 0
        finally:
            env.close()


def test_an_object_occluded_at_the_episode_start_does_not_stop_the_evaluation(memory_file, caplog):
    """StackCube's held-out seed 200027 starts with cube A behind the gripper from `base_camera`: its mask
    is empty, so the anchor step takes the task's medoid contact and logs a fallback event (it once ended a
    benchmark evaluation with "empty object mask")."""
    import logging

    from lerobot_affordtraj.affordance.memory import load_memory
    from lerobot_affordtraj.benchmark import eval_events
    from lerobot_affordtraj.constants import OBS_CONTACT_POINT
    from lerobot_affordtraj.processors.anchor_step import AffordTrajAnchorStep, AnchorSettings
    from lerobot_affordtraj.synthetic import SYNTHETIC_TASK

    from ..helpers import run_step

    spec = get_task_spec("StackCube-v1")
    cube_a = spec.expected_segmentation_ids["cubeA"]
    env = ManiSkillEnv("StackCube-v1", perception=True)
    try:
        obs, _ = env.reset(seed=200027)
    finally:
        env.close()
    camera = spec.render_camera
    assert not np.any(obs[f"{camera}_segmentation"] == cube_a)  # the occluded frame
    batched = {k: v[None] for k, v in obs.items() if k != "pixels"}
    batch = preprocess_observation({**batched, "pixels": {camera: obs["pixels"][camera][None]}})
    step = AffordTrajAnchorStep(
        settings=AnchorSettings(camera=camera, target_segmentation_ids=(cube_a,), task=SYNTHETIC_TASK)
    )
    step.set_memory(load_memory(memory_file))  # the synthetic task's memory: only the medoid is used
    with caplog.at_level(logging.INFO):
        out = run_step(step, batch)
    assert step.anchors[0].method == "medoid" and torch.isfinite(out[OBS_CONTACT_POINT]).all()
    assert eval_events(caplog.text)["anchor_fallbacks"] == {"medoid": 1}
