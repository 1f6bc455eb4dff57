"""`AffordTrajA1`: the Galaxea A1 as a LeRobot follower through the A1 Runtime (`config_affordtraj_a1.py`).

Lifecycle:
    connect      Describe → check the manifest against our joints/gripper (limits: intersection with the
                 config's, logged when the runtime's are tighter), open the OBSERVE session (heartbeats),
                 connect the cameras, open the COMMAND session. No Command is sent: nothing moves.
    get_observation  one Observe (+ one read per camera) → joints, gripper, TCP pose if reported, images.
    send_action  validate (exact keys, finite numbers) → Observe → clamp to the limits and cap the change per
                 step (`robots/safety.py`) → Command (sequence contract in `runtime_link.py`) → what was sent.
    disconnect   close the COMMAND session (the runtime disables motion: the arm holds), the OBSERVE session
                 and the channel; disconnect the cameras. Safe to call twice.
A lost runtime, a missed deadline or a lost session holds the arm (when the runtime still answers) and raises
`ConnectionError` saying what happened; the follower then refuses to move until reconnected.
"""

import logging
from dataclasses import dataclass

import numpy as np
import torch
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from ...cameras.records import store_camera_records
from ...geometry.se3 import quat_canonical, quat_normalize
from ..common import camera_features, disconnect_cameras, make_follower_cameras, read_cameras
from ..safety import ActionRejectedError, SafeJointCommand
from .config_affordtraj_a1 import (
    ACTION_NAMES,
    GRIPPER_NAME,
    JOINT_NAMES,
    ROBOT_TYPE,
    TCP_POSE_NAMES,
    AffordTrajA1Config,
)

logger = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'lerobot_policy_affordtraj[robots]'"
#: The runtime's control features, in our ACTION_NAMES order (`galaxea_a1_protocol.A1_CONTROL_FEATURE_NAMES`).
RUNTIME_JOINT_NAMES = tuple(f"joint_{i}_rad" for i in range(1, 7))
RUNTIME_GRIPPER_NAME = "gripper_normalized"
RUNTIME_CONTROL_NAMES = (*RUNTIME_JOINT_NAMES, RUNTIME_GRIPPER_NAME)
#: Position units the runtime may declare for the TCP position, in metres.
TCP_POSITION_UNITS = {None: 1.0, "": 1.0, "m": 1.0, "mm": 1e-3}


def _load_runtime_link():
    """The gRPC side, imported only when a robot is built (grpcio and the protocol stubs are optional)."""
    try:
        from . import runtime_link
    except ImportError as err:
        raise ImportError(
            f"affordtraj_a1 needs grpcio and galaxea-a1-runtime-protocol, which are missing ({err}). "
            f"Install them with `{INSTALL_HINT}`."
        ) from err
    if tuple(runtime_link.RUNTIME_CONTROL_NAMES) != RUNTIME_CONTROL_NAMES:
        raise ImportError(
            f"galaxea-a1-runtime-protocol names the A1 controls {runtime_link.RUNTIME_CONTROL_NAMES}, this "
            f"follower expects {RUNTIME_CONTROL_NAMES}: install the version `{INSTALL_HINT}` pins."
        )
    return runtime_link


@dataclass(frozen=True)
class GripperStroke:
    """`gripper.pos` p (0 open … 1 closed) ↔ the runtime's `gripper_normalized` r (0..1 over its stroke).

    Both are linear in the jaw opening s (mm): s = open_mm + p (closed_mm - open_mm) = runtime_min_mm +
    r (runtime_max_mm - runtime_min_mm).
    """

    open_mm: float
    closed_mm: float
    runtime_min_mm: float
    runtime_max_mm: float

    def to_runtime(self, p: float) -> float:
        stroke = self.open_mm + p * (self.closed_mm - self.open_mm)
        return (stroke - self.runtime_min_mm) / (self.runtime_max_mm - self.runtime_min_mm)

    def from_runtime(self, r: float) -> float:
        stroke = self.runtime_min_mm + r * (self.runtime_max_mm - self.runtime_min_mm)
        return (stroke - self.open_mm) / (self.closed_mm - self.open_mm)


class AffordTrajA1(Robot):
    """Galaxea A1 follower: joints `joint_1.pos` … `joint_6.pos` (rad), `gripper.pos` (0 open … 1 closed),
    the TCP pose `tcp_*.pos` when the runtime reports it, and the configured cameras."""

    config_class = AffordTrajA1Config
    name = ROBOT_TYPE

    def __init__(self, config: AffordTrajA1Config):
        self._link = None
        runtime = _load_runtime_link()  # before anything touches the disk or the cameras
        super().__init__(config)
        self.config = config
        self._runtime = runtime
        self.gripper = GripperStroke(
            open_mm=float(config.gripper_open_mm),
            closed_mm=float(config.gripper_closed_mm),
            runtime_min_mm=float(config.runtime_gripper_stroke_mm[0]),
            runtime_max_mm=float(config.runtime_gripper_stroke_mm[1]),
        )
        self.cameras = make_follower_cameras("affordtraj_a1", config.cameras)
        self._safety: SafeJointCommand | None = None
        self._runtime_gripper_range = (0.0, 1.0)
        self._tcp_scale = 1.0

    # ------------------------------------------------------------------ features

    @property
    def observation_features(self) -> dict:
        """`joint_i.pos`, `gripper.pos` (float), `tcp_*.pos` (float, when configured), `<cam>` (H, W, 3),
        `<cam>_depth` (H, W, 1) for `use_depth` cameras."""
        features: dict = dict.fromkeys(ACTION_NAMES, float)
        if self.config.tcp_reported:
            features.update(dict.fromkeys(TCP_POSE_NAMES, float))
        features.update(camera_features(self.cameras, self.config.cameras))
        return features

    @property
    def action_features(self) -> dict:
        """`joint_1.pos` … `joint_6.pos` (absolute targets, rad) and `gripper.pos` (0 open … 1 closed)."""
        return dict.fromkeys(ACTION_NAMES, float)

    # ------------------------------------------------------------------ lifecycle

    @property
    def is_connected(self) -> bool:
        return self._link is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # joint zero and gripper stroke are the runtime's (its system config)

    def calibrate(self) -> None:
        """Nothing to do: the A1 Runtime owns calibration."""

    def configure(self) -> None:
        """Nothing to do: the A1 Runtime owns the controller configuration."""

    def connect(self, calibrate: bool = True) -> None:
        """Open the runtime sessions and the cameras; sends no Command (the arm does not move)."""
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected.")
        c = self.config
        link = self._runtime.A1RuntimeLink(
            endpoint=c.endpoint,
            connect_timeout_s=c.connect_timeout_s,
            rpc_timeout_s=c.rpc_timeout_s,
            heartbeat_period_s=c.heartbeat_period_s,
            client_name=c.client_name,
            renew_idle_command_session=c.renew_idle_command_session,
        )
        try:
            self._adopt_manifest(link.open())
            for cam in self.cameras.values():
                cam.connect()
            store_camera_records(c.camera_records_root, c.type, self.cameras)
            link.open_command()
        except BaseException:
            self._report(link.close() + disconnect_cameras(self.cameras), "after a failed connect")
            raise
        self._link = link
        logger.info("%s connected to the A1 Runtime at %s (nothing moved).", self, c.endpoint)

    def disconnect(self) -> None:
        """Hold the arm and release the runtime sessions and cameras. A second call does nothing."""
        if self._link is None:
            logger.debug("%s: disconnect() while not connected, nothing to do.", self)
            return
        link, self._link = self._link, None
        problems = link.close() + disconnect_cameras(self.cameras)
        self._report(problems, "while disconnecting")
        if not problems:
            logger.info("%s disconnected (command session closed: the runtime holds the arm).", self)

    def _report(self, problems: list[str], when: str) -> None:
        for problem in problems:
            logger.error("%s %s: %s", self, when, problem)

    def _require_link(self):
        if self._link is None:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        return self._link

    # ------------------------------------------------------------------ manifest

    def _adopt_manifest(self, manifest) -> None:
        """Check the runtime's features against ours; build the safety limits (manifest ∩ config)."""
        actions = {f.name: f for f in manifest.action_features}
        observations = {f.name: f for f in manifest.observation_features}
        if set(actions) != set(RUNTIME_CONTROL_NAMES):
            raise ValueError(
                f"affordtraj_a1: the A1 Runtime's action features are {sorted(actions)}, this follower "
                "drives "
                f"{list(RUNTIME_CONTROL_NAMES)} (6 joints + gripper): runtime and follower do not match."
            )
        wanted = list(RUNTIME_CONTROL_NAMES) + list(self.config.tcp_pose_names or [])
        missing = [n for n in wanted if n not in observations]
        if missing:
            hint = (
                " (check `tcp_pose_names`, or set it to None)"
                if set(missing) - set(RUNTIME_CONTROL_NAMES)
                else ""
            )
            raise ValueError(
                f"affordtraj_a1: the A1 Runtime does not report {missing}{hint}; it observes "
                f"{sorted(observations)}."
            )

        lower, upper = [], []
        for i, runtime_name in enumerate(RUNTIME_JOINT_NAMES):
            spec = actions[runtime_name]
            lo, hi = float(self.config.joint_lower_limits[i]), float(self.config.joint_upper_limits[i])
            new_lo = lo if spec.minimum is None else max(lo, spec.minimum)
            new_hi = hi if spec.maximum is None else min(hi, spec.maximum)
            if new_lo >= new_hi:
                raise ValueError(
                    f"affordtraj_a1: {JOINT_NAMES[i]} limits [{lo}, {hi}] rad and the runtime's "
                    f"[{spec.minimum}, {spec.maximum}] do not overlap; fix `joint_lower_limits` / "
                    "`joint_upper_limits`."
                )
            if (new_lo, new_hi) != (lo, hi):
                logger.info(
                    "affordtraj_a1: the runtime limits %s to [%s, %s] rad, tighter than the configured "
                    "[%s, %s]: using [%s, %s].",
                    JOINT_NAMES[i],
                    spec.minimum,
                    spec.maximum,
                    lo,
                    hi,
                    new_lo,
                    new_hi,
                )
            lower.append(new_lo)
            upper.append(new_hi)

        g_spec = actions[RUNTIME_GRIPPER_NAME]
        r_lo = 0.0 if g_spec.minimum is None else max(0.0, g_spec.minimum)
        r_hi = 1.0 if g_spec.maximum is None else min(1.0, g_spec.maximum)
        p_a, p_b = sorted((self.gripper.from_runtime(r_lo), self.gripper.from_runtime(r_hi)))
        p_lo, p_hi = max(0.0, p_a), min(1.0, p_b)
        if p_lo >= p_hi:
            raise ValueError(
                f"affordtraj_a1: the runtime accepts gripper_normalized in [{r_lo}, {r_hi}], which is no "
                f"opening between gripper_open_mm={self.config.gripper_open_mm} and gripper_closed_mm="
                f"{self.config.gripper_closed_mm}; check `runtime_gripper_stroke_mm`."
            )
        if (p_lo, p_hi) != (0.0, 1.0):
            logger.info(
                "affordtraj_a1: the runtime's gripper range limits gripper.pos to [%.4f, %.4f].", p_lo, p_hi
            )
        lower.append(p_lo)
        upper.append(p_hi)
        self._runtime_gripper_range = (r_lo, r_hi)

        if self.config.tcp_reported:
            names = self.config.tcp_pose_names
            units = {observations[n].unit for n in names[:3]}
            if len(units) != 1 or next(iter(units)) not in TCP_POSITION_UNITS:
                raise ValueError(
                    f"affordtraj_a1: the runtime gives the TCP position {names[:3]} in units "
                    f"{sorted(map(str, units))}; "
                    f"expected one of {sorted(u for u in TCP_POSITION_UNITS if u)} for all three."
                )
            self._tcp_scale = TCP_POSITION_UNITS[next(iter(units))]

        self._safety = SafeJointCommand(
            robot=ROBOT_TYPE,
            names=ACTION_NAMES,
            lower=tuple(lower),
            upper=tuple(upper),
            max_step=(*map(float, self.config.max_joint_step_rad), float(self.config.max_gripper_step)),
            ignored=TCP_POSE_NAMES,
        )

    @property
    def limits(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(lower, upper) limits of the action vector in use (after connect: the manifest intersection)."""
        if self._safety is None:
            raise DeviceNotConnectedError(f"{self}: limits come from the runtime manifest; connect first.")
        return self._safety.lower, self._safety.upper

    # ------------------------------------------------------------------ state

    def _state(self, raw: dict[str, float]) -> dict[str, float]:
        """Runtime observation → our state features (joints, gripper, TCP pose)."""
        state = {name: float(raw[rt]) for name, rt in zip(JOINT_NAMES, RUNTIME_JOINT_NAMES, strict=True)}
        state[GRIPPER_NAME] = (
            float(np.clip(self.gripper.from_runtime(raw[RUNTIME_GRIPPER_NAME]), 0.0, 1.0)) + 0.0
        )
        if self.config.tcp_reported:
            names = self.config.tcp_pose_names
            xyz = [float(raw[n]) * self._tcp_scale for n in names[:3]]
            quat = [float(raw[n]) for n in names[3:]]
            try:
                q = quat_canonical(quat_normalize(torch.tensor(quat, dtype=torch.float64)))
            except ValueError as err:
                raise ValueError(
                    f"affordtraj_a1: the runtime's TCP quaternion {dict(zip(names[3:], quat, strict=True))} "
                    f"is not a rotation ({err})."
                ) from err
            state.update(zip(TCP_POSE_NAMES, [*xyz, *q.tolist()], strict=True))
        return state

    def get_observation(self) -> RobotObservation:
        """One Observe and one read per camera.

        Returns:
            `joint_i.pos`, `gripper.pos` (and `tcp_*.pos`) floats, `<cam>` (H, W, 3) uint8 and, for depth
            cameras, `<cam>_depth` (H, W, 1) uint16.
        """
        link = self._require_link()
        obs: dict = self._state(link.observe())
        obs.update(read_cameras(self.cameras, self.config.cameras))
        return obs

    # ------------------------------------------------------------------ actions

    def send_action(self, action: RobotAction) -> RobotAction:
        """Clamp to the limits, cap the change per step, command; returns `{name: value}` really sent.

        Raises:
            ActionRejectedError (ValueError): wrong keys, non-numbers or NaN/inf; nothing is sent.
            ConnectionError: the runtime failed (the arm is told to hold).
        """
        link = self._require_link()
        requested = self._safety.to_vector(action)  # reject malformed actions before any RPC
        state = self._state(link.observe())
        current = [state[n] for n in ACTION_NAMES]
        target = self._safety.apply(requested, current)
        lower, upper = self.limits
        outside = [
            f"{n} (measured {c:.4f}, limits [{lo}, {hi}])"
            for n, t, c, lo, hi in zip(ACTION_NAMES, target, current, lower, upper, strict=True)
            if not lo <= t <= hi
        ]
        if outside:
            raise ActionRejectedError(
                f"affordtraj_a1: {outside} are outside the limits by more than the per-step cap, so no "
                "target satisfies both; bring the arm inside its limits with the runtime's tools. "
                "Nothing was sent."
            )
        values = {rt: float(v) for rt, v in zip(RUNTIME_JOINT_NAMES, target[:6], strict=True)}
        values[RUNTIME_GRIPPER_NAME] = float(
            np.clip(self.gripper.to_runtime(target[6]), *self._runtime_gripper_range)
        )
        accepted = link.command(values)
        if accepted == values:
            return self._safety.as_dict(target)
        logger.warning("affordtraj_a1: the runtime accepted %s for the command %s.", accepted, values)
        sent = [accepted[rt] for rt in RUNTIME_JOINT_NAMES] + [
            self.gripper.from_runtime(accepted[RUNTIME_GRIPPER_NAME])
        ]
        return self._safety.as_dict(np.asarray(sent))
