"""Config of the `affordtraj_a1_leader` teleoperator (the Galaxea A1 SO-leader arm, mapped to
`affordtraj_a1`)."""

import math
from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

#: Leader channels, in `affordtraj_a1` joint order (the published plugin's names).
LEADER_JOINTS = tuple(f"joint{i}.pos" for i in range(6))
LEADER_GRIPPER = "gripper.pos"


@TeleoperatorConfig.register_subclass("affordtraj_a1_leader")
@dataclass
class AffordTrajA1LeaderConfig(TeleoperatorConfig):
    """The published Galaxea A1 SO-leader (`galaxea_a1_so_leader`), its readings mapped to `affordtraj_a1`.

    The leader reports `joint0.pos` … `joint5.pos` in degrees (0 = the middle of each motor's calibrated
    range) and `gripper.pos` in its calibrated 0…100 range; `affordtraj_a1` takes `joint_1.pos` …
    `joint_6.pos` in radians and `gripper.pos` 0 = open … 1 = closed. Per joint i:
    `joint_{i+1}.pos = joint_signs[i] * radians(joint{i}.pos) + joint_offsets_rad[i]`; the gripper maps
    `gripper_open_value` → 0 and `gripper_closed_value` → 1, linearly, clipped to [0, 1].

    Args:
        port: Serial device of the leader's Feetech bus (`/dev/serial/by-id/...` is stable across re-plugs).
        motor_write_retries: Retries of each motor register write (the published plugin's setting).
        joint_signs: (6,) +1 or -1 per joint: -1 where the leader's motor turns the other way than the A1
            joint.
        joint_offsets_rad: (6,) the A1 joint angle (rad) at the leader's 0°. Find it by posing both arms
            alike: offset = A1 `joint_{i+1}.pos` - sign * radians(leader `joint{i}.pos`).
        gripper_open_value: Leader gripper reading (0…100) of the fully open follower jaw.
        gripper_closed_value: Leader gripper reading (0…100) of the closed follower jaw (swap the two
            values if the jaw moves the wrong way).
    """

    port: str = "/dev/ttyACM0"
    motor_write_retries: int = 5
    joint_signs: list[float] = field(default_factory=lambda: [1.0] * 6)
    joint_offsets_rad: list[float] = field(default_factory=lambda: [0.0] * 6)
    gripper_open_value: float = 0.0
    gripper_closed_value: float = 100.0

    def __post_init__(self):
        for name in ("joint_signs", "joint_offsets_rad"):
            values = getattr(self, name)
            if len(values) != 6 or not all(math.isfinite(float(v)) for v in values):
                raise ValueError(
                    f"affordtraj_a1_leader: `{name}` needs 6 finite values (joint_1 … joint_6), got {values}."
                )
        if any(float(s) not in (1.0, -1.0) for s in self.joint_signs):
            raise ValueError(
                f"affordtraj_a1_leader: `joint_signs` entries must be 1 or -1, got {self.joint_signs}."
            )
        lo, hi = float(self.gripper_open_value), float(self.gripper_closed_value)
        if not (0.0 <= lo <= 100.0 and 0.0 <= hi <= 100.0) or lo == hi:
            raise ValueError(
                "affordtraj_a1_leader: `gripper_open_value` and `gripper_closed_value` must be two different "
                f"leader readings in [0, 100], got {lo} and {hi}."
            )
