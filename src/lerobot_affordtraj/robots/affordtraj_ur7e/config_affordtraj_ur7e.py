"""`--robot.type=affordtraj_ur7e`: a Universal Robots UR7e (ur_rtde) with a Robotiq gripper and cameras.

Light on purpose (every LeRobot CLI imports it through the plugin): ur_rtde is imported only when the
robot connects.

Example (see `examples/robots/ur7e.md`):
    lerobot-record --robot.type=affordtraj_ur7e --robot.robot_ip=192.168.1.10 --teleop.type=... \\
        --dataset.repo_id=<user>/<name> --dataset.single_task="..." --dataset.fps=30
"""

import math
from dataclasses import dataclass, field

from lerobot.cameras import CameraConfig
from lerobot.robots import RobotConfig

from ..common import GRIPPER_NAME, JOINT_NAMES, TCP_POSE_NAMES  # noqa: F401  (re-exported)

ROBOT_TYPE = "affordtraj_ur7e"


#: UR7e joint position range [rad]: every joint turns +-360 deg, except the elbow (joint 3), which the arm's
#: own links limit to about +-180 deg.
UR7E_JOINT_LOWER = (-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi)
UR7E_JOINT_UPPER = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
#: UR7e rated joint speed: 180 deg/s on every joint.
UR7E_MAX_JOINT_SPEED = math.pi

#: Robotiq URCap socket server port on the UR controller.
ROBOTIQ_PORT = 63352


@RobotConfig.register_subclass(ROBOT_TYPE)
@dataclass(kw_only=True)
class AffordTrajUR7eConfig(RobotConfig):
    """Configuration of the UR7e follower (`AffordTrajUR7e`).

    Observation features: `joint_1.pos` ... `joint_6.pos` (rad), `gripper.pos` (0 open ... 1 closed, when
    `use_gripper`), `tcp_x.pos` `tcp_y.pos` `tcp_z.pos` (m) and `tcp_qw.pos` ... `tcp_qz.pos` (unit
    quaternion wxyz, base frame), and per camera `<cam>` (H, W, 3) plus `<cam>_depth` (H, W, 1) uint16 for
    depth cameras. Action features: the 6 joints and the gripper, absolute targets.

    Args:
        robot_ip: IP address of the UR controller (no default on purpose: a wrong default could reach
            another robot).
        control_frequency: Rate of `send_action` [Hz]: each servoJ command is given ``1 / control_frequency``
            seconds, and commands are never sent faster than that. Use the dataset's fps.
        receive_frequency: RTDE state streaming rate [Hz] (500 on e-Series controllers).
        servo_lookahead_time: servoJ lookahead [s], 0.03 ... 0.2 (longer: smoother, more lag).
        servo_gain: servoJ proportional gain, 100 ... 2000 (higher: stiffer tracking).
        joint_lower: (6,) lowest joint targets sent [rad] (default: the UR7e's full range).
        joint_upper: (6,) highest joint targets sent [rad].
        max_joint_velocity: Largest joint speed a command may ask for [rad/s]; with the servo period it sets
            the per-step cap (UR7e hardware maximum: pi rad/s).
        max_joint_step: Largest change of any joint target from the measured position per `send_action`
            [rad]; None: ``max_joint_velocity / control_frequency``.
        workspace_lower: (3,) lower corner [m] of the box (robot base frame) the TCP must stay in; a
            target whose forward-kinematic TCP leaves the box is shortened to the box boundary.
        workspace_upper: (3,) upper corner [m] of that box.
        tcp_offset: (6,) TCP offset from the flange ``[x y z rx ry rz]`` (m, rotation vector), the same as
            the active TCP on the teach pendant; used by the workspace check.
        tcp_check_tolerance: At connect, the forward-kinematic TCP must match the controller's reported TCP
            within this distance [m] (catches a `tcp_offset` that differs from the pendant's TCP).
        watchdog_frequency: Minimum rate [Hz] at which the controller must hear from this process
            (`setWatchdog`); below it the controller stops the control script and the arm.
        state_timeout_s: Longest time [s] without a new robot state before the connection is declared lost.
        connect_timeout_s: Timeout [s] for reaching the controller and the gripper at connect.
        cycle_deadline_s: Longest time [s] one `send_action` may take from reading the state to sending the
            command (pacing excluded); a slower cycle stops the arm and raises.
        command_timeout_s: When no `send_action` arrives for this long [s] (e.g. while a dataset episode is
            saved), servoing is ended (`servoStop`); the next command starts it again from where the arm is.
        freedrive: Kinesthetic recording: the operator guides the arm by hand (the controller's freedrive /
            teach mode, entered at the first `send_action` and again after every pause) while
            `lerobot-record` records; `send_action` then never commands the arm, only the gripper, and
            returns the measured joints. The action's joints must be the measured ones (within
            `freedrive_tolerance`), which is what the `affordtraj_ur7e_freedrive` teleoperator sends.
            Freedrive ends at disconnect, on every fault, and after `command_timeout_s` without a command (the
            arm then holds where it is). Never for rollouts.
        freedrive_tolerance: Largest difference [rad] between an action's joints and the measured joints in
            freedrive (a larger one means the teleoperator is not reading this arm).
        external_control_urcap: Run ur_rtde's control script through the ExternalControl URCap (needed on
            PolyScope X and when the robot is not in remote control) instead of uploading it.
        use_gripper: Whether a Robotiq gripper is attached (adds `gripper.pos`).
        gripper_ip: Address of the gripper's socket server (None: `robot_ip`, the URCap on the controller).
        gripper_port: Its TCP port (63352 for the Robotiq URCap).
        gripper_speed: Gripper speed, 0 ... 255.
        gripper_force: Gripper force, 0 ... 255.
        gripper_open_raw: Robotiq position (0 ... 255) meaning `gripper.pos = 0` (open).
        gripper_closed_raw: Robotiq position meaning `gripper.pos = 1` (closed); set it to the position the
            fingers reach when fully closed on nothing to use the whole 0 ... 1 range.
        gripper_timeout_s: Timeout [s] for each gripper reply.
        gripper_activation_timeout_s: Timeout [s] for the gripper's activation at connect.
        gripper_activate_on_connect: Activate an inactive gripper at connect. Activation makes the fingers
            run their calibration stroke (the arm does not move); when False, an inactive gripper is an error.
        cameras: Cameras by name (LeRobot camera configs; width, height and fps are required).
        camera_records_root: The `--dataset.root` of the recording: at connect the RGB-D cameras'
            calibration (intrinsics, depth scale, extrinsics) is written to its `meta/affordtraj_cameras.json`
            (`cameras.records`), so it travels with the dataset; None writes nothing.
    """

    # Connection
    robot_ip: str
    # Servo control
    control_frequency: float = 30.0
    receive_frequency: float = 500.0
    servo_lookahead_time: float = 0.1
    servo_gain: float = 300.0
    # Safety limits
    joint_lower: list[float] = field(default_factory=lambda: list(UR7E_JOINT_LOWER))
    joint_upper: list[float] = field(default_factory=lambda: list(UR7E_JOINT_UPPER))
    max_joint_velocity: float = 1.0
    max_joint_step: float | None = None
    workspace_lower: list[float] = field(default_factory=lambda: [-0.9, -0.9, 0.0])
    workspace_upper: list[float] = field(default_factory=lambda: [0.9, 0.9, 1.2])
    tcp_offset: list[float] = field(default_factory=lambda: [0.0] * 6)
    tcp_check_tolerance: float = 0.01
    # Timing and faults
    watchdog_frequency: float = 10.0
    state_timeout_s: float = 0.2
    connect_timeout_s: float = 5.0
    cycle_deadline_s: float = 0.1
    command_timeout_s: float = 0.5
    freedrive: bool = False
    freedrive_tolerance: float = 0.05
    external_control_urcap: bool = False
    # Gripper
    use_gripper: bool = True
    gripper_ip: str | None = None
    gripper_port: int = ROBOTIQ_PORT
    gripper_speed: int = 255
    gripper_force: int = 100
    gripper_open_raw: int = 0
    gripper_closed_raw: int = 255
    gripper_timeout_s: float = 0.5
    gripper_activation_timeout_s: float = 5.0
    gripper_activate_on_connect: bool = True
    # Cameras
    cameras: dict[str, CameraConfig] = field(default_factory=dict)
    camera_records_root: str | None = None

    def __post_init__(self):
        super().__post_init__()
        if not self.robot_ip:
            raise ValueError(
                "`robot_ip` is empty: give the UR controller's address, e.g. --robot.robot_ip=192.168.1.10."
            )
        for name in (
            "control_frequency",
            "receive_frequency",
            "max_joint_velocity",
            "watchdog_frequency",
            "state_timeout_s",
            "connect_timeout_s",
            "cycle_deadline_s",
            "command_timeout_s",
            "gripper_timeout_s",
            "gripper_activation_timeout_s",
            "tcp_check_tolerance",
            "freedrive_tolerance",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be a finite number > 0, got {value!r}.")
        if not 0.03 <= self.servo_lookahead_time <= 0.2:
            raise ValueError(
                f"`servo_lookahead_time` must be in [0.03, 0.2] s (servoJ's range), got "
                f"{self.servo_lookahead_time}."
            )
        if not 100 <= self.servo_gain <= 2000:
            raise ValueError(f"`servo_gain` must be in [100, 2000] (servoJ's range), got {self.servo_gain}.")
        if self.max_joint_velocity > UR7E_MAX_JOINT_SPEED:
            raise ValueError(
                f"`max_joint_velocity` {self.max_joint_velocity} rad/s exceeds the UR7e's "
                f"{UR7E_MAX_JOINT_SPEED:.4f} rad/s; lower it."
            )
        if self.max_joint_step is not None and not (
            math.isfinite(self.max_joint_step) and self.max_joint_step > 0
        ):
            raise ValueError(
                f"`max_joint_step` must be > 0 rad (or None to derive it), got {self.max_joint_step}."
            )
        if self.watchdog_frequency >= self.control_frequency:
            raise ValueError(
                f"`watchdog_frequency` ({self.watchdog_frequency} Hz) must be below `control_frequency` "
                f"({self.control_frequency} Hz): the watchdog is kicked once per control cycle."
            )
        for name, lo, hi in (
            ("joint_lower", UR7E_JOINT_LOWER, None),
            ("joint_upper", None, UR7E_JOINT_UPPER),
        ):
            value = getattr(self, name)
            if len(value) != 6 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"`{name}` needs 6 finite values [rad], got {value!r}.")
            if lo is not None and any(v < b - 1e-9 for v, b in zip(value, lo, strict=True)):
                raise ValueError(f"`joint_lower` {value} is below the UR7e's range {list(lo)}.")
            if hi is not None and any(v > b + 1e-9 for v, b in zip(value, hi, strict=True)):
                raise ValueError(f"`joint_upper` {value} is above the UR7e's range {list(hi)}.")
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper, strict=True)):
            raise ValueError(
                f"`joint_lower` must be below `joint_upper` joint by joint: {self.joint_lower} vs "
                f"{self.joint_upper}."
            )
        for name in ("workspace_lower", "workspace_upper"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(
                    f"`{name}` needs 3 finite values [m] (x y z, robot base frame), got {value!r}."
                )
        if any(lo >= hi for lo, hi in zip(self.workspace_lower, self.workspace_upper, strict=True)):
            raise ValueError(
                f"`workspace_lower` {self.workspace_lower} must be below `workspace_upper` "
                f"{self.workspace_upper} on every axis."
            )
        if len(self.tcp_offset) != 6 or not all(math.isfinite(v) for v in self.tcp_offset):
            raise ValueError(
                f"`tcp_offset` needs 6 finite values [x y z rx ry rz] (m, rad), got {self.tcp_offset!r}."
            )
        for name in ("gripper_speed", "gripper_force", "gripper_open_raw", "gripper_closed_raw"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 0 <= value <= 255):
                raise ValueError(f"`{name}` must be an integer in 0 ... 255 (Robotiq units), got {value!r}.")
        if self.gripper_open_raw == self.gripper_closed_raw:
            raise ValueError(
                "`gripper_open_raw` and `gripper_closed_raw` must differ (they define gripper.pos 0 and 1)."
            )
        if not 0 < self.gripper_port < 65536:
            raise ValueError(f"`gripper_port` must be a TCP port, got {self.gripper_port}.")

    @property
    def servo_period(self) -> float:
        """Seconds each servoJ command lasts (``1 / control_frequency``)."""
        return 1.0 / self.control_frequency

    @property
    def joint_step_limit(self) -> float:
        """Largest change of a joint target per `send_action` [rad]."""
        if self.max_joint_step is not None:
            return self.max_joint_step
        return self.max_joint_velocity / self.control_frequency
