"""`AffordTrajUR7e`: a UR7e arm (ur_rtde servoJ streaming) + Robotiq gripper + cameras as a LeRobot robot.

Control cycle (`send_action`): wait until one servo period has passed since the previous command, read the
arm's state, validate/clamp/rate-limit the action (`SafeJointCommand`), shorten it if its TCP would leave the
workspace box, send servoJ for one period, feed the watchdog, and command the gripper only when its target
changed. The returned dict is what was really sent. With `freedrive` (hand-guided recording) the cycle never
commands the arm: it checks that the action's joints are the measured ones, keeps
the arm in freedrive and moves the gripper.

Faults stop the arm (`servoStop`) and raise, and the robot then refuses further use until it is disconnected
and connected again: a lost or stalled connection (`ConnectionError`), a protective or emergency stop
(`SafetyStopError`), a cycle slower than `cycle_deadline_s` (`ControlDeadlineError`), a gripper that stops
answering (`TimeoutError` / `ConnectionError`).

Between commands (e.g. while `lerobot-record` saves an episode) a keepalive thread feeds the controller's
watchdog and, after `command_timeout_s` without a command, ends servoing; the arm then rests where it is. If
this process dies or the network drops, the watchdog stops the arm on the controller side. Nothing moves
during `connect` (an inactive gripper's activation stroke aside, see `gripper_activate_on_connect`).
"""

import logging
import math
import threading
import time
from functools import cached_property
from typing import NoReturn

import numpy as np
from lerobot.robots import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from ...cameras.records import store_camera_records
from ..common import camera_features, disconnect_cameras, make_follower_cameras, read_cameras
from ..safety import SafeJointCommand
from .config_affordtraj_ur7e import (
    GRIPPER_NAME,
    JOINT_NAMES,
    ROBOT_TYPE,
    TCP_POSE_NAMES,
    AffordTrajUR7eConfig,
)
from .driver import RtdeURDriver, URDriver, URState
from .kinematics import forward_kinematics, limit_to_workspace, rotvec_to_quat_wxyz
from .robotiq import RobotiqGripper

logger = logging.getLogger(__name__)

_WARN_EVERY_S = 2.0


class SafetyStopError(RuntimeError):
    """The controller is in protective or emergency stop."""


class ControlDeadlineError(TimeoutError):
    """One control cycle took longer than `cycle_deadline_s`."""


def rtde_driver_from_config(config: AffordTrajUR7eConfig, **factories) -> RtdeURDriver:
    """The ur_rtde driver for `config`; `factories` (`receive_factory`, `control_factory`) replace ur_rtde's
    interface constructors (e.g. for a test double of the controller)."""
    return RtdeURDriver(
        config.robot_ip,
        servo_period=config.servo_period,
        receive_frequency=config.receive_frequency,
        lookahead_time=config.servo_lookahead_time,
        gain=config.servo_gain,
        state_timeout_s=config.state_timeout_s,
        connect_timeout_s=config.connect_timeout_s,
        use_external_control_urcap=config.external_control_urcap,
        **factories,
    )


class AffordTrajUR7e(Robot):
    """UR7e follower for LeRobot (`--robot.type=affordtraj_ur7e`).

    Args:
        config: The robot's configuration.
        driver: The arm driver; None builds `RtdeURDriver` (ur_rtde) from `config`.
    """

    config_class = AffordTrajUR7eConfig
    name = ROBOT_TYPE

    def __init__(self, config: AffordTrajUR7eConfig, driver: URDriver | None = None):
        super().__init__(config)
        self.config = config
        self.driver: URDriver = driver if driver is not None else rtde_driver_from_config(config)
        self.gripper: RobotiqGripper | None = None
        if config.use_gripper:
            self.gripper = RobotiqGripper(
                config.gripper_ip or config.robot_ip,
                config.gripper_port,
                timeout_s=config.gripper_timeout_s,
                activation_timeout_s=config.gripper_activation_timeout_s,
                speed=config.gripper_speed,
                force=config.gripper_force,
                open_raw=config.gripper_open_raw,
                closed_raw=config.gripper_closed_raw,
            )
        self.cameras = make_follower_cameras("affordtraj_ur7e", config.cameras)
        # Joints: the configured limits and per-step cap; gripper (0 open ... 1 closed): no cap.
        names = [*JOINT_NAMES] + ([GRIPPER_NAME] if self.gripper is not None else [])
        lower = [*config.joint_lower] + ([0.0] if self.gripper is not None else [])
        upper = [*config.joint_upper] + ([1.0] if self.gripper is not None else [])
        max_step = [config.joint_step_limit] * 6 + ([math.inf] if self.gripper is not None else [])
        self.safety = SafeJointCommand(
            "UR7e", tuple(names), tuple(lower), tuple(upper), tuple(max_step), ignored=tuple(TCP_POSE_NAMES)
        )
        self._workspace = (
            np.asarray(config.workspace_lower, float),
            np.asarray(config.workspace_upper, float),
        )
        self._connected = False
        self._fault: BaseException | None = None
        # Held for a whole `send_action` cycle; the keepalive ends idle servoing only when it can take it.
        self._command_lock = threading.Lock()
        self._keepalive: threading.Thread | None = None
        self._keepalive_stop = threading.Event()
        self._streaming = False
        self._last_command_t = 0.0
        self._last_kick_t = 0.0
        self._gripper_raw_sent: int | None = None
        self._gripper_measured = 0.0
        self._last_clamp_warning = -math.inf

    # ------------------------------------------------------------------ features
    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(self.safety.names, float)

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        features: dict[str, type | tuple] = dict.fromkeys(self.safety.names, float)
        features.update(dict.fromkeys(TCP_POSE_NAMES, float))
        features.update(camera_features(self.cameras, self.config.cameras))
        return features

    # ------------------------------------------------------------------ connection
    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True  # UR arms and Robotiq grippers carry their own factory calibration.

    def calibrate(self) -> None:
        """Nothing to calibrate (the controller owns the joint calibration)."""

    def connect(self, calibrate: bool = True) -> None:
        """Connect arm, gripper and cameras, check the arm's state, arm the watchdog. Sends no motion."""
        if self._connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected.")
        self._fault = None
        try:
            self.driver.connect()
            state = self.driver.read_state()
            self._check_safety_state(state, during="connect")
            self._check_tcp_model(state)
            if self.gripper is not None:
                self.gripper.connect(activate=self.config.gripper_activate_on_connect)
                self._gripper_measured = self.gripper.position()
                self._gripper_raw_sent = None
            for cam in self.cameras.values():
                cam.connect()
            store_camera_records(self.config.camera_records_root, self.config.type, self.cameras)
            self.configure()
        except BaseException:
            self._teardown()
            raise
        self._connected = True
        logger.info("%s connected (no motion sent).", self)

    def configure(self) -> None:
        """Arm the controller's watchdog and start the keepalive that feeds it between commands."""
        self.driver.arm_watchdog(self.config.watchdog_frequency)
        self._last_kick_t = time.monotonic()
        if self._keepalive is None or not self._keepalive.is_alive():
            self._keepalive_stop.clear()
            self._keepalive = threading.Thread(
                target=self._keepalive_loop, name=f"{self}_keepalive", daemon=True
            )
            self._keepalive.start()

    def disconnect(self) -> None:
        """Stop the arm (`servoStop`), close every connection. The gripper keeps its last command. Safe to
        call twice."""
        if not self._connected:
            logger.debug("%s: disconnect() while not connected; nothing to do.", self)
            return
        self._teardown()
        logger.info("%s disconnected.", self)

    def _teardown(self) -> None:
        self._keepalive_stop.set()
        if self._keepalive is not None:
            self._keepalive.join(timeout=5.0)
            self._keepalive = None
        self.driver.stop()
        self._streaming = False
        self.driver.disconnect()
        if self.gripper is not None:
            self.gripper.disconnect()
        for problem in disconnect_cameras(self.cameras):
            logger.warning("%s: %s", self, problem)
        self._connected = False

    # ------------------------------------------------------------------ observation
    def get_observation(self) -> dict:
        """One state read, one gripper read and one frame per camera (each time-bounded)."""
        self._require_ready()
        state = self._read_state()
        obs: dict = {key: float(v) for key, v in zip(JOINT_NAMES, state.q, strict=True)}
        if self.gripper is not None:
            self._gripper_measured = self._gripper_call(self.gripper.position)
            obs[GRIPPER_NAME] = self._gripper_measured
        pose = np.concatenate([state.tcp_pose[:3], rotvec_to_quat_wxyz(state.tcp_pose[3:])])
        obs.update({key: float(v) for key, v in zip(TCP_POSE_NAMES, pose, strict=True)})
        obs.update(read_cameras(self.cameras, self.config.cameras))
        return obs

    # ------------------------------------------------------------------ action
    def send_action(self, action: dict) -> dict:
        """Validate, clamp and rate-limit `action`, keep the TCP in the workspace, send it;
        returns what was sent.

        Raises:
            ActionRejectedError: wrong keys, wrong length or NaN (nothing is sent).
            ConnectionError, SafetyStopError, ControlDeadlineError: the arm was stopped.
        """
        self._require_ready()
        with self._command_lock:
            self._require_ready()  # the keepalive may have recorded a fault meanwhile
            self.driver.wait_for_period()
            t0 = time.monotonic()
            state = self._read_state()
            current = list(state.q) + ([self._gripper_measured] if self.gripper is not None else [])
            if self.config.freedrive:
                return self._freedrive_cycle(action, state, current, t0)
            target = self.safety.apply(action, current)
            q_cmd, shortened = limit_to_workspace(
                state.q, target[:6], *self._workspace, self.config.tcp_offset
            )
            if shortened:
                self._warn_clamped(target[:6], q_cmd)
            self._check_deadline(t0, "before servoJ")
            try:
                self.driver.servo_j(q_cmd)
                self._streaming = True
                self._last_command_t = time.monotonic()
                self.driver.kick_watchdog()
                self._last_kick_t = self._last_command_t
            except ConnectionError as err:
                self._fail(ConnectionError(f"{self}: {err} The arm was stopped."))
            sent = dict(zip(JOINT_NAMES, map(float, q_cmd), strict=True))
            if self.gripper is not None:
                sent[GRIPPER_NAME] = self._command_gripper(float(target[6]))
            self._check_deadline(t0, "after the gripper command")
        return sent

    def _command_gripper(self, target: float) -> float:
        """Move the gripper to `target` (0 open ... 1 closed) when its Robotiq position changed;
        returns it."""
        raw = self.gripper.to_raw(target)
        if raw != self._gripper_raw_sent:
            self._gripper_call(self.gripper.move, target)
            self._gripper_raw_sent = raw
        return target

    def _freedrive_cycle(self, action: dict, state: URState, current: list[float], t0: float) -> dict:
        """`send_action` in freedrive: the arm is the operator's; check the action, move only the gripper."""
        self.safety.apply(action, current)  # keys, length, NaN (raises with nothing sent)
        wanted = np.array([float(action[key]) for key in JOINT_NAMES])
        gap = float(np.abs(wanted - state.q).max())
        if gap > self.config.freedrive_tolerance:
            raise ValueError(
                f"{self}: in freedrive the action's joints must be the measured ones, but they differ by "
                f"{gap:.3f} rad (freedrive_tolerance={self.config.freedrive_tolerance}); record with "
                "--teleop.type=affordtraj_ur7e_freedrive on this robot's address. Nothing was sent."
            )
        try:
            if not self._streaming:
                self.driver.start_freedrive()
                self._streaming = True
            self.driver.kick_watchdog()
        except ConnectionError as err:
            self._fail(ConnectionError(f"{self}: {err} The arm was stopped."))
        self._last_command_t = self._last_kick_t = time.monotonic()
        sent = dict(zip(JOINT_NAMES, map(float, state.q), strict=True))
        if self.gripper is not None:
            sent[GRIPPER_NAME] = self._command_gripper(min(max(float(action[GRIPPER_NAME]), 0.0), 1.0))
        self._check_deadline(t0, "after the gripper command")
        return sent

    # ------------------------------------------------------------------ faults
    def _require_ready(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        if self._fault is not None:
            raise type(self._fault)(
                f"{self} was stopped after an earlier fault ({self._fault}); disconnect and connect again."
            )

    def _fail(self, error: BaseException) -> NoReturn:
        """Stop the arm, remember the fault (the robot refuses further use) and raise it."""
        self.driver.stop()
        self._streaming = False
        self._fault = error
        logger.error("%s stopped the arm: %s", self, error)
        raise error

    def _read_state(self) -> URState:
        try:
            state = self.driver.read_state()
        except ConnectionError as err:
            self._fail(
                ConnectionError(f"{self}: {err} The arm was stopped; check the network, then reconnect.")
            )
        self._check_safety_state(state, during="operation")
        return state

    def _check_safety_state(self, state: URState, during: str) -> None:
        if state.emergency_stopped or state.protective_stopped:
            kind = "emergency stop" if state.emergency_stopped else "protective stop"
            error = SafetyStopError(
                f"{self}: the UR controller is in {kind} ({during}). "
                "Clear it on the teach pendant, then reconnect."
            )
            if during == "connect":
                raise error
            self._fail(error)

    def _check_deadline(self, t0: float, stage: str) -> None:
        elapsed = time.monotonic() - t0
        if elapsed > self.config.cycle_deadline_s:
            self._fail(
                ControlDeadlineError(
                    f"{self}: control cycle took {elapsed * 1000:.1f} ms ({stage}), over cycle_deadline_s="
                    f"{self.config.cycle_deadline_s} s; the arm was stopped."
                )
            )

    def _gripper_call(self, fn, *args):
        try:
            return fn(*args)
        except TimeoutError as err:
            self._fail(TimeoutError(f"{self}: {err} The arm was stopped."))
        except ConnectionError as err:
            self._fail(ConnectionError(f"{self}: {err} The arm was stopped."))

    def _check_tcp_model(self, state: URState) -> None:
        fk = forward_kinematics(state.q, self.config.tcp_offset)[:3, 3]
        gap = float(np.linalg.norm(fk - state.tcp_pose[:3]))
        if gap > self.config.tcp_check_tolerance:
            raise ValueError(
                f"{self}: the UR7e kinematics with tcp_offset={self.config.tcp_offset} put the TCP at "
                f"{fk.round(4)} but the controller reports {state.tcp_pose[:3].round(4)} "
                f"({gap * 1000:.1f} mm apart, tcp_check_tolerance={self.config.tcp_check_tolerance} m). "
                "Set `tcp_offset` to the teach pendant's active TCP (the workspace box is checked with it), "
                "or check that this is a UR5e/UR7e."
            )

    def _warn_clamped(self, wanted: np.ndarray, sent: np.ndarray) -> None:
        now = time.monotonic()
        if now - self._last_clamp_warning > _WARN_EVERY_S:
            self._last_clamp_warning = now
            logger.warning(
                "%s: target TCP leaves the workspace box %s..%s; joint target shortened from %s to %s.",
                self,
                self.config.workspace_lower,
                self.config.workspace_upper,
                wanted.round(4),
                sent.round(4),
            )

    # ------------------------------------------------------------------ keepalive
    def _keepalive_loop(self) -> None:
        """Feed the watchdog between commands; end servoing after `command_timeout_s` without a command.

        Kicks go through the driver's own lock only, so a slow (but bounded) control cycle cannot starve the
        watchdog, while a driver call that hangs does: the controller then stops the arm by itself.
        """
        period = 1.0 / self.config.watchdog_frequency
        while not self._keepalive_stop.wait(period / 4):
            if self._fault is not None:
                return
            try:
                # A command cycle in progress holds the lock: the arm is not idle then.
                if self._command_lock.acquire(blocking=False):
                    try:
                        idle = time.monotonic() - self._last_command_t
                        if self._streaming and idle > self.config.command_timeout_s:
                            self.driver.stop()
                            self._streaming = False
                            logger.info("%s: no command for %.2f s, servoing ended.", self, idle)
                    finally:
                        self._command_lock.release()
                now = time.monotonic()
                if now - self._last_kick_t >= period / 2:
                    self.driver.kick_watchdog()
                    self._last_kick_t = now
            except Exception as err:  # noqa: BLE001 - reported through the next call, never lost
                self.driver.stop()
                self._streaming = False
                self._fault = ConnectionError(
                    f"{self}: feeding the watchdog failed ({err}); the arm was stopped."
                )
                logger.error("%s", self._fault)
                return
