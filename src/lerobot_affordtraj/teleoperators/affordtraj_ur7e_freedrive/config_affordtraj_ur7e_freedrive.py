"""Config of the `affordtraj_ur7e_freedrive` teleoperator (hand-guided UR7e recording)."""

import math
from dataclasses import dataclass

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("affordtraj_ur7e_freedrive")
@dataclass
class AffordTrajUR7eFreedriveConfig(TeleoperatorConfig):
    """Record a UR7e by guiding it by hand: the action is the arm's own measured joints, the gripper is typed.

    Use with `--robot.type=affordtraj_ur7e --robot.freedrive=true` on the same `robot_ip`: the follower puts
    the arm in freedrive and commands only the gripper. This teleoperator reads the joints through its own
    (read-only) RTDE receive connection, and the gripper target from lines typed into the terminal that runs
    `lerobot-record` (or from `gripper_commands_path`): `c` closes, `o` opens, an empty line toggles.

    Args:
        robot_ip: The UR controller's address (the follower's `robot_ip`).
        receive_frequency: RTDE state rate [Hz] of this connection.
        state_timeout_s: Longest time [s] without a new controller state before `get_action` raises.
        connect_timeout_s: Timeout [s] for reaching the controller.
        gripper_commands_path: Where gripper commands are read from, one per line: "-" is this process's
            standard input; a path (e.g. a FIFO another program writes) is opened instead.
        gripper_start: Gripper target before the first command, 0 = open … 1 = closed.
    """

    robot_ip: str = ""
    receive_frequency: float = 125.0
    state_timeout_s: float = 0.5
    connect_timeout_s: float = 5.0
    gripper_commands_path: str = "-"
    gripper_start: float = 0.0

    def __post_init__(self):
        if not self.robot_ip:
            raise ValueError(
                "affordtraj_ur7e_freedrive: set --teleop.robot_ip to the UR controller's "
                "address (the same as --robot.robot_ip)."
            )
        for name in ("receive_frequency", "state_timeout_s", "connect_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"affordtraj_ur7e_freedrive: `{name}` must be a finite number > 0, got {value!r}."
                )
        if self.gripper_start not in (0.0, 1.0):
            raise ValueError(
                "affordtraj_ur7e_freedrive: `gripper_start` must be 0 (open) or 1 (closed), "
                f"got {self.gripper_start}."
            )
