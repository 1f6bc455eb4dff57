"""The one function that turns a raw ManiSkill3 observation into a processed frame (`maniskill_frame`).

The dataset converter and the `lerobot-eval` adapter (`env.ManiSkillEnv`) both call it, so training and
evaluation frames are built by the same code. Keys carry no `observation.` prefix: LeRobot's
`preprocess_observation` adds it (`agent_pos` becomes `observation.state`, `pixels` become
`observation.images.<camera>`).

Only `obs_mode="pointcloud"` is needed. Its cloud is the cameras' pixels flattened in row-major order and
concatenated camera after camera (`mani_skill/envs/utils/observations/observations.py`), so the RGB,
segmentation and depth images of a camera are slices of the cloud: perception costs no second render.
Poses are read from the simulator (the env), in the world frame, `[x y z qw qx qy qz]`.
"""

from typing import Any

import numpy as np

from ...geometry.pointcloud import EmptyCloudError, prepare_point_cloud
from .tasks import (
    ENV_STATE_DIM,
    FRAME_ENV_STATE,
    FRAME_EPISODE_STEP,
    FRAME_OBJECT_CENTER,
    FRAME_OBJECT_POSE,
    FRAME_PIXELS,
    FRAME_POINTCLOUD,
    FRAME_STATE,
    FRAME_TARGET_POSE,
    ManiSkillTaskSpec,
)

#: Reference of the TCP quaternion's hemisphere: the gripper pointing down (180 deg about x).
#: The TCP's qw is ~0 in that pose, so "qw >= 0" would flip the sign of the state from step to step.
TCP_QUAT_REFERENCE = np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32)


def to_numpy(x: Any, ndim: int, name: str) -> np.ndarray:
    """`x` (torch or numpy) as numpy without its batch dimension: (1, *s) or s -> s with len(s) == ndim."""
    arr = x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
    if arr.ndim == ndim + 1 and arr.shape[0] == 1:
        return arr[0]
    if arr.ndim == ndim:
        return arr
    raise ValueError(
        f"maniskill_frame: `{name}` has shape {arr.shape}; expected one CPU env (batch dim 1) with {ndim} "
        "data dims. Build the env with num_envs=1 and sim_backend='cpu'."
    )


def canonical_quat(q: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Sign-canonical unit quaternion (..., 4): qw >= 0, or dot(q, reference)
    >= 0 when a reference is given."""
    q = np.asarray(q, dtype=np.float32)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    key = q[..., :1] if reference is None else (q * reference).sum(-1, keepdims=True)
    return np.where(key < 0, -q, q).astype(np.float32)


def actor_pose(env, attr: str) -> np.ndarray:
    """(7,) float32 world pose [x y z qw qx qy qz] (qw >= 0) of the actor `env.unwrapped.<attr>`."""
    base = env.unwrapped
    actor = getattr(base, attr, None)
    if actor is None:
        raise ValueError(
            f"maniskill_frame: {type(base).__name__} has no actor attribute {attr!r}; fix the task spec."
        )
    pose = to_numpy(actor.pose.raw_pose, 1, f"{attr}.pose").astype(np.float32)
    pose[3:] = canonical_quat(pose[3:])
    return pose


#: Share of the cloud's points reserved for the manipulated (source) object (farthest point sampling
#: alone gives a 4 cm cube next to a 20 cm goal disc and the gripper only a handful of points).
SOURCE_POINT_FRACTION = 0.25


def source_segmentation_id(env, spec: ManiSkillTaskSpec) -> int:
    """Segmentation id of the manipulated object."""
    return int(to_numpy(getattr(env.unwrapped, spec.source_actor).per_scene_id, 0, spec.source_actor))


def cloud_segmentation_ids(env, spec: ManiSkillTaskSpec) -> list[int]:
    """Segmentation ids kept in the cloud: the spec's task actors plus the gripper links the robot has."""
    base = env.unwrapped
    ids = [int(to_numpy(getattr(base, attr).per_scene_id, 0, attr)) for attr in spec.cloud_actors]
    links = base.agent.robot.links_map
    ids += [int(to_numpy(links[name].per_scene_id, 0, name)) for name in spec.gripper_links if name in links]
    return sorted(set(ids))


def camera_layout(raw_obs: dict, env) -> dict[str, tuple[int, int, int]]:
    """{camera: (first cloud row, H, W)} in the order ManiSkill concatenates the cameras' pixels."""
    sensors = env.unwrapped._sensors
    layout, start = {}, 0
    for cam in raw_obs["sensor_param"]:
        cfg = sensors[cam].config
        layout[cam] = (start, int(cfg.height), int(cfg.width))
        start += int(cfg.height) * int(cfg.width)
    rows = to_numpy(raw_obs["pointcloud"]["xyzw"], 2, "pointcloud/xyzw").shape[0]
    if start != rows:
        raise ValueError(
            f"maniskill_frame: the cameras {list(layout)} have {start} pixels but the cloud has {rows} "
            'points; the observation must come from obs_mode="pointcloud" of this env.'
        )
    return layout


def _camera_rows(raw_obs: dict, env, camera: str) -> tuple[slice, int, int]:
    layout = camera_layout(raw_obs, env)
    if camera not in layout:
        raise ValueError(f"maniskill_frame: unknown camera {camera!r}; this env has {list(layout)}.")
    start, h, w = layout[camera]
    return slice(start, start + h * w), h, w


def camera_rgb(raw_obs: dict, env, camera: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB image of `camera`, a slice of the point-cloud observation."""
    rows, h, w = _camera_rows(raw_obs, env, camera)
    rgb = to_numpy(raw_obs["pointcloud"]["rgb"], 2, "pointcloud/rgb")[rows]
    return np.ascontiguousarray(rgb.reshape(h, w, 3).astype(np.uint8))


def camera_images(raw_obs: dict, env, camera: str) -> dict[str, np.ndarray]:
    """RGB-D and segmentation of `camera`, recovered from the point-cloud observation (no second render).

    Returns:
        rgb (H, W, 3) uint8; depth (H, W) float32 metres along the optical axis (0 where nothing was hit);
        segmentation (H, W) float32 actor ids; intrinsics (3, 3) K with pixel (u, v)'s centre at (u, v)
        (OpenCV); cam_to_world (4, 4) with OpenCV camera axes (x right, y down, z forward), the inverse
        of ManiSkill's `extrinsic_cv`. Back-projecting depth with them recovers the cloud to ~1 mm.
    """
    rows, h, w = _camera_rows(raw_obs, env, camera)
    pcd = raw_obs["pointcloud"]
    xyzw = to_numpy(pcd["xyzw"], 2, "pointcloud/xyzw")[rows]
    seg = to_numpy(pcd["segmentation"], 2, "pointcloud/segmentation")[rows, 0]
    params = raw_obs["sensor_param"][camera]
    extrinsic = to_numpy(params["extrinsic_cv"], 2, "extrinsic_cv").astype(np.float64)  # world -> camera
    world_to_cam = np.eye(4)
    world_to_cam[:3] = extrinsic
    depth = xyzw[:, :3].astype(np.float64) @ extrinsic[2, :3] + extrinsic[2, 3]
    depth = np.where(xyzw[:, 3] > 0.5, depth, 0.0)
    # SAPIEN's `intrinsic_cv` puts pixel (u, v)'s centre at (u + 0.5, v + 0.5); OpenCV (and
    # `pointcloud.depth_to_points`) put it at (u, v): shift the principal point by half a pixel.
    intrinsics = to_numpy(params["intrinsic_cv"], 2, "intrinsic_cv").astype(np.float64)
    intrinsics[:2, 2] -= 0.5
    return {
        "rgb": camera_rgb(raw_obs, env, camera),
        "depth": depth.reshape(h, w).astype(np.float32),
        "segmentation": seg.reshape(h, w).astype(np.float32),
        "intrinsics": intrinsics.astype(np.float32),
        "cam_to_world": np.linalg.inv(world_to_cam).astype(np.float32),
    }


def agent_state(raw_obs: dict, spec: ManiSkillTaskSpec) -> np.ndarray:
    """(S,) float32 state: qpos (9), TCP pose (7, quaternion in the hemisphere of gripper-down), extras."""
    qpos = to_numpy(raw_obs["agent"]["qpos"], 1, "agent/qpos")
    tcp = to_numpy(raw_obs["extra"]["tcp_pose"], 1, "extra/tcp_pose").astype(np.float32)
    tcp[3:] = canonical_quat(tcp[3:], TCP_QUAT_REFERENCE)
    parts = [qpos, tcp] + [
        to_numpy(raw_obs["extra"][key], 1, f"extra/{key}") for key in spec.extra_state_keys
    ]
    state = np.concatenate(parts).astype(np.float32)
    if state.shape != (spec.state_dim,):
        raise ValueError(
            f"maniskill_frame: state of {spec.env_id} has {state.shape[0]} entries, the spec names "
            f"{spec.state_dim}; fix `extra_state_names` in the task's file (sim/maniskill/tasks/)."
        )
    return state


def privileged_environment_state(object_pose: np.ndarray, target_pose: np.ndarray) -> np.ndarray:
    """(14,) float32 privileged state of a reference learner: the source object's pose, then the target
    frame's (the goal site or the target object; a single-object task's first object pose). The demos'
    `observation.environment_state` and the env's `environment_state` are both made here."""
    return (
        np.concatenate([np.asarray(object_pose), np.asarray(target_pose)])
        .astype(np.float32)
        .reshape(ENV_STATE_DIM)
    )


def maniskill_frame(
    raw_obs: dict,
    env,
    spec: ManiSkillTaskSpec,
    *,
    num_points: int = 512,
    first_object_pose: np.ndarray | None = None,
    episode_step: int | None = None,
    perception_camera: str | None = None,
    cloud: np.ndarray | None = None,
    privileged_state: bool = False,
) -> dict[str, Any]:
    """Processed frame of one ManiSkill3 observation (obs_mode="pointcloud", one CPU env).

    Args:
        raw_obs: The env's observation, batched torch (batch dim 1) or unbatched numpy.
        env: The ManiSkill env (wrapped or not) that produced it; object poses are read from it.
        spec: The task's spec (`tasks.TASKS[env_id]`).
        num_points: N, points in the processed cloud.
        first_object_pose: (7,) source-object pose at the episode's first frame, the target frame of a
            single-object task. None at the first frame: the current pose is used.
        episode_step: Elapsed control steps; None reads `env.unwrapped.elapsed_steps`.
        perception_camera: Also return this camera's RGB-D images (see `camera_images`).
        cloud: Use this (N, 6) cloud instead of making one (an env reusing its last cloud).
        privileged_state: Also return `environment_state` (14,) (`privileged_environment_state`), for
            reference learners such as LeRobot's `diffusion`; the affordtraj methods never read it.
    Returns:
        `pointcloud` (N, 6) [x y z r g b] (world metres, rgb in [0, 1]); `agent_pos` (S,)
        (`spec.state_names`); `object_pose` (7,), `target_pose` (7,) [x y z qw qx qy qz], qw >= 0;
        `object_center` (3,) (the source object's frame origin, its geometric centre for cubes and pegs);
        `episode_step` (1,). All float32. With `perception_camera=cam`: `pixels` {cam: (H, W, 3) uint8},
        `<cam>_depth` (H, W), `<cam>_segmentation` (H, W), `<cam>_intrinsics` (3, 3), `<cam>_cam_to_world`
        (4, 4).
    Raises:
        EmptyCloudError: no kept pixel, or no point left after the workspace crop.
        ValueError: on a non point-cloud observation, wrong batch sizes, or a single-object task past its
            first frame without `first_object_pose`.
    """
    if "pointcloud" not in raw_obs:
        raise ValueError(
            f"maniskill_frame: the observation has no 'pointcloud' entry (keys {sorted(raw_obs)}); "
            'make the env with obs_mode="pointcloud".'
        )
    if episode_step is None:
        episode_step = int(to_numpy(env.unwrapped.elapsed_steps, 0, "elapsed_steps"))
    pcd = raw_obs["pointcloud"]
    xyzw = to_numpy(pcd["xyzw"], 2, "pointcloud/xyzw")
    seg = to_numpy(pcd["segmentation"], 2, "pointcloud/segmentation")[:, 0]
    keep_ids = cloud_segmentation_ids(env, spec)
    # Select the kept actors first (a cheap integer test) so the float work runs on thousands of points,
    # not on every pixel; prepare_point_cloud applies the same filters again, so the result is unchanged.
    rows = np.flatnonzero(np.isin(seg, keep_ids) & (xyzw[:, 3] > 0.5))
    if cloud is not None:  # the caller's (an env reusing its previous cloud after an empty frame)
        pass
    elif rows.size == 0:
        raise EmptyCloudError(
            f"maniskill_frame: no camera pixel shows the segmentation ids {keep_ids} of {spec.cloud_actors} "
            "and the gripper; check the cameras and the spec's `cloud_actors`."
        )
    else:
        cloud = prepare_point_cloud(
            xyzw[rows, :3],
            to_numpy(pcd["rgb"], 2, "pointcloud/rgb")[rows],
            num_points,
            workspace_min=spec.workspace_min,
            workspace_max=spec.workspace_max,
            segmentation=seg[rows],
            keep_segmentation_ids=keep_ids,
            # The manipulated object is small next to the goal region and the gripper: reserve it points.
            segment_quota={source_segmentation_id(env, spec): int(num_points * SOURCE_POINT_FRACTION)},
        )
    object_pose = actor_pose(env, spec.source_actor)
    if spec.target_actor is not None:
        target_pose = actor_pose(env, spec.target_actor)
    elif first_object_pose is not None:
        target_pose = np.asarray(first_object_pose, dtype=np.float32).reshape(7)
    elif episode_step == 0:
        target_pose = object_pose.copy()
    else:
        raise ValueError(
            f"maniskill_frame: {spec.env_id} is single-object and this is step {episode_step}: pass "
            "`first_object_pose` (the `object_pose` of the episode's first frame)."
        )
    frame: dict[str, Any] = {
        FRAME_POINTCLOUD: cloud,
        FRAME_STATE: agent_state(raw_obs, spec),
        FRAME_OBJECT_POSE: object_pose,
        FRAME_TARGET_POSE: target_pose,
        FRAME_OBJECT_CENTER: object_pose[:3].copy(),
        FRAME_EPISODE_STEP: np.array([episode_step], dtype=np.float32),
    }
    if privileged_state:
        frame[FRAME_ENV_STATE] = privileged_environment_state(object_pose, target_pose)
    if perception_camera is not None:
        images = camera_images(raw_obs, env, perception_camera)
        frame[FRAME_PIXELS] = {perception_camera: images.pop("rgb")}
        for name, value in images.items():
            frame[f"{perception_camera}_{name}"] = value
    return frame
