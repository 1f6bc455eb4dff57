"""A fake UR controller RTDE server (protocol v2) for the real `rtde_receive.RTDEReceiveInterface`.

It runs in a separate *process* (ur_rtde's constructor holds the GIL while it waits for the first data
package, so a server thread in the test process would never get to send it) and listens on `<host>:30004`, the
port ur_rtde hard-codes. Each fake gets its own loopback address (`127.x.y.z`, all routed to `lo` on Linux),
so parallel test runs never collide on the fixed port.

What it speaks (RTDE protocol v2, big-endian, every package = uint16
size incl. header + uint8 type + payload):

* ``V`` request protocol version (uint16)            -> ``V`` uint8 accepted (1 for version 2)
* ``v`` get controller version                      -> ``v`` 4 x uint32 (major, minor, bugfix, build)
* ``O`` setup outputs (float64 frequency + names)   -> ``O`` uint8 recipe id + comma separated types
* ``I`` setup inputs (names)                        -> ``I`` uint8 recipe id + comma separated types
* ``S`` start                                       -> ``S`` uint8 success, then ``U`` data packages stream
* ``P`` pause                                       -> ``P`` uint8 success, streaming stops

ur_rtde joins the names with a trailing comma (``"timestamp,actual_q,"``): the empty last entry is not a
variable and must not get a type (answering an extra ``NOT_FOUND`` makes ur_rtde crash). Unknown variables
get ``NOT_FOUND`` like a real controller.

The robot state (joint positions/velocities, safety status bits) lives in shared memory the test process
writes; the TCP pose is computed here with the product-of-exponentials UR5e/UR7e kinematics, a formulation
independent of the Denavit-Hartenberg code under test, plus the configured TCP offset.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import random
import select
import signal
import socket
import struct
import threading
import time
from typing import Self

import numpy as np

RTDE_PORT = 30004

# --- package types ---
REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

#: struct format of each RTDE data type.
TYPE_FORMATS = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}

#: The controller's types of the output variables this fake knows.
OUTPUT_TYPES = {
    "timestamp": "DOUBLE",
    "target_q": "VECTOR6D",
    "target_qd": "VECTOR6D",
    "actual_q": "VECTOR6D",
    "actual_qd": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D",
    "actual_TCP_speed": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D",
    "robot_mode": "INT32",
    "safety_mode": "INT32",
    "runtime_state": "UINT32",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "speed_scaling": "DOUBLE",
}

# safety_status_bits (UR RTDE guide): bit 0 normal mode, bit 2 protective stop, bit 7 emergency stop.
SAFETY_NORMAL_BIT = 1 << 0
SAFETY_PROTECTIVE_STOP_BIT = 1 << 2
SAFETY_EMERGENCY_STOP_BIT = 1 << 7

CONTROLLER_VERSION = (5, 22, 0, 0)  # PolyScope 5.22 (the first release with UR7e support)

# --- UR5e/UR7e kinematics as product of exponentials (home configuration q = 0) ---
_D1, _A2, _A3, _D4, _D5, _D6 = 0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]], dtype=float)


def _exp_twist(w, v, theta):
    """exp([S] theta) for a unit-rotation screw S = (w, v)."""
    w = np.asarray(w, dtype=float)
    v = np.asarray(v, dtype=float)
    k = _skew(w)
    rot = np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * k @ k
    trans = (np.eye(3) * theta + (1 - math.cos(theta)) * k + (theta - math.sin(theta)) * k @ k) @ v
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = trans
    return out


def _screw(w, point):
    w = np.asarray(w, dtype=float)
    return w, -np.cross(w, np.asarray(point, dtype=float))


# Joint axes and a point on each axis at q = 0, base frame (all joints of a UR arm are revolute).
_SCREWS = [
    _screw([0, 0, 1], [0, 0, 0]),
    _screw([0, -1, 0], [0, 0, _D1]),
    _screw([0, -1, 0], [_A2, 0, _D1]),
    _screw([0, -1, 0], [_A2 + _A3, 0, _D1]),
    _screw([0, 0, -1], [_A2 + _A3, -_D4, 0]),
    _screw([0, -1, 0], [_A2 + _A3, 0, _D1 - _D5]),
]
# Flange pose at q = 0.
_M_HOME = np.array(
    [
        [1.0, 0.0, 0.0, _A2 + _A3],
        [0.0, 0.0, -1.0, -_D4 - _D6],
        [0.0, 1.0, 0.0, _D1 - _D5],
        [0.0, 0.0, 0.0, 1.0],
    ]
)


def _rotvec_to_matrix(rv):
    rv = np.asarray(rv, dtype=float)
    theta = float(np.linalg.norm(rv))
    if theta < 1e-12:
        return np.eye(3)
    k = _skew(rv / theta)
    return np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * k @ k


def _matrix_to_rotvec(rot):
    cos_t = max(-1.0, min(1.0, (np.trace(rot) - 1) / 2))
    theta = math.acos(cos_t)
    if theta < 1e-9:
        return np.zeros(3)
    if math.pi - theta < 1e-6:
        # Near 180 degrees: axis from the diagonal of (R + I) / 2.
        b = (rot + np.eye(3)) / 2
        axis = np.sqrt(np.clip(np.diag(b), 0, None))
        i = int(np.argmax(axis))
        axis = b[:, i] / math.sqrt(b[i, i])
        return axis * theta
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]) / (
        2 * math.sin(theta)
    )
    return axis * theta


def tcp_pose(q, tcp_offset=(0, 0, 0, 0, 0, 0)) -> list[float]:
    """[x y z rx ry rz] of the TCP (flange * offset) for joints q, as the controller's actual_TCP_pose."""
    t = np.eye(4)
    for (w, v), theta in zip(_SCREWS, q, strict=True):
        t = t @ _exp_twist(w, v, float(theta))
    t = t @ _M_HOME
    off = np.eye(4)
    off[:3, :3] = _rotvec_to_matrix(tcp_offset[3:])
    off[:3, 3] = tcp_offset[:3]
    t = t @ off
    return [*t[:3, 3].tolist(), *_matrix_to_rotvec(t[:3, :3]).tolist()]


# --- wire helpers ---
def _package(kind: int, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", len(payload) + 3, kind) + payload


def _recv_exact(conn: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = conn.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("client closed the connection")
        buf += chunk
    return buf


def _recv_package(conn: socket.socket) -> tuple[int, bytes]:
    size, kind = struct.unpack(">HB", _recv_exact(conn, 3))
    return kind, _recv_exact(conn, size - 3)


def _split_names(payload: bytes) -> list[str]:
    """Variable names of a setup request; drops the empty entry after ur_rtde's trailing comma."""
    return [n for n in payload.decode("ascii").split(",") if n]


class _Shared:
    """State shared between the test process (writer) and the server process (reader)."""

    def __init__(self, ctx, q0, tcp_offset):
        self.q = ctx.Array("d", list(q0))
        self.qd = ctx.Array("d", [0.0] * 6)
        self.safety_bits = ctx.Value("I", SAFETY_NORMAL_BIT)
        self.tcp_offset = ctx.Array("d", list(tcp_offset))
        self.freeze = ctx.Value(
            "b", 0
        )  # 1: keep the connection open but stop sending data (a hung controller)
        self.connections = ctx.Value("i", 0)
        self.ready = ctx.Event()
        self.stop = ctx.Event()


def _serve_client(conn: socket.socket, shared: _Shared, t0: float) -> None:
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    names: list[str] = []
    fmt = ">B"
    frequency = 125.0
    streaming = False
    next_send = time.monotonic()
    try:
        while not shared.stop.is_set():
            timeout = max(0.0, next_send - time.monotonic()) if streaming else 0.05
            readable, _, _ = select.select([conn], [], [], timeout)
            if readable:
                kind, payload = _recv_package(conn)
                if kind == REQUEST_PROTOCOL_VERSION:
                    (version,) = struct.unpack(">H", payload)
                    conn.sendall(_package(REQUEST_PROTOCOL_VERSION, struct.pack(">B", int(version == 2))))
                elif kind == GET_URCONTROL_VERSION:
                    conn.sendall(_package(GET_URCONTROL_VERSION, struct.pack(">IIII", *CONTROLLER_VERSION)))
                elif kind == SETUP_OUTPUTS:
                    (frequency,) = struct.unpack(">d", payload[:8])
                    names = _split_names(payload[8:])
                    types = [OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
                    if "NOT_FOUND" not in types:
                        fmt = ">B" + "".join(TYPE_FORMATS[t] for t in types)
                    conn.sendall(_package(SETUP_OUTPUTS, struct.pack(">B", 1) + ",".join(types).encode()))
                elif kind == SETUP_INPUTS:
                    types = ["NOT_FOUND" for _ in _split_names(payload)]  # no input registers in this fake
                    conn.sendall(_package(SETUP_INPUTS, struct.pack(">B", 0) + ",".join(types).encode()))
                elif kind == START:
                    ok = bool(names) and fmt != ">B"
                    conn.sendall(_package(START, struct.pack(">B", int(ok))))
                    streaming = ok
                    next_send = time.monotonic()
                elif kind == PAUSE:
                    streaming = False
                    conn.sendall(_package(PAUSE, struct.pack(">B", 1)))
                continue
            if streaming and not shared.freeze.value and time.monotonic() >= next_send:
                conn.sendall(_package(DATA_PACKAGE, struct.pack(fmt, 1, *_values(names, shared, t0))))
                next_send += 1.0 / frequency
                if next_send < time.monotonic() - 0.1:  # fell far behind (busy CPU): do not burst
                    next_send = time.monotonic()
            elif streaming and shared.freeze.value:
                next_send = time.monotonic() + 1.0 / frequency
    except (ConnectionError, OSError):
        pass
    finally:
        conn.close()


def _values(names: list[str], shared: _Shared, t0: float) -> list:
    q = list(shared.q[:])
    bits = int(shared.safety_bits.value)
    out: list = []
    for name in names:
        if name == "timestamp":
            out.append(time.monotonic() - t0)
        elif name in ("actual_q", "target_q"):
            out.extend(q)
        elif name in ("actual_qd", "target_qd"):
            out.extend(shared.qd[:])
        elif name in ("actual_TCP_pose", "target_TCP_pose"):
            out.extend(tcp_pose(q, list(shared.tcp_offset[:])))
        elif name == "actual_TCP_speed":
            out.extend([0.0] * 6)
        elif name == "robot_mode":
            out.append(7)  # ROBOT_MODE_RUNNING
        elif name == "safety_mode":
            out.append(3 if bits & SAFETY_PROTECTIVE_STOP_BIT else 1)  # PROTECTIVE_STOP / NORMAL
        elif name == "runtime_state":
            out.append(2)  # PLAYING
        elif name == "robot_status_bits":
            out.append(0b11)  # power on, program running
        elif name == "safety_status_bits":
            out.append(bits)
        elif name == "speed_scaling":
            out.append(1.0)
    return out


def _server_main(host: str, shared: _Shared) -> None:
    signal.signal(signal.SIGTERM, lambda *_: shared.stop.set())
    t0 = time.monotonic()
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((host, RTDE_PORT))
    listener.listen(4)
    shared.ready.set()
    threads = []
    try:
        while not shared.stop.is_set():
            readable, _, _ = select.select([listener], [], [], 0.05)
            if readable:
                conn, _ = listener.accept()
                shared.connections.value += 1
                th = threading.Thread(target=_serve_client, args=(conn, shared, t0), daemon=True)
                th.start()
                threads.append(th)
    finally:
        listener.close()
        for th in threads:
            th.join(timeout=1.0)


class FakeRTDEServer:
    """Handle on a fake UR controller process serving RTDE on `host`:30004.

    Args:
        q0: (6,) initial joint positions [rad].
        tcp_offset: (6,) TCP offset from the flange (x y z rx ry rz), as set on the teach pendant.
    """

    def __init__(self, q0=(0.0, -1.57, 1.57, -1.57, -1.57, 0.0), tcp_offset=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)):
        self._ctx = mp.get_context("spawn")
        self.shared = _Shared(self._ctx, q0, tcp_offset)
        self.host = ""
        self.process: mp.Process | None = None

    def start(self, timeout: float = 30.0) -> FakeRTDEServer:
        rng = random.Random(os.getpid() ^ time.monotonic_ns())
        for _ in range(20):
            host = f"127.{rng.randint(1, 254)}.{rng.randint(1, 254)}.{rng.randint(1, 254)}"
            probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                probe.bind((host, RTDE_PORT))
            except OSError:
                continue
            finally:
                probe.close()
            self.host = host
            break
        else:
            raise RuntimeError("no free loopback address for the fake RTDE server")
        self.process = self._ctx.Process(target=_server_main, args=(self.host, self.shared), daemon=True)
        self.process.start()
        if not self.shared.ready.wait(timeout):
            self.close()
            raise RuntimeError(f"fake RTDE server did not start within {timeout} s")
        return self

    # --- state the test controls ---
    def set_q(self, q) -> None:
        self.shared.q[:] = [float(v) for v in q]

    def set_protective_stop(self, on: bool = True) -> None:
        bits = SAFETY_PROTECTIVE_STOP_BIT if on else SAFETY_NORMAL_BIT
        self.shared.safety_bits.value = bits

    def set_emergency_stop(self, on: bool = True) -> None:
        self.shared.safety_bits.value = SAFETY_EMERGENCY_STOP_BIT if on else SAFETY_NORMAL_BIT

    def freeze(self, on: bool = True) -> None:
        """Keep the connection open but stop streaming (a controller that hangs)."""
        self.shared.freeze.value = int(on)

    @property
    def connections(self) -> int:
        return int(self.shared.connections.value)

    def kill(self) -> None:
        """SIGKILL the controller process: its sockets close at once, as on a
        pulled cable / crashed controller."""
        if self.process is not None and self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5.0)

    def close(self) -> None:
        if self.process is None:
            return
        if self.process.is_alive():
            self.shared.stop.set()
            self.process.join(timeout=5.0)
        if self.process.is_alive():
            self.kill()
        self.process = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
