"""`AffordTrajA1Leader`: the published Galaxea A1 SO-leader teleoperator
with its readings in `affordtraj_a1` units.

`lerobot-record` hands a teleoperator's action to the robot unchanged (its CLI uses identity processors), and
the published leader speaks degrees and 0…100 under other names, so this wraps it (composition; the leader's
bus, calibration and set-up are the published plugin's) and maps each reading (config docstring).
"""

import math

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator

from ...robots.affordtraj_a1.config_affordtraj_a1 import GRIPPER_NAME, JOINT_NAMES
from .config_affordtraj_a1_leader import LEADER_GRIPPER, LEADER_JOINTS, AffordTrajA1LeaderConfig


def _published_leader(config: AffordTrajA1LeaderConfig):
    try:
        from lerobot_teleoperator_galaxea_a1_so_leader import GalaxeaA1SOLeader, GalaxeaA1SOLeaderConfig
    except ImportError as err:
        raise ImportError(
            "affordtraj_a1_leader needs the published leader plugin: pip install "
            f"'lerobot_policy_affordtraj[robots]' (or lerobot_teleoperator_galaxea_a1_so_leader) ({err})."
        ) from err
    return GalaxeaA1SOLeader(
        GalaxeaA1SOLeaderConfig(
            id=config.id,
            calibration_dir=config.calibration_dir,
            port=config.port,
            motor_write_retries=config.motor_write_retries,
        )
    )


class AffordTrajA1Leader(Teleoperator):
    """The A1 SO-leader; `get_action` returns `joint_1.pos` … `joint_6.pos` (rad) and `gripper.pos` (0…1)."""

    config_class = AffordTrajA1LeaderConfig
    name = "affordtraj_a1_leader"

    def __init__(self, config: AffordTrajA1LeaderConfig):
        super().__init__(config)
        self.config = config
        self.leader = _published_leader(config)
        self._signs = np.asarray(config.joint_signs, float)
        self._offsets = np.asarray(config.joint_offsets_rad, float)

    @property
    def action_features(self) -> dict[str, type]:
        return {name: float for name in (*JOINT_NAMES, GRIPPER_NAME)}

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.leader.is_connected

    @property
    def is_calibrated(self) -> bool:
        return self.leader.is_calibrated

    def connect(self, calibrate: bool = True) -> None:
        self.leader.connect(calibrate=calibrate)

    def calibrate(self) -> None:
        self.leader.calibrate()

    def configure(self) -> None:
        self.leader.configure()

    def map_reading(self, reading: dict[str, float]) -> dict[str, float]:
        """Leader reading (degrees, 0…100) → `affordtraj_a1` action (rad, 0…1)."""
        missing = [k for k in (*LEADER_JOINTS, LEADER_GRIPPER) if k not in reading]
        if missing:
            raise ValueError(f"{self}: the leader reading lacks {missing} (got {sorted(reading)}).")
        degrees = np.array([float(reading[k]) for k in LEADER_JOINTS])
        joints = self._signs * np.radians(degrees) + self._offsets
        lo, hi = float(self.config.gripper_open_value), float(self.config.gripper_closed_value)
        gripper = min(max((float(reading[LEADER_GRIPPER]) - lo) / (hi - lo), 0.0), 1.0)
        if not (np.isfinite(joints).all() and math.isfinite(gripper)):
            raise ValueError(f"{self}: non-finite leader reading {reading}.")
        return {
            **{name: float(q) for name, q in zip(JOINT_NAMES, joints, strict=True)},
            GRIPPER_NAME: gripper,
        }

    def get_action(self) -> dict[str, float]:
        return self.map_reading(self.leader.get_action())

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """No feedback: the leader is moved by hand (force feedback would need the inverse mapping)."""

    def disconnect(self) -> None:
        self.leader.disconnect()
