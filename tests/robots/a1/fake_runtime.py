"""An in-process fake Galaxea A1 Runtime: the protocol package's servicer on a real gRPC unix-socket server.

It behaves like the real runtime's robot service at the wire (as `galaxea-a1-runtime` enforces it):
`Describe` gives a `galaxea-a1` manifest (joint action limits, gripper 0..1); `Open` gives OBSERVE sessions
and one exclusive COMMAND session (RESOURCE_EXHAUSTED for a second one) with a lease and a command timeout;
every call on a session renews its lease; an idle COMMAND session is closed after the command timeout
(motion disabled, the arm holds) whatever the heartbeats; `Command` requires the COMMAND session, sequence
= previous + 1 starting at 1, a positive increasing timestamp and values inside the manifest (else
FAILED_PRECONDITION, nothing moves); the first `Command` of a session enables motion; closing the command
session disables motion.

The simulated arm follows every accepted command at once. Everything that reached the fake is recorded so
tests can check what the real follower sent. `stall` makes an RPC answer late (missed deadlines).
"""

import threading
import time
import uuid
from concurrent import futures
from dataclasses import dataclass, field

import grpc
from galaxea_a1_protocol.codec import manifest_to_proto, values_from_proto, values_to_proto
from galaxea_a1_protocol.contracts import (
    A1_CONTROL_FEATURE_NAMES,
    FeatureSpec,
    RuntimeContractError,
    RuntimeManifest,
)
from galaxea_a1_protocol.types import PROTOCOL_VERSION
from galaxea_a1_protocol.v1 import a1_runtime_pb2 as pb
from galaxea_a1_protocol.v1 import a1_runtime_pb2_grpc as pb_grpc
from google.protobuf.empty_pb2 import Empty

JOINTS = A1_CONTROL_FEATURE_NAMES[:6]
GRIPPER = A1_CONTROL_FEATURE_NAMES[6]
LOWER = (-2.8798, -0.1, -3.3161, -2.8798, -1.6581, -2.8798)
UPPER = (2.8798, 3.2289, 0.0, 2.8798, 1.6581, 2.8798)
#: Observation names the fake uses when it reports the TCP pose.
TCP_NAMES = ("tcp_x_mm", "tcp_y_mm", "tcp_z_mm", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz")


@dataclass
class Session:
    mode: int
    last_seen: float
    last_command: float | None = None
    sequence: int = 0
    timestamp_ns: int = 0


@dataclass
class ReceivedCommand:
    session_id: str
    sequence: int
    sent_monotonic_ns: int
    values: dict


@dataclass(eq=False)
class FakeA1Runtime(pb_grpc.A1RuntimeServiceServicer):
    """Servicer state: the simulated arm, the sessions and everything received."""

    lower: tuple = LOWER
    upper: tuple = UPPER
    lease_timeout_s: float = 1.0
    command_timeout_s: float = 0.75
    report_tcp: bool = False
    action_names: tuple = A1_CONTROL_FEATURE_NAMES
    health_status: str = "healthy"
    joints: list = field(default_factory=lambda: [0.0, 0.5, -0.5, 0.0, 0.3, 0.0])
    gripper: float = 1.0  # runtime normalised stroke: 1 = fully open
    tcp_pose: tuple = (300.0, -20.0, 250.0, -0.5, 0.5, -0.5, 0.5)  # mm + a qw < 0 quaternion

    def __post_init__(self):
        self.lock = threading.RLock()
        self.sessions: dict[str, Session] = {}
        self.command_owner: str | None = None
        self.motion_enabled = False
        self.opened: list[tuple[str, int]] = []
        self.closed: list[str] = []
        self.expired: list[str] = []
        self.commands: list[ReceivedCommand] = []
        self.rejected: list[str] = []
        self.heartbeats = 0
        self.stalls: dict[str, float] = {}
        self.unstall = threading.Event()

    # ------------------------------------------------------------------ manifest and helpers

    @property
    def manifest(self) -> RuntimeManifest:
        limits = dict(zip(JOINTS, zip(self.lower, self.upper, strict=True), strict=True))
        actions = []
        for name in self.action_names:
            lo, hi = limits.get(name, (0.0, 1.0))
            actions.append(FeatureSpec(name, unit="rad" if name in limits else None, minimum=lo, maximum=hi))
        observations = [FeatureSpec(n, unit="rad") for n in JOINTS] + [
            FeatureSpec(GRIPPER, minimum=0.0, maximum=1.0)
        ]
        if self.report_tcp:
            observations += [FeatureSpec(n, unit="mm") for n in TCP_NAMES[:3]] + [
                FeatureSpec(n) for n in TCP_NAMES[3:]
            ]
        return RuntimeManifest(
            identifier="galaxea-a1", observation_features=tuple(observations), action_features=tuple(actions)
        )

    def stall(self, method: str, seconds: float) -> None:
        """Make every `method` call wait `seconds` before answering."""
        self.stalls[method] = seconds

    def _enter(self, method: str) -> None:
        delay = self.stalls.get(method, 0.0)
        if delay:
            self.unstall.wait(delay)

    def expire(self) -> None:
        """The real runtime's watchdog: close the idle command session and lapsed sessions."""
        with self.lock:
            now = time.monotonic()
            owner = self.sessions.get(self.command_owner or "")
            if owner is not None and now - owner.last_command > self.command_timeout_s:
                self.expired.append(self.command_owner)
                self._release_command()
            for sid in [
                s for s, sess in self.sessions.items() if now - sess.last_seen > self.lease_timeout_s
            ]:
                self.expired.append(sid)
                if sid == self.command_owner:
                    self._release_command()
                else:
                    del self.sessions[sid]

    def _release_command(self) -> None:
        self.sessions.pop(self.command_owner, None)
        self.command_owner = None
        self.motion_enabled = False  # the relay locks: the arm holds where it is

    def _session(self, session_id: str, context) -> Session:
        self.expire()
        session = self.sessions.get(session_id)
        if session is None:
            context.abort(grpc.StatusCode.FAILED_PRECONDITION, "A1 Runtime session is missing or expired")
        session.last_seen = time.monotonic()
        return session

    def _refuse(self, context, reason: str):
        self.rejected.append(reason)
        context.abort(grpc.StatusCode.FAILED_PRECONDITION, reason)

    # ------------------------------------------------------------------ RPCs

    def Describe(self, request, context):
        self._enter("Describe")
        if request.protocol_version != PROTOCOL_VERSION:
            context.abort(
                grpc.StatusCode.FAILED_PRECONDITION, f"unsupported protocol {request.protocol_version}"
            )
        return pb.DescribeResponse(
            protocol_version=PROTOCOL_VERSION, manifest=manifest_to_proto(self.manifest)
        )

    def Open(self, request, context):
        self._enter("Open")
        if request.protocol_version != PROTOCOL_VERSION:
            context.abort(
                grpc.StatusCode.FAILED_PRECONDITION, f"unsupported protocol {request.protocol_version}"
            )
        if request.mode not in (pb.SESSION_MODE_OBSERVE, pb.SESSION_MODE_COMMAND):
            context.abort(grpc.StatusCode.FAILED_PRECONDITION, f"unsupported session mode {request.mode}")
        for label, value in (("name", request.client_name), ("version", request.client_version)):
            if not value or any(c.isspace() for c in value):
                context.abort(grpc.StatusCode.FAILED_PRECONDITION, f"invalid client {label} {value!r}")
        with self.lock:
            self.expire()
            if request.mode == pb.SESSION_MODE_COMMAND and self.command_owner is not None:
                context.abort(
                    grpc.StatusCode.RESOURCE_EXHAUSTED, "another client already owns A1 command access"
                )
            session_id = uuid.uuid4().hex
            now = time.monotonic()
            command = request.mode == pb.SESSION_MODE_COMMAND
            self.sessions[session_id] = Session(
                mode=request.mode, last_seen=now, last_command=now if command else None
            )
            if command:
                self.command_owner = session_id
            self.opened.append((session_id, request.mode))
        return pb.OpenResponse(
            session_id=session_id,
            lease_timeout_ms=round(self.lease_timeout_s * 1000),
            manifest=manifest_to_proto(self.manifest),
            command_timeout_ms=round(self.command_timeout_s * 1000),
        )

    def Heartbeat(self, request, context):
        self._enter("Heartbeat")
        with self.lock:
            self._session(request.session_id, context)
            self.heartbeats += 1
        return Empty()

    def Observe(self, request, context):
        self._enter("Observe")
        with self.lock:
            self._session(request.session_id, context)
            values = dict(zip(JOINTS, self.joints, strict=True))
            values[GRIPPER] = self.gripper
            if self.report_tcp:
                values.update(zip(TCP_NAMES, self.tcp_pose, strict=True))
            return pb.ValuesResponse(values=values_to_proto(values, self.manifest.observation_features))

    def Command(self, request, context):
        self._enter("Command")
        with self.lock:
            session = self._session(request.session_id, context)
            if session.mode != pb.SESSION_MODE_COMMAND:
                self._refuse(context, "A1 Runtime session does not own command access")
            if request.sequence != session.sequence + 1:
                self._refuse(
                    context,
                    f"A1 command sequence must be contiguous: got {request.sequence} after "
                    f"{session.sequence}",
                )
            if request.sent_monotonic_ns <= 0 or request.sent_monotonic_ns <= session.timestamp_ns:
                self._refuse(context, "A1 command timestamp must be positive and increasing")
            try:
                action = values_from_proto(request.values, self.manifest.action_features)
            except RuntimeContractError as err:
                self._refuse(context, str(err))
            self.motion_enabled = True  # the first command stages a hold of the current joints, then tracks
            self.joints = [action[n] for n in JOINTS]
            self.gripper = action[GRIPPER]
            now = time.monotonic()
            session.sequence = request.sequence
            session.timestamp_ns = request.sent_monotonic_ns
            session.last_seen = session.last_command = now
            self.commands.append(
                ReceivedCommand(request.session_id, request.sequence, request.sent_monotonic_ns, dict(action))
            )
            return pb.ValuesResponse(values=values_to_proto(action, self.manifest.action_features))

    def Health(self, request, context):
        self._enter("Health")
        with self.lock:
            self._session(request.session_id, context)
        return pb.HealthResponse(status=self.health_status, summary=f"fake runtime {self.health_status}")

    def Close(self, request, context):
        self._enter("Close")
        with self.lock:
            self.closed.append(request.session_id)
            if request.session_id == self.command_owner:
                self._release_command()
            else:
                self.sessions.pop(request.session_id, None)
        return Empty()


class FakeA1Server:
    """A real gRPC server for `runtime` on `unix://<socket_path>`."""

    def __init__(self, runtime: FakeA1Runtime, socket_path: str):
        self.runtime = runtime
        self.endpoint = f"unix://{socket_path}"
        self._server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
        pb_grpc.add_A1RuntimeServiceServicer_to_server(runtime, self._server)
        if self._server.add_insecure_port(self.endpoint) == 0:
            raise RuntimeError(f"could not bind the fake A1 Runtime to {self.endpoint}")
        self._server.start()
        self.running = True

    def stop(self) -> None:
        """Stop now (in-flight calls are cancelled), as if the runtime process died."""
        if self.running:
            self.running = False
            self.runtime.unstall.set()
            self._server.stop(0).wait(5)


def serve_forever(socket_path: str, report_tcp: bool) -> None:
    """Run a fake runtime in this process until SIGTERM / SIGINT (for tests of the real CLIs)."""
    import signal

    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
    server = FakeA1Server(FakeA1Runtime(report_tcp=report_tcp), socket_path)
    print(f"fake A1 runtime ready on {server.endpoint}", flush=True)
    signal.sigwait({signal.SIGTERM, signal.SIGINT})
    server.stop()


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="A fake Galaxea A1 Runtime on a unix socket (tests).")
    parser.add_argument("--socket", required=True)
    parser.add_argument("--report-tcp", action="store_true")
    args = parser.parse_args()
    serve_forever(args.socket, args.report_tcp)
