"""The UR arm behind a small driver interface, and its ur_rtde implementation.

`URDriver` is everything the follower needs from the arm: connect, read the state, stream servoJ targets at a
fixed period, stop, keep the controller's watchdog fed, disconnect. `RtdeURDriver` implements it with ur_rtde:
`RTDEReceiveInterface` for the state and `RTDEControlInterface` for commands. ur_rtde is imported only when
the driver connects.

Failure contract (the follower relies on it): a lost connection, a state that stops updating or a command the
controller refuses raises `ConnectionError` naming what happened; nothing here retries silently.
"""

import abc
import importlib
import logging
import math
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

#: RTDE port of every UR controller (ur_rtde hard-codes it too).
RTDE_PORT = 30004
#: Output variables the receive interface subscribes to (`safety_status_bits` backs the stop flags).
RTDE_VARIABLES = ("timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "safety_status_bits")

_INSTALL_HINT = "pip install 'lerobot_policy_affordtraj[robots]'"


@dataclass(frozen=True)
class URState:
    """One reading of the arm.

    Attributes:
        q: (6,) joint positions [rad].
        qd: (6,) joint velocities [rad/s].
        tcp_pose: (6,) TCP pose in the base frame ``[x y z rx ry rz]`` (m, rotation vector), as
            `getActualTCPPose` reports it.
        protective_stopped: The controller is in protective stop.
        emergency_stopped: The controller is in emergency stop.
        timestamp: Controller time [s] of the reading (seconds since the controller started).
    """

    q: np.ndarray
    qd: np.ndarray
    tcp_pose: np.ndarray
    protective_stopped: bool
    emergency_stopped: bool
    timestamp: float


class URDriver(abc.ABC):
    """What the follower needs from a UR arm. Every call returns or raises within a bounded time."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the state stream and the command channel. Must not move the arm."""

    @abc.abstractmethod
    def read_state(self) -> URState:
        """Latest state; `ConnectionError` if the connection is gone or the state stopped updating."""

    @abc.abstractmethod
    def wait_for_period(self) -> None:
        """Block until one servo period has passed since the previous `servo_j` (at most one period)."""

    @abc.abstractmethod
    def servo_j(self, q: np.ndarray) -> None:
        """Stream one joint target q (6,) [rad] (servoJ for one servo period)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """End servoing (and freedrive) and decelerate the arm to rest. Never raises (it is called while
        handling faults)."""

    @abc.abstractmethod
    def start_freedrive(self) -> None:
        """Let an operator move the arm by hand (the controller's teach mode) until `stop`."""

    @abc.abstractmethod
    def arm_watchdog(self, min_frequency: float) -> None:
        """Make the controller stop the arm when it hears from us less often than `min_frequency` Hz."""

    @abc.abstractmethod
    def kick_watchdog(self) -> None:
        """Feed the watchdog."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Close every channel (after `stop`). Never raises; safe to call twice."""


def _import_ur_rtde(module: str):
    """`rtde_receive` / `rtde_control`, or an ImportError that names the fix."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(f"The UR7e follower needs ur_rtde (`{module}`): {_INSTALL_HINT}") from err


def _rtde_receive_factory(host: str, frequency: float, variables: list[str]):
    return _import_ur_rtde("rtde_receive").RTDEReceiveInterface(host, frequency, variables)


def _rtde_control_factory(host: str, frequency: float, use_external_control_urcap: bool):
    cls = _import_ur_rtde("rtde_control").RTDEControlInterface
    flags = cls.FLAG_USE_EXT_UR_CAP if use_external_control_urcap else cls.FLAG_UPLOAD_SCRIPT
    return cls(host, frequency, flags)


class RtdeURDriver(URDriver):
    """`URDriver` over ur_rtde.

    Args:
        host: UR controller address.
        servo_period: Seconds per servoJ command; also the period `wait_for_period` paces to (the control
            interface is created at ``1 / servo_period`` Hz, which sets ur_rtde's `waitPeriod`).
        receive_frequency: RTDE state streaming rate [Hz].
        lookahead_time: servoJ lookahead [s].
        gain: servoJ gain.
        state_timeout_s: A state whose controller timestamp has not advanced for this long [s] means the
            connection is lost (ur_rtde keeps returning the last values after a silent drop).
        connect_timeout_s: Timeout [s] of the reachability check before ur_rtde connects (ur_rtde's own
            connect has no timeout).
        use_external_control_urcap: Use the ExternalControl URCap instead of uploading the control script.
        receive_factory: ``(host, frequency, variables) -> RTDEReceiveInterface``; the default builds
            ur_rtde's.
        control_factory: ``(host, frequency, use_external_control_urcap) -> RTDEControlInterface``.
    """

    def __init__(
        self,
        host: str,
        *,
        servo_period: float,
        receive_frequency: float = 500.0,
        lookahead_time: float = 0.1,
        gain: float = 300.0,
        state_timeout_s: float = 0.2,
        connect_timeout_s: float = 5.0,
        use_external_control_urcap: bool = False,
        receive_factory: Callable | None = None,
        control_factory: Callable | None = None,
    ):
        self.host = host
        self.servo_period = float(servo_period)
        self.receive_frequency = float(receive_frequency)
        self.lookahead_time = float(lookahead_time)
        self.gain = float(gain)
        self.state_timeout_s = float(state_timeout_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.use_external_control_urcap = use_external_control_urcap
        self._receive_factory = receive_factory or _rtde_receive_factory
        self._control_factory = control_factory or _rtde_control_factory
        self._receive = None
        self._control = None
        # ur_rtde's interfaces are not thread safe; the follower's watchdog keepalive calls from a thread.
        self._lock = threading.RLock()
        self._t_cycle = None
        self._freedrive = False
        self._last_timestamp: float | None = None
        self._last_change = 0.0

    # --- connection ---
    @property
    def is_connected(self) -> bool:
        return self._receive is not None and self._control is not None

    def _check_reachable(self) -> None:
        try:
            with socket.create_connection((self.host, RTDE_PORT), timeout=self.connect_timeout_s):
                pass
        except OSError as err:
            raise ConnectionError(
                f"UR controller {self.host}:{RTDE_PORT} is not reachable within {self.connect_timeout_s} s "
                f"({err}). Check `robot_ip`, the network cable, and that the robot is powered on."
            ) from err

    def connect(self) -> None:
        with self._lock:
            if self.is_connected:
                return
            # A missing SDK is reported before anything touches the network.
            if self._receive_factory is _rtde_receive_factory:
                _import_ur_rtde("rtde_receive")
            if self._control_factory is _rtde_control_factory:
                _import_ur_rtde("rtde_control")
            self._check_reachable()
            self._open_receive()
            try:
                self._control = self._control_factory(
                    self.host, 1.0 / self.servo_period, self.use_external_control_urcap
                )
            except Exception as err:
                self._close_receive()
                if isinstance(err, ImportError):
                    raise
                raise ConnectionError(
                    f"RTDE control interface to {self.host} failed: {err}. Put the robot in "
                    "remote control mode (or set external_control_urcap=True and start the "
                    "ExternalControl program on the pendant)."
                ) from err
            self._t_cycle = None
            self._last_timestamp = None

    def _open_receive(self) -> None:
        """Open the RTDE state stream (ConnectionError if the controller refuses it)."""
        try:
            self._receive = self._receive_factory(self.host, self.receive_frequency, list(RTDE_VARIABLES))
        except ImportError:
            raise
        except Exception as err:
            raise ConnectionError(f"RTDE receive interface to {self.host} failed: {err}") from err

    # --- state ---
    def read_state(self) -> URState:
        receive = self._receive
        if receive is None:
            raise ConnectionError(f"UR driver for {self.host} is not connected.")
        if not receive.isConnected():
            raise ConnectionError(f"The RTDE connection to the UR controller {self.host} was lost.")
        try:
            q = np.asarray(receive.getActualQ(), dtype=np.float64)
            qd = np.asarray(receive.getActualQd(), dtype=np.float64)
            tcp = np.asarray(receive.getActualTCPPose(), dtype=np.float64)
            timestamp = float(receive.getTimestamp())
            protective = bool(receive.isProtectiveStopped())
            emergency = bool(receive.isEmergencyStopped())
        except Exception as err:
            raise ConnectionError(
                f"Reading the state of the UR controller {self.host} failed: {err}"
            ) from err
        if (
            q.shape != (6,)
            or qd.shape != (6,)
            or tcp.shape != (6,)
            or not (np.all(np.isfinite(q)) and np.all(np.isfinite(tcp)))
        ):
            raise ConnectionError(
                f"The UR controller {self.host} sent a malformed state "
                f"(q={q}, tcp={tcp}); is it a 6-joint arm?"
            )
        now = time.monotonic()
        if timestamp != self._last_timestamp:
            self._last_timestamp = timestamp
            self._last_change = now
        elif now - self._last_change > self.state_timeout_s:
            raise ConnectionError(
                f"No new state from the UR controller {self.host} for {now - self._last_change:.3f} s "
                f"(state_timeout_s={self.state_timeout_s}); the connection is stalled."
            )
        return URState(q, qd, tcp, protective, emergency, timestamp)

    # --- commands ---
    def wait_for_period(self) -> None:
        with self._lock:
            if self._control is not None and self._t_cycle is not None:
                self._control.waitPeriod(self._t_cycle)

    def servo_j(self, q: np.ndarray) -> None:
        q = [float(v) for v in np.asarray(q, dtype=np.float64).reshape(6)]
        if not all(math.isfinite(v) for v in q):
            raise ValueError(f"servo_j: non-finite joint target {q}; nothing was sent.")
        with self._lock:
            control = self._require_control()
            self._t_cycle = control.initPeriod()
            try:
                ok = control.servoJ(q, 0.0, 0.0, self.servo_period, self.lookahead_time, self.gain)
            except Exception as err:
                raise ConnectionError(f"servoJ to the UR controller {self.host} failed: {err}") from err
            if ok is False:
                raise ConnectionError(
                    f"The UR controller {self.host} refused servoJ (is the control script still running? a "
                    "protective stop or the watchdog ends it; reconnect)."
                )

    def stop(self) -> None:
        with self._lock:
            self._t_cycle = None
            if self._control is None:
                return
            calls = ["servoStop"] + (["endTeachMode"] if self._freedrive else [])
            self._freedrive = False
            for name in calls:
                try:
                    getattr(self._control, name)()
                except Exception as err:  # noqa: BLE001 - stop must never raise while handling another fault
                    logger.error("%s on the UR controller %s failed: %s", name, self.host, err)

    def start_freedrive(self) -> None:
        with self._lock:
            try:
                ok = self._require_control().teachMode()
            except Exception as err:
                raise ConnectionError(f"teachMode on the UR controller {self.host} failed: {err}") from err
            if ok is False:
                raise ConnectionError(f"The UR controller {self.host} refused teachMode (freedrive).")
            self._freedrive = True

    def arm_watchdog(self, min_frequency: float) -> None:
        with self._lock:
            try:
                ok = self._require_control().setWatchdog(float(min_frequency))
            except Exception as err:
                raise ConnectionError(f"setWatchdog on the UR controller {self.host} failed: {err}") from err
            if ok is False:
                raise ConnectionError(f"The UR controller {self.host} refused setWatchdog({min_frequency}).")

    def kick_watchdog(self) -> None:
        with self._lock:
            try:
                ok = self._require_control().kickWatchdog()
            except Exception as err:
                raise ConnectionError(f"kickWatchdog on the UR controller {self.host} failed: {err}") from err
            if ok is False:
                raise ConnectionError(
                    f"The UR controller {self.host} refused kickWatchdog (control script ended?)."
                )

    def _require_control(self):
        if self._control is None:
            raise ConnectionError(f"UR driver for {self.host} is not connected.")
        return self._control

    # --- teardown ---
    def _close_receive(self) -> None:
        receive, self._receive = self._receive, None
        if receive is not None:
            try:
                receive.disconnect()
            except Exception as err:  # noqa: BLE001
                logger.warning("Closing the RTDE receive interface to %s failed: %s", self.host, err)

    def disconnect(self) -> None:
        with self._lock:
            control, self._control = self._control, None
            if control is not None:
                for name in ("stopScript", "disconnect"):
                    try:
                        getattr(control, name)()
                    except Exception as err:  # noqa: BLE001
                        logger.warning("%s on the UR controller %s failed: %s", name, self.host, err)
            self._close_receive()
            self._t_cycle = None
