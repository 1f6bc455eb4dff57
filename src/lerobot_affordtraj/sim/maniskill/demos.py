"""ManiSkill3 demonstrations -> LeRobotDataset v3 (point clouds, poses, contact labels) + a memory dataset.

Two demonstrators, both run in the evaluation control mode with point-cloud observations:

* PickCube, PushCube, PokeCube: the scripted end-effector solutions (`solutions/scripted.py`) run directly
  in the env, so planning and recording are one step; failed seeds are reported.
* StackCube, PegInsertionSide, PlugCharger: ManiSkill's own motion-planning solutions, converted to the
  control mode by ManiSkill's replay tool and replayed open loop here (`solutions/planned.py`); planner,
  conversion and recording losses are each reported by seed. Their files stay in `<root>_planner/`.

Observations are `observation.maniskill_frame` — the function the eval env uses — so training and
evaluation see identical processed observations.

Per frame: `observation.pointcloud` (N, 6), `observation.state` (spec.state_names), `observation.object_pose`,
`observation.initial_object_pose` (the first frame's), `observation.target_pose` (7,),
`observation.object_center` (3,), `observation.contact_point` (3,), `observation.object_pose_trajectory`
(H, 7) and `observation.affordance_trajectory` (H, 3) (the next H poses / contact points; the last pose
repeats past the episode end), `action`. fps = 20 (ManiSkill's control frequency).

Contact label (per task, the spec's `contact_event`, `contact_step`, `tool_point`): the point of the object's
surface where the demonstrator first touches it. At the contact step — "grasp" tasks (PickCube, StackCube,
PegInsertionSide, PlugCharger): the first step the gripper closes; "push" (PushCube) and "poke" (PokeCube):
the first step the object has moved 2 mm — the touching point is taken (grasp: the left finger's pad, i.e. the
TCP moved along the fingers' closing axis by the left finger's opening; push: the TCP; poke: the head of the
spec's `tool_actor`) and replaced by the nearest point of the object's collision mesh (in the object frame,
`affordance.labels.nearest_surface_point`). That surface point is carried with the object through the whole
episode, so every frame's label is the same object-fixed point on the object's surface (a grasp label is the
face the left pad closes on, not the cube's centre).

Next to the dataset, `<root>_memory` holds one frame per demo (the first) with the RGB-D camera
(`observation.images.<cam>`, its depth as LeRobot stores depth — `observation.images.<cam>_depth`, uint16
mm —, `<cam>_segmentation`, `<cam>_intrinsics`, `<cam>_cam_to_world`), the contact label and the pose: the
input of `affordtraj-build-memory`. `meta/affordtraj_demos.json` records the task spec, demo seeds (evaluation
must use disjoint ones), camera parameters and the report.
"""

import json
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ...affordance.labels import from_object_frame, label_frames, memory_frame, object_fixed_contacts
from ...constants import OBS_CONTACT_POINT, OBS_ENV_STATE, OBS_OBJECT_POSE, OBS_TARGET_POSE
from ...dataset_features import affordtraj_features, memory_features
from ...geometry.camera import depth_to_millimetres
from ...progress import progress, quiet_dataset_writes
from .observation import privileged_environment_state
from .tasks import get_task_spec

logger = logging.getLogger(__name__)

#: Object displacement (m) that marks the contact step of push / poke tasks.
MOVED = 0.002


class NoContactError(ValueError):
    """A successful demo in which the contact event never happens (e.g. the goal was reached untouched)."""


@dataclass
class DemoReport:
    """What demo generation did for one task."""

    task: str
    requested: int
    succeeded: int = 0
    attempted: int = 0
    failed_seeds: list[int] = field(default_factory=list)
    #: Seeds whose demo succeeded without the contact event (no label possible): reported, not recorded.
    no_contact_seeds: list[int] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    mean_length: float = 0.0
    seconds_per_episode: float = 0.0
    seconds_writing: float = 0.0
    max_length: int = 0
    demonstrator: str = "scripted"
    #: Motion-planning tasks: planner and conversion results (`PlannedDemos.summary()`) and seconds.
    planner: dict | None = None


def tool_point(env, frame: dict, spec) -> np.ndarray:
    """The demonstrator's touching point this step (module docstring): the left finger pad, the TCP, or
    the head of the spec's tool, (3,) world metres."""
    base = env.maniskill_env
    if spec.contact_event == "poke":
        tool = getattr(base, spec.tool_actor)
        pose = np.asarray(tool.pose.raw_pose.detach().cpu().numpy()).reshape(7)
        return from_object_frame(pose, np.array([getattr(base, f"{spec.tool_actor}_half_length"), 0.0, 0.0]))
    names = list(spec.state_names)
    i = names.index("tcp_x")
    tcp = np.asarray(frame["agent_pos"][i : i + 3], np.float64)
    if spec.contact_event != "grasp":
        return tcp
    finger = base.agent.finger1_link.pose.to_transformation_matrix().detach().cpu().numpy().reshape(4, 4)
    closing_axis = finger[:3, 1]  # the left finger opens along its link's +y
    return tcp + float(np.dot(finger[:3, 3] - tcp, closing_axis)) * closing_axis


def object_surface(env, spec) -> np.ndarray:
    """(F, 3, 3) triangles of the manipulated object's collision mesh in its own frame (metres).

    Read after every reset: PegInsertionSide draws the peg's size per episode (and merges the per-episode
    pegs into one actor, whose mesh ManiSkill's `get_collision_meshes` refuses: the single scene's entity
    is read directly then).
    """
    actor = getattr(env.maniskill_env, spec.source_actor)
    if getattr(actor, "merged", False):
        from mani_skill.utils.geometry.trimesh_utils import get_component_meshes, merge_meshes
        from sapien import physx

        entity = actor._objs[0]  # one scene per env here (num_envs=1)
        parts = [
            merge_meshes(get_component_meshes(c))
            for c in entity.components
            if isinstance(c, physx.PhysxRigidBaseComponent)
        ]
        mesh = merge_meshes([m for m in parts if m is not None])
    else:
        mesh = actor.get_first_collision_mesh(to_world_frame=False)
    if mesh is None or len(mesh.faces) == 0:
        raise ValueError(
            f"{spec.env_id}: `{spec.source_actor}` has no collision mesh to put the contact label on."
        )
    return np.asarray(mesh.triangles, dtype=np.float64)


def contact_step(task: str, actions: np.ndarray, poses: np.ndarray) -> int:
    """Index of the contact event (module docstring), or -1 when it never happens."""
    if get_task_spec(task).contact_event == "grasp":
        closing = np.flatnonzero(actions[:, -1] < 0)
        return int(closing[0]) if closing.size else -1
    moved = np.flatnonzero(np.linalg.norm(poses[:, :3] - poses[0, :3], axis=1) > MOVED)
    return int(moved[0]) if moved.size else -1


def record_episode(env, solution, seed: int, max_steps: int) -> dict | None:
    """Run one demo; return its frames, actions, tool points and object surface, or None if it failed.

    A demo that the observation function cannot process (e.g. every task pixel occluded: `maniskill_frame`
    raises ValueError) fails with its reason logged; the run goes on with the next seed.
    """
    frame, _ = env.reset(seed=seed)
    solution.reset(env)
    surface = object_surface(env, env.task_spec)
    frames, actions, tools = [], [], []
    for step in range(max_steps):
        action = solution.act(env)
        frames.append(frame)
        actions.append(action)
        tools.append(tool_point(env, frame, env.task_spec))
        try:
            frame, _, terminated, truncated, info = env.step(action)
        except ValueError as err:
            logger.warning(
                "%s seed %d: step %d cannot be observed (%s); the demo fails", env.task, seed, step, err
            )
            return None
        if info["is_success"]:
            return {
                "frames": frames,
                "actions": np.stack(actions),
                "tools": np.stack(tools),
                "surface": surface,
            }
        if terminated or truncated:
            break
    return None


def label_episode(task: str, episode: dict, horizon: int, privileged_state: bool = False) -> list[dict]:
    """Dataset frames of one successful demo: observations + contact label + future poses/contacts (and the
    privileged `observation.environment_state` with `privileged_state`)."""
    frames, actions = episode["frames"], episode["actions"]
    poses = np.stack([f["object_pose"] for f in frames]).astype(np.float64)
    k = contact_step(task, actions, poses)
    if k < 0:
        raise NoContactError(f"{task}: the demo has no contact event ({get_task_spec(task).contact_event}).")
    contacts = object_fixed_contacts(poses, episode["tools"][k], k, surface=episode.get("surface"))
    labelled = label_frames(
        [f["pointcloud"] for f in frames],
        [f["agent_pos"] for f in frames],
        poses,
        [f["object_center"] for f in frames],
        actions,
        contacts,
        horizon,
        target_poses=[f["target_pose"] for f in frames],
    )
    if privileged_state:
        for row in labelled:
            row[OBS_ENV_STATE] = privileged_environment_state(row[OBS_OBJECT_POSE], row[OBS_TARGET_POSE])
    return labelled


def demo_candidates(
    task: str, num_demos: int, seed: int, max_attempts: int, root: Path, report: "DemoReport"
):
    """The demonstrator of `task`: `(env step cap, iterator of (seed, solution,
    step budget))` (module docstring)."""
    from .solutions.planned import ReplaySolution, plan_and_convert

    spec = get_task_spec(task)
    if spec.demonstrator == "scripted":
        solution = spec.scripted_solution()
        cap = spec.max_episode_steps
        return cap, ((s, solution, cap) for s in range(seed, seed + max_attempts))
    if spec.demonstrator == "planned":
        if seed < 0:
            raise ValueError(f"{task}: seed must be >= 0; got seed={seed}.")
        t0 = time.perf_counter()
        # ManiSkill's planner always starts at seed 0: plan past `seed`, record only seeds >= seed (a later
        # split of the same pool, e.g. held-out demos beside the training ones, which start at 0).
        num_plans = seed + min(int(np.ceil(num_demos / spec.planner_yield)) + 2, max_attempts)
        if seed:
            logger.warning(
                "%s: ManiSkill's planner starts at seed 0, so it plans %d seeds to record seeds >= %d "
                "(about 0.5-2.6 s per seed)",
                task,
                num_plans,
                seed,
            )
        planned = plan_and_convert(task, num_plans, Path(f"{root}_planner"), spec.control_mode)
        report.demonstrator = "motion planning (ManiSkill)"
        report.planner = {**planned.summary(), "seconds_plan_and_convert": time.perf_counter() - t0}
        actions = {s: a for s, a in planned.actions.items() if s >= seed}
        logger.info(
            "%s: planner %s, conversion %s", task, report.planner["planner"], report.planner["conversion"]
        )
        cap = max([spec.max_episode_steps, *(len(a) for a in actions.values())])
        return cap, ((s, ReplaySolution(a), len(a)) for s, a in sorted(actions.items()))
    raise AssertionError(f"{task}: unknown demonstrator {spec.demonstrator!r}")  # the spec validates it


def generate_demos(
    task: str,
    root: str | Path,
    num_demos: int | None = None,
    seed: int = 0,
    num_points: int = 512,
    horizon: int = 4,
    max_attempts: int | None = None,
    repo_id: str | None = None,
    privileged_state: bool = False,
) -> DemoReport:
    """Write `<root>` (the demo dataset) and `<root>_memory` for `task`; return the report.

    Scripted tasks: seeds seed, seed + 1, ... are tried until `num_demos` succeed (at most `max_attempts`,
    default 2 x num_demos). Planned tasks: ManiSkill plans seeds 0, 1, ... until enough plans with seed >=
    `seed` succeed to expect `num_demos` after conversion and replay (the spec's `planner_yield`; at most
    `max_attempts` of them); those are recorded in turn and earlier seeds are not. Failed seeds are
    reported, never silently replaced. `privileged_state` adds `observation.environment_state` (the object's
    and the target frame's poses) for a reference learner such as LeRobot's `diffusion`.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from .env import ManiSkillEnv

    spec = get_task_spec(task)  # ValueError naming the known tasks
    root, memory_root = Path(root), Path(f"{root}_memory")
    for path in (root, memory_root, Path(f"{root}_planner")):
        if path.exists():
            raise FileExistsError(f"{path} exists; demo generation never writes into an existing directory.")
    num_demos = num_demos or spec.paper_demo_count
    max_attempts = max_attempts or 2 * num_demos
    report, lengths, t_run, t_write = DemoReport(task, num_demos), [], 0.0, 0.0
    step_cap, candidates = demo_candidates(task, num_demos, seed, max_attempts, root, report)
    env = ManiSkillEnv(
        task, num_points=num_points, perception=True, max_episode_steps=step_cap, empty_cloud="error"
    )
    spec, camera = env.task_spec, env.perception_camera
    repo_id = repo_id or f"local/{task.split('-')[0].lower()}"
    dataset = LeRobotDataset.create(
        repo_id=repo_id,
        fps=20,
        features=affordtraj_features(
            num_points,
            list(spec.state_names),
            spec.action_names(env.control_mode),
            horizon,
            privileged_state=privileged_state,
        ),
        root=root,
        robot_type=f"maniskill_{spec.robot_uids}",
        use_videos=False,
    )
    memory = LeRobotDataset.create(
        repo_id=f"{repo_id}_memory",
        fps=20,
        features=memory_features(camera, env.camera_size, env.camera_size),
        root=memory_root,
        robot_type=f"maniskill_{spec.robot_uids}",
        use_videos=False,
    )
    with progress(total=num_demos, desc=f"{task} demos", unit="demo") as bar, quiet_dataset_writes():
        for s, solution, max_steps in candidates:
            if report.succeeded >= num_demos:
                break
            t0 = time.perf_counter()
            episode = record_episode(env, solution, s, max_steps)
            t_run += time.perf_counter() - t0
            report.attempted += 1
            frames = None
            if episode is not None:
                try:
                    frames = label_episode(task, episode, horizon, privileged_state)
                except NoContactError as err:
                    report.no_contact_seeds.append(s)
                    logger.warning("%s (seed %d); the demo is not in the dataset", err, s)
            if episode is None:
                report.failed_seeds.append(s)
                logger.warning("%s: demo with seed %d failed; it is not in the dataset", task, s)
            elif frames is not None:
                t0 = time.perf_counter()
                for frame in frames:
                    dataset.add_frame({**frame, "task": spec.description})
                dataset.save_episode()
                first = episode["frames"][0]
                memory.add_frame(
                    memory_frame(
                        camera,
                        first["pixels"][camera],
                        depth_to_millimetres(first[f"{camera}_depth"]),
                        first[f"{camera}_segmentation"],
                        first[f"{camera}_intrinsics"],
                        first[f"{camera}_cam_to_world"],
                        frames[0][OBS_CONTACT_POINT],
                        frames[0][OBS_OBJECT_POSE],
                        spec.description,
                    )
                )
                memory.save_episode()
                t_write += time.perf_counter() - t0
                report.succeeded += 1
                report.seeds.append(s)
                lengths.append(len(frames))
                bar.update(1)
    source_id = int(getattr(env.maniskill_env, spec.source_actor).per_scene_id.reshape(-1)[0])
    env.close()
    dataset.finalize()
    memory.finalize()
    report.mean_length = float(np.mean(lengths)) if lengths else 0.0
    report.seconds_per_episode = t_run / max(report.attempted, 1)
    report.seconds_writing = t_write / max(report.succeeded, 1)
    report.max_length = int(max(lengths)) if lengths else 0
    meta = {
        "task": task,
        "description": spec.description,
        "control_mode": env.control_mode,
        "num_points": num_points,
        "horizon": horizon,
        "camera": camera,
        "camera_size": env.camera_size,
        "source_segmentation_id": source_id,
        "contact_event": spec.contact_event,
        "contact_label": f"object surface point nearest the {spec.contact_tool} at the contact step",
        "demo_seeds": report.seeds,
        "failed_seeds": report.failed_seeds,
        "report": asdict(report),
        "note": "evaluate on seeds disjoint from demo_seeds and failed_seeds (lerobot-eval --seed=10000)",
    }
    for path in (root, memory_root):
        (path / "meta" / "affordtraj_demos.json").write_text(json.dumps(meta, indent=2))
    if report.succeeded < num_demos:
        logger.warning(
            "%s: only %d of %d demos succeeded in %d attempts",
            task,
            report.succeeded,
            num_demos,
            report.attempted,
        )
    return report
