"""A fake Robotiq URCap socket server (ASCII protocol, what the gripper's URCap serves on TCP 63352).

Speaks ``SET VAR n [VAR n ...]\\n`` -> ``ack`` and ``GET VAR\\n`` -> ``VAR n\\n`` (like the URCap: the ack has
no newline, GET answers end with one). Simulates activation (``ACT`` 1 -> ``STA`` 1 for `activation_s`, then
3) and finger motion towards the requested ``POS`` at a speed set by ``SPE``; ``OBJ`` reports 0 while moving
and 3 at the target. Runs on a thread in the test process (plain sockets, nothing blocks the GIL), on a free
port.

`mute()` makes it keep the connection but stop answering (a gripper that hangs); `commands` logs every line.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from typing import Self

#: Finger travel per second at SPE = 255 (Robotiq units; a 2F-85 closes in about 0.7 s at full speed).
FULL_SPEED_UNITS_PER_S = 400.0


class FakeRobotiq:
    def __init__(self, *, active: bool = False, position: int = 0, activation_s: float = 0.05):
        self.variables = {
            "ACT": int(active),
            "STA": 3 if active else 0,
            "GTO": 0,
            "PRE": position,
            "SPE": 255,
            "FOR": 150,
            "OBJ": 3,
            "FLT": 0,
            "ATR": 0,
        }
        self.position = float(position)
        self.activation_s = activation_s
        self.commands: list[str] = []
        self.host = "127.0.0.1"
        self.port = 0
        self._muted = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._activated_at: float | None = None
        self._last_update = time.monotonic()
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._clients: list[socket.socket] = []

    # --- simulation ---
    def _update(self) -> None:
        now = time.monotonic()
        dt, self._last_update = now - self._last_update, now
        v = self.variables
        if self._activated_at is not None and now - self._activated_at >= self.activation_s:
            v["STA"], self._activated_at = 3, None
        if v["STA"] == 3 and v["GTO"] == 1:
            step = FULL_SPEED_UNITS_PER_S * max(v["SPE"], 1) / 255 * dt
            delta = v["PRE"] - self.position
            self.position = (
                float(v["PRE"]) if abs(delta) <= step else self.position + step * (1 if delta > 0 else -1)
            )
        v["OBJ"] = 3 if abs(v["PRE"] - self.position) < 0.5 or v["GTO"] == 0 else 0

    def _handle(self, line: str) -> bytes:
        with self._lock:
            self.commands.append(line)
            self._update()
            words = line.split()
            if len(words) >= 3 and words[0] == "SET" and len(words) % 2 == 1:
                for name, value in zip(words[1::2], words[2::2], strict=True):
                    value = int(value)
                    if name == "POS":
                        self.variables["PRE"] = max(0, min(255, value))
                    elif name == "ACT":
                        self.variables["ACT"] = value
                        if value == 0:
                            self.variables["STA"], self.variables["GTO"], self._activated_at = 0, 0, None
                        elif self.variables["STA"] != 3:
                            self.variables["STA"], self._activated_at = 1, time.monotonic()
                    else:
                        self.variables[name] = value
                return b"ack"
            if len(words) == 2 and words[0] == "GET":
                name = words[1]
                value = round(self.position) if name == "POS" else self.variables.get(name)
                if value is not None:
                    return f"{name} {value}\n".encode()
            return b"?\n"

    # --- server ---
    def start(self) -> FakeRobotiq:
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind((self.host, 0))
        self._listener.listen(4)
        self.port = self._listener.getsockname()[1]
        self._thread = threading.Thread(target=self._serve, name="fake-robotiq", daemon=True)
        self._thread.start()
        return self

    def _serve(self) -> None:
        buffers: dict[socket.socket, bytes] = {}
        while not self._stop.is_set():
            readable, _, _ = select.select([self._listener, *buffers], [], [], 0.02)
            for sock in readable:
                if sock is self._listener:
                    conn, _ = sock.accept()
                    buffers[conn] = b""
                    self._clients.append(conn)
                    continue
                try:
                    chunk = sock.recv(1024)
                except OSError:
                    chunk = b""
                if not chunk:
                    buffers.pop(sock)
                    sock.close()
                    continue
                buffers[sock] += chunk
                while b"\n" in buffers[sock]:
                    line, buffers[sock] = buffers[sock].split(b"\n", 1)
                    reply = self._handle(line.decode().strip())
                    if not self._muted.is_set():
                        sock.sendall(reply)
        for sock in buffers:
            sock.close()

    def mute(self, on: bool = True) -> None:
        """Keep the connection open but stop answering."""
        if on:
            self._muted.set()
        else:
            self._muted.clear()

    def measured(self) -> int:
        with self._lock:
            self._update()
            return round(self.position)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()
