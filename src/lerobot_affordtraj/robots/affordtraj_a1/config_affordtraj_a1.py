"""`--robot.type=affordtraj_a1`: the Galaxea A1 arm, driven through the Galaxea "A1 Runtime" service.

The A1 Runtime (a separate, supervised ROS process, not on PyPI) owns the arm; this follower talks to it
over gRPC on a local unix socket with the wire contract of `galaxea-a1-runtime-protocol`. The published
plugin `lerobot_robot_galaxea_a1` registers `galaxea_a1` (hence this type name) with feature names that
`lerobot-rollout` drops; this one follows the project's names (below) and clamps instead of rejecting.

Light on purpose (every LeRobot CLI imports it through the plugin): gRPC and the protocol stubs are
imported only when an `AffordTrajA1` is built.

Feature names (shared with the other followers):
    joint_1.pos … joint_6.pos   joint positions, radians (absolute targets in actions).
    gripper.pos                 normalised jaw opening: 0 = open (`gripper_open_mm`) … 1 = closed
                                (`gripper_closed_mm`), linear in the stroke, clipped to [0, 1] when observed.
    tcp_x.pos … tcp_qz.pos      TCP pose in the robot base frame, metres + unit quaternion wxyz (qw >= 0);
                                observation only, and only when `tcp_pose_names` says where the runtime
                                reports it.
"""

import math
from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots.config import RobotConfig

from ..common import GRIPPER_NAME, JOINT_NAMES, TCP_POSE_NAMES

ROBOT_TYPE = "affordtraj_a1"

#: Action vector order: the six joints, then the gripper (names: `robots.common`).
ACTION_NAMES = (*JOINT_NAMES, GRIPPER_NAME)

#: A1 joint limits (rad) of the runtime's system contract (`configs/system/a1.toml`, `[joint_safety]`).
A1_JOINT_LOWER = (-2.8798, -0.1, -3.3161, -2.8798, -1.6581, -2.8798)
A1_JOINT_UPPER = (2.8798, 3.2289, 0.0, 2.8798, 1.6581, 2.8798)

#: Longest unix socket path (`sun_path` is 108 bytes with its NUL).
MAX_UNIX_SOCKET_PATH = 107


def _check_positive(name: str, value: float, allow_inf: bool = False) -> None:
    value = float(value)
    if math.isnan(value) or value <= 0 or (math.isinf(value) and not allow_inf):
        raise ValueError(f"affordtraj_a1: `{name}` must be a finite number > 0, got {value}.")


def _check_feature_name(field_name: str, name: str) -> None:
    if not isinstance(name, str) or not name or name.strip() != name or any(c.isspace() for c in name):
        raise ValueError(
            f"affordtraj_a1: `{field_name}` entries must be runtime feature names without spaces, "
            f"got {name!r}."
        )


@RobotConfig.register_subclass(ROBOT_TYPE)
@dataclass
class AffordTrajA1Config(RobotConfig):
    """Galaxea A1 follower over the A1 Runtime's gRPC service.

    Args:
        endpoint: The runtime's gRPC address, `unix:///absolute/path.sock` (its `[robot_service] endpoint`).
        connect_timeout_s: Deadline (s) of `Describe` / `Open` and of the first `Command` of each command
            session: the runtime stages a hold of the current joints then, which takes longer than a
            steady command.
        rpc_timeout_s: Deadline (s) of every `Observe`, `Command`, `Heartbeat` and `Close` during control.
            A missed deadline holds the arm and raises `ConnectionError`.
        heartbeat_period_s: Period (s) of the observation session's heartbeats, which keep it alive while
            nothing is observed (e.g. while `lerobot-record` saves an episode). Capped at a third of the
            runtime's session lease.
        client_name: Name this client gives the runtime (its logs), no spaces.
        renew_idle_command_session: The runtime closes a command session that received no `Command` for its
            `command_timeout_ms` (0.75 s on the stock runtime) and holds the arm; this happens between
            episodes. True: the next `send_action` opens a new command session (logged) and goes on from
            the measured position; False: it raises `ConnectionError`.
        joint_lower_limits: (6,) lower joint limits, rad. Intersected with the runtime manifest's limits.
        joint_upper_limits: (6,) upper joint limits, rad. Intersected with the runtime manifest's limits.
        max_joint_step_rad: (6,) largest change of each joint target per `send_action` relative to the
            measured position, rad (0.1 rad at 30 Hz is 3 rad/s).
        max_gripper_step: Largest change of `gripper.pos` per `send_action` relative to the measured
            opening; 1.0 disables the cap, which a position-controlled gripper needs to squeeze an object
            (its measured opening stalls at the object while the target goes on to closed).
        gripper_open_mm: Jaw opening (mm) that `gripper.pos` = 0 means (fully open). 104 mm matches the
            runtime's stroke range; a G1 gripper's specification says 60 mm.
        gripper_closed_mm: Jaw opening (mm) that `gripper.pos` = 1 means (closed).
        runtime_gripper_stroke_mm: (2,) stroke range [min, max] mm that the runtime's `gripper_normalized`
            0..1 spans (its `[gripper] stroke_min_mm`, `stroke_max_mm`; 0 mm is closed jaws).
            `gripper_open_mm` and `gripper_closed_mm` must lie inside it.
        tcp_pose_names: None when the runtime does not report the TCP pose (the stock runtime does not),
            else the 7 runtime observation names of [x y z qw qx qy qz] in the robot base frame (position
            unit `m` or `mm` as the manifest declares). They become `tcp_x.pos` … `tcp_qz.pos`; `connect`
            fails if the runtime lacks them.
        cameras: Cameras by name (`<name>` (H, W, 3) uint8 and, with a `use_depth` camera, `<name>_depth`
            (H, W, 1) uint16).
        camera_records_root: The `--dataset.root` of the recording: at connect the RGB-D cameras'
            calibration (intrinsics, depth scale, extrinsics) is written to its `meta/affordtraj_cameras.json`
            (`cameras.records`), so it travels with the dataset; None writes nothing.
    """

    endpoint: str = "unix:///tmp/galaxea-a1-runtime/robot-service.sock"
    connect_timeout_s: float = 5.0
    rpc_timeout_s: float = 0.5
    heartbeat_period_s: float = 0.25
    client_name: str = "lerobot-affordtraj-a1"
    renew_idle_command_session: bool = True

    # Limits and safety
    joint_lower_limits: list[float] = field(default_factory=lambda: list(A1_JOINT_LOWER))
    joint_upper_limits: list[float] = field(default_factory=lambda: list(A1_JOINT_UPPER))
    max_joint_step_rad: list[float] = field(default_factory=lambda: [0.1] * 6)
    max_gripper_step: float = 1.0

    # Gripper units
    gripper_open_mm: float = 104.0
    gripper_closed_mm: float = 0.0
    runtime_gripper_stroke_mm: list[float] = field(default_factory=lambda: [0.0, 104.0])

    tcp_pose_names: list[str] | None = None
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    camera_records_root: str | None = None

    def __post_init__(self):
        super().__post_init__()
        self._check_endpoint()
        for name in ("connect_timeout_s", "rpc_timeout_s", "heartbeat_period_s"):
            _check_positive(name, getattr(self, name))
        _check_feature_name("client_name", self.client_name)

        for name in ("joint_lower_limits", "joint_upper_limits", "max_joint_step_rad"):
            values = getattr(self, name)
            if len(values) != len(JOINT_NAMES):
                raise ValueError(
                    f"affordtraj_a1: `{name}` needs {len(JOINT_NAMES)} values (joint_1 … joint_6), "
                    f"got {len(values)}: {list(values)}."
                )
        for i, (lo, hi) in enumerate(zip(self.joint_lower_limits, self.joint_upper_limits, strict=True)):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(
                    f"affordtraj_a1: joint_{i + 1} limits need finite lower < upper, got "
                    f"joint_lower_limits[{i}]={lo}, joint_upper_limits[{i}]={hi}."
                )
        for i, step in enumerate(self.max_joint_step_rad):
            _check_positive(f"max_joint_step_rad[{i}]", step, allow_inf=True)
        _check_positive("max_gripper_step", self.max_gripper_step, allow_inf=True)

        if len(self.runtime_gripper_stroke_mm) != 2:
            raise ValueError(
                "affordtraj_a1: `runtime_gripper_stroke_mm` is [min, max] mm, "
                f"got {list(self.runtime_gripper_stroke_mm)}."
            )
        lo_mm, hi_mm = (float(v) for v in self.runtime_gripper_stroke_mm)
        if not (math.isfinite(lo_mm) and math.isfinite(hi_mm) and lo_mm < hi_mm):
            raise ValueError(
                f"affordtraj_a1: `runtime_gripper_stroke_mm` needs finite min < max, got [{lo_mm}, {hi_mm}]."
            )
        for name in ("gripper_open_mm", "gripper_closed_mm"):
            value = float(getattr(self, name))
            if not (lo_mm <= value <= hi_mm):
                raise ValueError(
                    f"affordtraj_a1: `{name}`={value} mm is outside the runtime's stroke range "
                    f"`runtime_gripper_stroke_mm`=[{lo_mm}, {hi_mm}] mm: the gripper could not reach it. Set "
                    "both to what the runtime's `[gripper] stroke_min_mm/stroke_max_mm` say."
                )
        if self.gripper_open_mm == self.gripper_closed_mm:
            raise ValueError(
                f"affordtraj_a1: `gripper_open_mm` and `gripper_closed_mm` are both "
                f"{self.gripper_open_mm} mm; "
                "they must differ (open is the wider opening)."
            )

        if self.tcp_pose_names is not None:
            if len(self.tcp_pose_names) != len(TCP_POSE_NAMES) or len(set(self.tcp_pose_names)) != len(
                TCP_POSE_NAMES
            ):
                raise ValueError(
                    "affordtraj_a1: `tcp_pose_names` needs 7 distinct runtime names for [x y z qw qx qy qz], "
                    f"got {self.tcp_pose_names}."
                )
            for name in self.tcp_pose_names:
                _check_feature_name("tcp_pose_names", name)

        reserved = {*ACTION_NAMES, *TCP_POSE_NAMES}
        for cam in self.cameras:
            if cam in reserved or f"{cam}_depth" in reserved:
                raise ValueError(f"affordtraj_a1: camera name {cam!r} clashes with a state feature name.")

    def _check_endpoint(self) -> None:
        prefix = "unix://"
        path = self.endpoint.removeprefix(prefix) if isinstance(self.endpoint, str) else ""
        if not self.endpoint.startswith(prefix + "/") or path in ("", "/") or path.strip() != path:
            raise ValueError(
                "affordtraj_a1: `endpoint` must be the runtime's unix socket as "
                "`unix:///absolute/path.sock`, "
                f"got {self.endpoint!r}."
            )
        if len(path.encode()) > MAX_UNIX_SOCKET_PATH:
            raise ValueError(
                f"affordtraj_a1: `endpoint` socket path is {len(path.encode())} bytes, longer than the "
                f"{MAX_UNIX_SOCKET_PATH} a unix socket allows; use a shorter path."
            )

    @property
    def tcp_reported(self) -> bool:
        """Whether the observation carries the TCP pose."""
        return self.tcp_pose_names is not None
