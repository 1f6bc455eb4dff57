"""`AffordTrajUR7eFreedrive`: the action of a hand-guided UR7e is its
own measured joints plus a typed gripper.

`lerobot-record` stores the teleoperator's action (not what the robot returns), so the joints have to come
from here: a read-only RTDE receive connection to the controller (`driver.RtdeURDriver`'s state reading,
with its stale-state check). The gripper target comes from lines on standard input (or a file / FIFO), read
by a thread that polls the descriptor, so neither `get_action` nor `disconnect` ever waits on the operator.
"""

import logging
import os
import select
import sys
import threading

from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from ...robots.affordtraj_ur7e.config_affordtraj_ur7e import GRIPPER_NAME, JOINT_NAMES
from ...robots.affordtraj_ur7e.driver import RtdeURDriver
from .config_affordtraj_ur7e_freedrive import AffordTrajUR7eFreedriveConfig

logger = logging.getLogger(__name__)

#: Gripper commands (a line, stripped, lower case) → target; "" toggles.
GRIPPER_COMMANDS = {"c": 1.0, "close": 1.0, "o": 0.0, "open": 0.0}


class _ReceiveOnly(RtdeURDriver):
    """The driver's state stream without its control interface (this process never commands the arm)."""

    @property
    def is_connected(self) -> bool:
        return self._receive is not None

    def connect(self) -> None:
        self._check_reachable()
        self._open_receive()

    def disconnect(self) -> None:
        self._close_receive()


class AffordTrajUR7eFreedrive(Teleoperator):
    """Joints from the arm itself (RTDE receive), gripper from typed commands (config docstring)."""

    config_class = AffordTrajUR7eFreedriveConfig
    name = "affordtraj_ur7e_freedrive"

    def __init__(self, config: AffordTrajUR7eFreedriveConfig, receive_factory=None):
        super().__init__(config)
        self.config = config
        self.state = _ReceiveOnly(
            config.robot_ip,
            servo_period=1.0,
            receive_frequency=config.receive_frequency,
            state_timeout_s=config.state_timeout_s,
            connect_timeout_s=config.connect_timeout_s,
            receive_factory=receive_factory,
        )
        self.gripper = float(config.gripper_start)
        self._lock = threading.Lock()
        self._reader: threading.Thread | None = None
        self._stop = threading.Event()
        self._fd: int | None = None
        self._owns_fd = False  # False for standard input (never closed here)

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys((*JOINT_NAMES, GRIPPER_NAME), float)

    @property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self.state.is_connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate: the joints are the controller's own."""

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected.")
        self.state.connect()
        path = self.config.gripper_commands_path
        try:
            # Non-blocking: a FIFO opens without a writer, and reads never block the reader thread.
            self._owns_fd = path != "-"
            self._fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK) if self._owns_fd else sys.stdin.fileno()
        except OSError as err:
            self.state.disconnect()
            raise FileNotFoundError(
                f"{self}: cannot open `gripper_commands_path` {path!r} ({err}); use '-' for the terminal."
            ) from err
        self._stop.clear()
        self._reader = threading.Thread(target=self._read_commands, name=f"{self}_gripper", daemon=True)
        self._reader.start()
        logger.info(
            "%s: guide the arm by hand; type c + Enter to close the gripper, o to open, Enter to toggle.",
            self,
        )

    def _lines(self):
        """Complete lines from the command descriptor until `disconnect` (polled every 0.1 s)."""
        pending = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.1)
            if not ready:
                continue
            try:
                data = os.read(self._fd, 4096)
            except BlockingIOError:
                continue
            if not data:  # EOF: a FIFO without a writer (one may open it again), or a closed terminal
                if not self._owns_fd:
                    return
                self._stop.wait(0.1)
                continue
            pending += data
            *lines, pending = pending.split(b"\n")
            yield from (line.decode(errors="replace") for line in lines)

    def _read_commands(self) -> None:
        for line in self._lines():
            command = line.strip().lower()
            with self._lock:
                if command in GRIPPER_COMMANDS:
                    self.gripper = GRIPPER_COMMANDS[command]
                elif command == "":
                    self.gripper = 1.0 - self.gripper
                else:
                    logger.warning("%s: unknown gripper command %r (c, o or an empty line).", self, command)
                    continue
            logger.info("%s: gripper target %s", self, "closed" if self.gripper else "open")

    def get_action(self) -> dict[str, float]:
        if not self.is_connected:
            raise DeviceNotConnectedError(f"{self} is not connected. Run `.connect()` first.")
        q = self.state.read_state().q
        with self._lock:
            gripper = self.gripper
        return {**{key: float(v) for key, v in zip(JOINT_NAMES, q, strict=True)}, GRIPPER_NAME: gripper}

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """No feedback (the operator holds the arm)."""

    def disconnect(self) -> None:
        self.state.disconnect()
        self._stop.set()
        if self._reader is not None:
            self._reader.join(timeout=1.0)
            self._reader = None
        if self._fd is not None and self._owns_fd:
            os.close(self._fd)
        self._fd = None
