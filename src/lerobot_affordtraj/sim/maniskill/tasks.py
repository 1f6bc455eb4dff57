"""ManiSkill3 task specifications: one `ManiSkillTaskSpec` per supported task (plain data, no simulator import).

Checked against mani-skill 3.0.1 (`mani_skill/envs/tasks/tabletop/*.py`):

| task | source object (seg id) | target frame | robot | control mode | eval steps |
|---|---|---|---|---|---|
| PickCube-v1 | `cube` (18) | `goal_site` (19, hidden from cameras) | panda | pd_ee_delta_pos | 100 |
| StackCube-v1 | `cubeA` (18) | `cubeB` (19) | panda | pd_ee_delta_pos | 200 |
| PegInsertionSide-v1 | `peg` (18) | `box` (19) | panda_wristcam | pd_ee_delta_pose | 300 |
| PlugCharger-v1 | `charger` (18) | `receptacle` (19) | panda_wristcam | pd_joint_pos | 300 |
| PushCube-v1 | `obj` (18) | first-frame pose of `obj` | panda | pd_ee_delta_pos | 100 |
| PokeCube-v1 | `cube` (18; `peg` 19 is the tool) | first-frame pose of `cube` | panda | pd_ee_delta_pos | 100 |

Choices and why:
* Target frame. Push and Poke put the goal at a fixed offset of the cube's start (+0.20 m resp. +0.10 m in
  x), so the object's first-frame pose is a complete target frame (single-object). PickCube's goal is
  random in 3-D and invisible to the cameras; a first-frame frame would hide it from the pose model, so
  the target frame is the goal site's pose (its position is also in the state as `goal_pos`). Stack, Peg
  and Plug are two-object tasks: the target object's current pose.
* Robot. `panda` has only the base camera (one render per step instead of two: ≈65 ms instead of
  ≈260 ms per step on llvmpipe); Pick, Stack, Push and Poke use it. PegInsertionSide and PlugCharger keep
  ManiSkill's `panda_wristcam` (base + hand camera, fused into one cloud): in PlugCharger the base camera
  sees only a few charger points, and in PegInsertionSide the arm moves right in front of the base
  camera — in motion-planned demos (seeds 12, 14, 15 of 0-17) link 7 fills the whole 256x256 view for
  several steps, so a base-camera cloud holds no peg, box or gripper point at all.
* Segmentation ids are resolved at run time from the actors and links themselves (`per_scene_id`), not
  hard-coded: they differ between robots (with `panda_wristcam`, 13 is `panda_rightfinger` and 14/15 are
  the camera mount, which must not enter the cloud). The ids in `expected_segmentation_ids` document
  what mani-skill 3.0.1 assigns (the tests check them).
* Control modes: end-effector deltas as ManiSkill's DP baseline (pd_ee_delta_pos for Pick, Push, Stack and
  Poke, pd_ee_delta_pose for PegInsertionSide), except PlugCharger, which keeps the motion planner's own
  pd_joint_pos (absolute joint targets, 7 joints + gripper). Its insertion leaves millimetres: of 21 planned
  demos (seeds 0-35) ManiSkill's conversion to pd_ee_delta_pose kept 11, and only 6 of those succeeded again
  when replayed open loop from the same seed (6/21 usable), while the planned pd_joint_pos actions replayed
  open loop succeed on 17/21.
* Step caps: ManiSkill's DP baseline evaluates StackCube at 100 steps, but ManiSkill's own motion-planned
  StackCube demos need up to ~125 (converted to pd_ee_delta_pos, 90-102 on seeds 0-1), so the cap is 200.
* Cameras are 256x256 (the cube gets ≈100 points instead of ≈25 at 128x128; same step time on llvmpipe).
"""

from dataclasses import dataclass, field

#: Gripper links kept in the point cloud (those the robot has; `panda_wristcam` has no finger pads).
GRIPPER_LINK_NAMES = (
    "panda_hand",
    "panda_hand_tcp",
    "panda_leftfinger",
    "panda_leftfinger_pad",
    "panda_rightfinger",
    "panda_rightfinger_pad",
)
QPOS_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8)) + ("panda_finger_joint1", "panda_finger_joint2")
TCP_POSE_NAMES = ("tcp_x", "tcp_y", "tcp_z", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz")
#: Action entry names per control mode this adapter supports (arm dims, then the gripper: -1 closes, +1 opens
#: for the delta modes; pd_joint_pos: absolute joint targets in rad and the gripper target).
ACTION_NAMES = {
    "pd_ee_delta_pos": ("dx", "dy", "dz", "gripper"),
    "pd_ee_delta_pose": ("dx", "dy", "dz", "drx", "dry", "drz", "gripper"),
    "pd_joint_pos": (*(f"joint_{i}" for i in range(1, 8)), "gripper"),
}
#: Action size per control mode.
ACTION_DIMS = {mode: len(names) for mode, names in ACTION_NAMES.items()}
#: Generous default crop box (m, world frame): the table top is z = 0, the robot base at x = -0.615.
WORKSPACE_MIN = (-0.45, -0.55, -0.01)
WORKSPACE_MAX = (0.55, 0.55, 0.60)


@dataclass(frozen=True)
class ManiSkillTaskSpec:
    """How one ManiSkill3 task is run and observed.

    Args:
        env_id: ManiSkill gym id.
        description: Plain-English task string (`task_description`, the dataset's `task`).
        control_mode: ManiSkill controller (a key of `ACTION_DIMS`).
        robot_uids: ManiSkill robot ("panda": base camera only; "panda_wristcam": base + hand camera).
        max_episode_steps: Evaluation step cap (control steps at 20 Hz).
        source_actor: Attribute of the unwrapped env holding the manipulated object (its pose is
            `object_pose`).
        target_actor: Attribute of the target object whose current pose is `target_pose`; None for a
            single-object task (target frame = the source object's pose at the episode's first frame).
        cloud_actors: Env attributes of the actors kept in the point cloud (with the gripper links).
        expected_segmentation_ids: Documentation of mani-skill 3.0.1's ids of the cloud actors.
        extra_state_keys: Keys of `obs["extra"]` appended to the state after qpos and the TCP pose.
        extra_state_names: Names of those entries, in order.
        camera_size: Width and height of every camera, pixels.
        workspace_min, workspace_max: (3,) corners of the point-cloud crop box, world frame, metres.
        render_camera: Camera whose RGB image `render()` returns and perception uses by default.
    """

    env_id: str
    description: str
    control_mode: str
    robot_uids: str
    max_episode_steps: int
    source_actor: str
    target_actor: str | None
    cloud_actors: tuple[str, ...]
    expected_segmentation_ids: dict[str, int]
    extra_state_keys: tuple[str, ...] = ()
    extra_state_names: tuple[str, ...] = ()
    camera_size: int = 256
    workspace_min: tuple[float, float, float] = WORKSPACE_MIN
    workspace_max: tuple[float, float, float] = WORKSPACE_MAX
    render_camera: str = "base_camera"
    gripper_links: tuple[str, ...] = field(default=GRIPPER_LINK_NAMES)

    def __post_init__(self):
        if self.control_mode not in ACTION_DIMS:
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}).control_mode={self.control_mode!r} is not supported; "
                f"use one of {sorted(ACTION_DIMS)}."
            )
        if bool(self.extra_state_keys) != bool(self.extra_state_names):
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}): give `extra_state_names` for every entry of "
                f"`extra_state_keys` {self.extra_state_keys} (or neither)."
            )

    @property
    def single_object(self) -> bool:
        """True when the target frame is the source object's first-frame pose."""
        return self.target_actor is None

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the `agent_pos` entries: qpos (9), TCP pose (7), then the task's extras."""
        return QPOS_NAMES + TCP_POSE_NAMES + self.extra_state_names

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    def action_dim(self, control_mode: str | None = None) -> int:
        """Action size for `control_mode` (default: the spec's)."""
        mode = control_mode or self.control_mode
        if mode not in ACTION_DIMS:
            raise ValueError(f"control_mode={mode!r} is not supported; use one of {sorted(ACTION_DIMS)}.")
        return ACTION_DIMS[mode]

    def action_names(self, control_mode: str | None = None) -> list[str]:
        """Names of the action entries for `control_mode` (default: the spec's)."""
        self.action_dim(control_mode)  # validates the mode
        return list(ACTION_NAMES[control_mode or self.control_mode])


TASKS: dict[str, ManiSkillTaskSpec] = {
    spec.env_id: spec
    for spec in (
        ManiSkillTaskSpec(
            env_id="PickCube-v1",
            description="Pick up the red cube and move it to the goal position.",
            control_mode="pd_ee_delta_pos",
            robot_uids="panda",
            max_episode_steps=100,
            source_actor="cube",
            target_actor="goal_site",
            cloud_actors=("cube",),
            expected_segmentation_ids={"cube": 18, "goal_site": 19},
            extra_state_keys=("goal_pos",),
            extra_state_names=("goal_x", "goal_y", "goal_z"),
        ),
        ManiSkillTaskSpec(
            env_id="StackCube-v1",
            description="Pick up the red cube and stack it on top of the green cube.",
            control_mode="pd_ee_delta_pos",
            robot_uids="panda",
            max_episode_steps=200,
            source_actor="cubeA",
            target_actor="cubeB",
            cloud_actors=("cubeA", "cubeB"),
            expected_segmentation_ids={"cubeA": 18, "cubeB": 19},
        ),
        ManiSkillTaskSpec(
            env_id="PegInsertionSide-v1",
            description="Insert the orange end of the peg sideways into the hole of the box.",
            control_mode="pd_ee_delta_pose",
            robot_uids="panda_wristcam",
            max_episode_steps=300,
            source_actor="peg",
            target_actor="box",
            cloud_actors=("peg", "box"),
            expected_segmentation_ids={"peg": 18, "box": 19},
        ),
        ManiSkillTaskSpec(
            env_id="PlugCharger-v1",
            description="Pick up the charger and plug it into the receptacle.",
            control_mode="pd_joint_pos",
            robot_uids="panda_wristcam",
            max_episode_steps=300,
            source_actor="charger",
            target_actor="receptacle",
            cloud_actors=("charger", "receptacle"),
            expected_segmentation_ids={"charger": 18, "receptacle": 19},
        ),
        ManiSkillTaskSpec(
            env_id="PushCube-v1",
            description="Push the cube into the red and white goal region.",
            control_mode="pd_ee_delta_pos",
            robot_uids="panda",
            max_episode_steps=100,
            source_actor="obj",
            target_actor=None,
            cloud_actors=("obj", "goal_region"),
            expected_segmentation_ids={"obj": 18, "goal_region": 19},
        ),
        ManiSkillTaskSpec(
            env_id="PokeCube-v1",
            description="Grasp the peg and poke the cube with it into the red and white goal region.",
            control_mode="pd_ee_delta_pos",
            robot_uids="panda",
            max_episode_steps=100,
            source_actor="cube",
            target_actor=None,
            cloud_actors=("cube", "peg", "goal_region"),
            expected_segmentation_ids={"cube": 18, "peg": 19, "goal_region": 20},
        ),
    )
}


# Keys of the processed frame (`observation.maniskill_frame`), without LeRobot's `observation.` prefix.
FRAME_POINTCLOUD = "pointcloud"
FRAME_STATE = "agent_pos"  # LeRobot's `preprocess_observation` maps it to `observation.state`
FRAME_OBJECT_POSE = "object_pose"
FRAME_TARGET_POSE = "target_pose"
FRAME_OBJECT_CENTER = "object_center"
FRAME_EPISODE_STEP = "episode_step"
FRAME_PIXELS = "pixels"  # {camera: (H, W, 3) uint8}, mapped to `observation.images.<camera>`


def frame_shapes(spec: ManiSkillTaskSpec, num_points: int) -> dict[str, tuple[int, ...]]:
    """Shapes of the float32 arrays of a processed frame (perception keys excluded)."""
    return {
        FRAME_POINTCLOUD: (num_points, 6),
        FRAME_STATE: (spec.state_dim,),
        FRAME_OBJECT_POSE: (7,),
        FRAME_TARGET_POSE: (7,),
        FRAME_OBJECT_CENTER: (3,),
        FRAME_EPISODE_STEP: (1,),
    }


def perception_shapes(camera: str, camera_size: int) -> dict[str, tuple[int, ...]]:
    """Shapes of the perception arrays of `camera` (all float32 except the uint8 `pixels` image)."""
    h = w = camera_size
    return {
        f"{FRAME_PIXELS}/{camera}": (h, w, 3),
        f"{camera}_depth": (h, w),
        f"{camera}_segmentation": (h, w),
        f"{camera}_intrinsics": (3, 3),
        f"{camera}_cam_to_world": (4, 4),
    }


def get_task_spec(task: str) -> ManiSkillTaskSpec:
    """The spec of `task` (a ManiSkill env id); ValueError listing the supported ones otherwise."""
    if task not in TASKS:
        raise ValueError(f"Unknown ManiSkill task {task!r}: `task` must be one of {sorted(TASKS)}.")
    return TASKS[task]
