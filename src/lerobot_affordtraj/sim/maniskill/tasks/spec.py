"""`ManiSkillTaskSpec`: how one ManiSkill3 task is run, observed, labelled and demonstrated (plain data, no
simulator import), and the keys and shapes of the processed frame every task produces.

One task = one file next to this one (`pick_cube.py`, ...) defining `SPEC`; `tasks/__init__.py` collects
them. Why each task is set up the way it is (robots, cameras, control modes, step caps):
`docs/design/maniskill_tasks.md`.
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
#: Contact events and the point that touches the object at each ("poke": the head of `tool_actor`).
CONTACT_EVENTS = {"grasp": "left finger pad", "push": "TCP", "poke": "tool head"}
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
        gripper_links: Robot links kept in the point cloud.
        contact_event: When the contact label is taken (`CONTACT_EVENTS`): "grasp" (the first step the
            gripper closes), "push" or "poke" (the first step the object has moved 2 mm).
        tool_actor: "poke" only: the env attribute of the tool whose head (+x, `<tool_actor>_half_length`
            from its centre) touches the object.
        paper_demo_count: Demonstrations the paper trains with.
        scripted_solution: The scripted demonstrator (a `solutions.scripted.ScriptedSolution` subclass), or
            None when ManiSkill's motion planner demonstrates the task.
        planner_yield: Motion-planned tasks: expected fraction of successful plans that end as recorded
            demos (conversion, then the open-loop replay), used to size the plan.
        table_order: Position in the paper's table (tables and `--task=all` follow it).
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
    contact_event: str = "grasp"
    tool_actor: str | None = None
    paper_demo_count: int = 30
    scripted_solution: type | None = None
    planner_yield: float | None = None
    table_order: int = 99

    def __post_init__(self):
        if self.control_mode not in ACTION_DIMS:
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}).control_mode={self.control_mode!r} is not supported; "
                f"use one of {sorted(ACTION_DIMS)}."
            )
        if self.contact_event not in CONTACT_EVENTS:
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}).contact_event={self.contact_event!r}: "
                f"use one of {sorted(CONTACT_EVENTS)}."
            )
        if (self.contact_event == "poke") != (self.tool_actor is not None):
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}): a tool_actor is needed by, and only by, 'poke'."
            )
        if (self.scripted_solution is None) == (self.planner_yield is None):
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}): give exactly one demonstrator, a scripted_solution or "
                "a planner_yield (ManiSkill's motion planner)."
            )
        if bool(self.extra_state_keys) != bool(self.extra_state_names):
            raise ValueError(
                f"ManiSkillTaskSpec({self.env_id}): give `extra_state_names` for every entry of "
                f"`extra_state_keys` {self.extra_state_keys} (or neither)."
            )

    @property
    def demonstrator(self) -> str:
        """ "scripted" or "planned" (ManiSkill's motion-planning solution)."""
        return "scripted" if self.scripted_solution is not None else "planned"

    @property
    def contact_tool(self) -> str:
        """What touches the object at the contact event (the label is the object surface point nearest it)."""
        return f"{self.tool_actor} head" if self.tool_actor else CONTACT_EVENTS[self.contact_event]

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


# Keys of the processed frame (`observation.maniskill_frame`), without LeRobot's `observation.` prefix.
FRAME_POINTCLOUD = "pointcloud"
FRAME_STATE = "agent_pos"  # LeRobot's `preprocess_observation` maps it to `observation.state`
FRAME_OBJECT_POSE = "object_pose"
FRAME_TARGET_POSE = "target_pose"
FRAME_OBJECT_CENTER = "object_center"
FRAME_EPISODE_STEP = "episode_step"
FRAME_PIXELS = "pixels"  # {camera: (H, W, 3) uint8}, mapped to `observation.images.<camera>`
#: (14,) object pose then target pose: privileged state, only with `privileged_state` (reference learners).
FRAME_ENV_STATE = "environment_state"  # LeRobot maps it to `observation.environment_state`
ENV_STATE_DIM = 2 * 7


def frame_shapes(
    spec: ManiSkillTaskSpec, num_points: int, privileged_state: bool = False
) -> dict[str, tuple[int, ...]]:
    """Shapes of the float32 arrays of a processed frame (perception keys excluded)."""
    shapes = {
        FRAME_POINTCLOUD: (num_points, 6),
        FRAME_STATE: (spec.state_dim,),
        FRAME_OBJECT_POSE: (7,),
        FRAME_TARGET_POSE: (7,),
        FRAME_OBJECT_CENTER: (3,),
        FRAME_EPISODE_STEP: (1,),
    }
    if privileged_state:
        shapes[FRAME_ENV_STATE] = (ENV_STATE_DIM,)
    return shapes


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
