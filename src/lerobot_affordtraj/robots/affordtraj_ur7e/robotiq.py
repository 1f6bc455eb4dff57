"""Robotiq 2F / Hand-E gripper over the Robotiq URCap's ASCII socket protocol
(TCP 63352 on the UR controller).

Protocol (one request per line, one reply each):

* ``SET <VAR> <n> [<VAR> <n> ...]\\n`` -> ``ack``
* ``GET <VAR>\\n`` -> ``<VAR> <n>``

Variables used here: ``ACT`` activation request (1 = active), ``STA`` status (0 reset, 1 activating,
3 active), ``GTO`` go-to (1 = follow ``POS``), ``POS`` position (0 = open ... 255 = closed; on GET the
measured position), ``SPE`` speed and ``FOR`` force (0 ... 255), ``OBJ`` object detection (0 moving,
1 stopped on an object while opening, 2 stopped on an object while closing, 3 at the requested position).

Every reply has a timeout. After a timeout or a malformed reply the stream may be out of step, so the socket
is closed and later calls raise `ConnectionError` until `connect` is called again.
"""

import enum
import logging
import re
import socket
import threading
import time

logger = logging.getLogger(__name__)

_POLL_S = 0.05


class RobotiqObjectStatus(enum.IntEnum):
    """`GET OBJ`: how the last motion ended."""

    MOVING = 0
    OBJECT_WHILE_OPENING = 1
    OBJECT_WHILE_CLOSING = 2
    AT_POSITION = 3


class RobotiqGripper:
    """A Robotiq gripper on the URCap socket, with positions normalised to 0 = open ... 1 = closed.

    Args:
        host: Address of the socket server (the UR controller running the Robotiq URCap).
        port: Its TCP port (63352).
        timeout_s: Timeout [s] of the TCP connect and of every reply.
        activation_timeout_s: Longest wait [s] for `STA` = 3 after activation.
        speed: Speed 0 ... 255, set at connect.
        force: Force 0 ... 255, set at connect.
        open_raw: Robotiq position (0 ... 255) that maps to 0 (open).
        closed_raw: Robotiq position that maps to 1 (closed).
    """

    def __init__(
        self,
        host: str,
        port: int = 63352,
        *,
        timeout_s: float = 0.5,
        activation_timeout_s: float = 5.0,
        speed: int = 255,
        force: int = 100,
        open_raw: int = 0,
        closed_raw: int = 255,
    ):
        for name, value in (
            ("speed", speed),
            ("force", force),
            ("open_raw", open_raw),
            ("closed_raw", closed_raw),
        ):
            if not (isinstance(value, int) and 0 <= value <= 255):
                raise ValueError(f"Robotiq `{name}` must be an integer in 0 ... 255, got {value!r}.")
        if open_raw == closed_raw:
            raise ValueError("Robotiq `open_raw` and `closed_raw` must differ.")
        if not timeout_s > 0 or not activation_timeout_s > 0:
            raise ValueError("Robotiq timeouts must be > 0 s.")
        self.host = host
        self.port = int(port)
        self.timeout_s = float(timeout_s)
        self.activation_timeout_s = float(activation_timeout_s)
        self.speed = speed
        self.force = force
        self.open_raw = open_raw
        self.closed_raw = closed_raw
        self._sock: socket.socket | None = None
        self._buffer = b""
        self._lock = threading.Lock()

    def __str__(self) -> str:
        return f"Robotiq gripper at {self.host}:{self.port}"

    # --- units ---
    def to_raw(self, position: float) -> int:
        """Normalised position (0 open ... 1 closed, clipped) -> Robotiq units 0 ... 255."""
        x = min(max(float(position), 0.0), 1.0)
        return round(self.open_raw + x * (self.closed_raw - self.open_raw))

    def to_normalized(self, raw: int) -> float:
        """Robotiq units -> normalised position, clipped to [0, 1]."""
        x = (raw - self.open_raw) / (self.closed_raw - self.open_raw)
        return min(max(x, 0.0), 1.0)

    # --- connection ---
    @property
    def is_connected(self) -> bool:
        return self._sock is not None

    def connect(self, activate: bool = True) -> None:
        """Open the socket, make sure the gripper is active, set speed and force. Does not command a position.

        Args:
            activate: Activate an inactive gripper (its fingers run their calibration stroke). When False an
                inactive gripper raises.
        """
        if self._sock is not None:
            return
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as err:
            raise ConnectionError(
                f"{self} is not reachable within {self.timeout_s} s ({err}): is the Robotiq URCap installed "
                "and the gripper powered (the URCap's socket server must be running)?"
            ) from err
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buffer = b""
        try:
            if self.get("STA") != 3:
                if not activate:
                    raise ConnectionError(
                        f"{self} is not activated; "
                        "activate it from the pendant or set gripper_activate_on_connect."
                    )
                self.activate()
            self.set(SPE=self.speed, FOR=self.force)
        except BaseException:
            self.disconnect()
            raise

    def activate(self) -> None:
        """Activate the gripper (``SET ACT 1``) and wait for ``STA`` = 3."""
        if self.get("ACT") == 1:
            self.set(ACT=0)  # ACT is already requested but the gripper is not active (a fault): reset first.
        self.set(ACT=1)
        deadline = time.monotonic() + self.activation_timeout_s
        while True:
            status = self.get("STA")
            if status == 3:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{self} did not finish activating within {self.activation_timeout_s} s (STA={status}); "
                    "check the gripper's LED for a fault."
                )
            time.sleep(_POLL_S)

    def disconnect(self) -> None:
        """Close the socket; the gripper keeps its last command (an object stays gripped)."""
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    # --- commands ---
    def move(self, position: float) -> int:
        """Go to a normalised position (0 open ... 1 closed); returns the Robotiq units sent."""
        raw = self.to_raw(position)
        self.set(POS=raw, GTO=1)
        return raw

    def position(self) -> float:
        """Measured normalised position."""
        return self.to_normalized(self.get("POS"))

    def object_status(self) -> RobotiqObjectStatus:
        """How the last motion ended (`GET OBJ`)."""
        return RobotiqObjectStatus(self.get("OBJ"))

    # --- protocol ---
    def set(self, **variables: int) -> None:
        """``SET VAR n ...`` (one line, in the given order); waits for ``ack``."""
        command = "SET " + " ".join(f"{name} {int(value)}" for name, value in variables.items())
        self._request(command, re.compile(rb"\s*ack\s*"))

    def get(self, variable: str) -> int:
        """``GET VAR`` -> its integer value."""
        pattern = re.compile(rb"\s*" + re.escape(variable.encode()) + rb" (-?\d+)\s*")
        return int(self._request(f"GET {variable}", pattern).group(1))

    def _request(self, command: str, reply_pattern: re.Pattern) -> re.Match:
        with self._lock:
            if self._sock is None:
                raise ConnectionError(
                    f"{self} is not connected (or its connection was closed after an error)."
                )
            try:
                return self._exchange(self._sock, command, reply_pattern)
            except (OSError, ValueError):  # TimeoutError and ConnectionError are OSErrors
                self.disconnect()
                raise

    def _exchange(self, sock: socket.socket, command: str, reply_pattern: re.Pattern) -> re.Match:
        deadline = time.monotonic() + self.timeout_s
        try:
            sock.settimeout(self.timeout_s)
            sock.sendall(command.encode("ascii") + b"\n")
        except OSError as err:
            raise ConnectionError(f"{self}: sending {command!r} failed: {err}") from err
        while True:
            # A reply ends with a newline or, for servers that send none, is complete once it matches.
            line, sep, rest = self._buffer.partition(b"\n")
            match = reply_pattern.fullmatch(line)
            if sep or match:
                self._buffer = rest if sep else b""
                if match is None:
                    raise ConnectionError(f"{self} answered {line!r} to {command!r}.")
                return match
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"{self} did not answer {command!r} within {self.timeout_s} s.")
            try:
                sock.settimeout(remaining)
                chunk = sock.recv(256)
            except TimeoutError as err:
                raise TimeoutError(f"{self} did not answer {command!r} within {self.timeout_s} s.") from err
            except OSError as err:
                raise ConnectionError(f"{self}: reading the answer to {command!r} failed: {err}") from err
            if not chunk:
                raise ConnectionError(f"{self} closed the connection (after {command!r}).")
            self._buffer += chunk
