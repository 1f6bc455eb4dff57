"""Sessions with one Galaxea A1 Runtime over gRPC (wire contract of `galaxea-a1-runtime-protocol`, v1).

The protocol as the runtime enforces it:

* `Describe` → the manifest: identifier `galaxea-a1`, observation and action features (units, limits).
* `Open(OBSERVE)` → a session with a lease (`lease_timeout_ms`); every call on it and every `Heartbeat`
  renews it.
* `Open(COMMAND)` → the exclusive command session (RESOURCE_EXHAUSTED while another client holds it).
  Opening moves nothing. Its first `Command` stages a hold of the current joints and enables motion. Every
  `Command` carries the session id, `sequence` = previous + 1 starting at 1, and a strictly increasing
  `sent_monotonic_ns`. After `command_timeout_ms` without a `Command` the runtime closes the session and
  disables motion (the arm holds); heartbeats do not prevent that.
* `Close` ends a session; closing the command session disables motion: the protocol's way to stop the arm.
* Errors: FAILED_PRECONDITION (session missing or expired, contract violated), UNAVAILABLE (nothing serves
  the socket), DEADLINE_EXCEEDED (the deadline passed), RESOURCE_EXHAUSTED (command access taken).

`A1RuntimeLink` holds one OBSERVE session (kept alive by a heartbeat thread) and one COMMAND session on one
channel. A failed control call holds the arm (closes the command session, best effort, bounded by
`rpc_timeout_s`), marks the link faulted and raises `A1RuntimeFault` (a `ConnectionError`) saying what
happened; a faulted link refuses every further call until it is closed.

We talk to the generated stubs rather than wrap the package's `A1RuntimeClient`: that client holds one
session per instance, reports failures as message strings (the status code is needed to tell a missed
deadline from a dead runtime from a lost session), cannot renew a command session the runtime closed for
idleness, and does not hold the arm on a failure. The package's codec and contract types are reused as is.
"""

import logging
import threading
import time
from dataclasses import dataclass

import grpc
from galaxea_a1_protocol.codec import (
    health_from_proto,
    manifest_from_proto,
    values_from_proto,
    values_to_proto,
)
from galaxea_a1_protocol.contracts import A1_CONTROL_FEATURE_NAMES as RUNTIME_CONTROL_NAMES
from galaxea_a1_protocol.contracts import HealthStatus, RuntimeContractError, RuntimeManifest
from galaxea_a1_protocol.types import PROTOCOL_VERSION
from galaxea_a1_protocol.v1 import a1_runtime_pb2 as pb
from galaxea_a1_protocol.v1 import a1_runtime_pb2_grpc as pb_grpc

__all__ = ["RUNTIME_CONTROL_NAMES", "A1RuntimeFault", "A1RuntimeLink"]

logger = logging.getLogger(__name__)

#: A command session idle for more than this fraction of the runtime's command timeout is renewed before the
#: next `Command` (the runtime measures idleness from its side, a little earlier than we can).
RENEW_FRACTION = 0.8
#: The client version sent with `Open`.
CLIENT_VERSION = "lerobot-affordtraj"


class A1RuntimeFault(ConnectionError):
    """The A1 Runtime is unreachable, missed a deadline, lost a session or broke its contract."""


@dataclass
class _CommandSession:
    """Client side of the sequence contract of one command session."""

    session_id: str
    command_timeout_s: float
    last_ok: float  # time.monotonic() of the Open / last Command answer
    sequence: int = 0  # last sequence the runtime accepted
    last_timestamp_ns: int = 0


class A1RuntimeLink:
    """One OBSERVE and one COMMAND session with the A1 Runtime at `endpoint`.

    Args:
        endpoint: `unix:///…` socket of the runtime.
        connect_timeout_s: Deadline of Describe / Open / Health and of each command session's first Command.
        rpc_timeout_s: Deadline of Observe, Command, Heartbeat and Close.
        heartbeat_period_s: Heartbeat period of the OBSERVE session (at most a third of its lease).
        client_name: Name sent with Open.
        renew_idle_command_session: Open a new command session when the runtime has closed the idle one.
    """

    def __init__(
        self,
        endpoint: str,
        connect_timeout_s: float,
        rpc_timeout_s: float,
        heartbeat_period_s: float,
        client_name: str,
        renew_idle_command_session: bool,
    ):
        self.endpoint = endpoint
        self.connect_timeout_s = connect_timeout_s
        self.rpc_timeout_s = rpc_timeout_s
        self.heartbeat_period_s = heartbeat_period_s
        self.client_name = client_name
        self.renew_idle_command_session = renew_idle_command_session
        self.manifest: RuntimeManifest | None = None
        self._channel: grpc.Channel | None = None
        self._stub: pb_grpc.A1RuntimeServiceStub | None = None
        self._observe_id: str | None = None
        self._command: _CommandSession | None = None
        self._fault: str | None = None
        self._heartbeat_fault: str | None = None
        self._heartbeat_stop = threading.Event()
        self._heartbeat_thread: threading.Thread | None = None

    # ------------------------------------------------------------------ opening

    def open(self) -> RuntimeManifest:
        """Describe, open the OBSERVE session, check health, start heartbeats. Moves nothing."""
        self._channel = grpc.insecure_channel(self.endpoint)
        self._stub = pb_grpc.A1RuntimeServiceStub(self._channel)
        described = self._call(
            "Describe",
            pb.DescribeRequest(protocol_version=PROTOCOL_VERSION),
            self.connect_timeout_s,
            "Describe",
        )
        if described.protocol_version != PROTOCOL_VERSION:
            raise A1RuntimeFault(
                f"A1 Runtime at {self.endpoint} speaks protocol {described.protocol_version}, this follower "
                f"{PROTOCOL_VERSION}: upgrade `galaxea-a1-runtime-protocol` or the runtime so they match."
            )
        try:
            self.manifest = manifest_from_proto(described.manifest)
        except (RuntimeContractError, ValueError) as err:
            raise A1RuntimeFault(f"A1 Runtime at {self.endpoint} sent an invalid manifest: {err}") from err

        opened = self._open_session(pb.SESSION_MODE_OBSERVE, "open the observation session")
        self._observe_id = opened.session_id
        lease_s = opened.lease_timeout_ms / 1000

        report = health_from_proto(
            self._call(
                "Health", pb.SessionRequest(session_id=self._observe_id), self.connect_timeout_s, "Health"
            )
        )
        if report.status is HealthStatus.FAULT:
            raise A1RuntimeFault(
                f"A1 Runtime reports a fault: {report.summary} {dict(report.details) or ''}; clear it on the "
                "runtime (see its doctor / relay status) before connecting."
            )
        if report.status is not HealthStatus.HEALTHY:
            logger.warning("A1 Runtime health is %s: %s", report.status.value, report.summary)

        period = min(self.heartbeat_period_s, lease_s / 3)
        if period < self.heartbeat_period_s:
            logger.info("A1 heartbeat every %.3f s (a third of the runtime's %.3f s lease).", period, lease_s)
        self._heartbeat_stop.clear()
        self._heartbeat_thread = threading.Thread(
            target=self._heartbeat_loop, args=(period,), name="affordtraj-a1-heartbeat", daemon=True
        )
        self._heartbeat_thread.start()
        return self.manifest

    def open_command(self) -> None:
        """Open the COMMAND session (claims command access; moves nothing)."""
        opened = self._open_session(pb.SESSION_MODE_COMMAND, "open the command session")
        if not 0 < opened.command_timeout_ms <= opened.lease_timeout_ms:
            self._close_quietly(opened.session_id)
            raise A1RuntimeFault(
                "A1 Runtime gave the command session an invalid command timeout "
                f"{opened.command_timeout_ms} ms (lease {opened.lease_timeout_ms} ms)."
            )
        self._command = _CommandSession(
            session_id=opened.session_id,
            command_timeout_s=opened.command_timeout_ms / 1000,
            last_ok=time.monotonic(),
        )

    def _open_session(self, mode: int, what: str) -> pb.OpenResponse:
        request = pb.OpenRequest(
            protocol_version=PROTOCOL_VERSION,
            mode=mode,
            client_name=self.client_name,
            client_version=CLIENT_VERSION,
        )
        opened = self._call("Open", request, self.connect_timeout_s, what)
        problem = None
        if not opened.session_id:
            problem = "an empty session id"
        elif opened.lease_timeout_ms <= 0:
            problem = f"an invalid lease of {opened.lease_timeout_ms} ms"
        else:
            try:
                if manifest_from_proto(opened.manifest) != self.manifest:
                    problem = "a manifest that differs from `Describe`'s (the runtime changed under us)"
            except (RuntimeContractError, ValueError) as err:
                problem = f"an invalid manifest ({err})"
        if problem is not None:
            if opened.session_id:
                self._close_quietly(opened.session_id)
            raise A1RuntimeFault(f"A1 Runtime answered `{what}` with {problem}.")
        return opened

    # ------------------------------------------------------------------ control

    @property
    def fault(self) -> str | None:
        """What went wrong, once the link is faulted."""
        return self._fault

    @property
    def command_session_id(self) -> str | None:
        return None if self._command is None else self._command.session_id

    def observe(self) -> dict[str, float]:
        """`Observe` on the OBSERVE session → {runtime observation name: value}."""
        self._check_usable()
        answer = self._control_call(
            "Observe", pb.SessionRequest(session_id=self._observe_id), self.rpc_timeout_s, "Observe"
        )
        try:
            return values_from_proto(answer.values, self.manifest.observation_features)
        except RuntimeContractError as err:
            raise self._fail(
                f"the A1 Runtime sent an observation that breaks its own manifest: {err}"
            ) from err

    def command(self, values: dict[str, float]) -> dict[str, float]:
        """`Command` with the next sequence number and timestamp → the values the runtime accepted.

        `values` must already satisfy the manifest (names and limits): a violation raises the protocol's
        `RuntimeContractError` (a ValueError) before anything is sent.
        """
        self._check_usable()
        encoded = values_to_proto(values, self.manifest.action_features)
        session = self._session_for_next_command()
        sequence = session.sequence + 1
        timestamp_ns = max(time.monotonic_ns(), session.last_timestamp_ns + 1)
        timeout = self.connect_timeout_s if sequence == 1 else self.rpc_timeout_s
        request = pb.CommandRequest(
            session_id=session.session_id, sequence=sequence, sent_monotonic_ns=timestamp_ns, values=encoded
        )
        answer = self._control_call("Command", request, timeout, f"Command #{sequence}")
        session.sequence = sequence
        session.last_timestamp_ns = timestamp_ns
        session.last_ok = time.monotonic()
        try:
            return values_from_proto(answer.values, self.manifest.action_features)
        except RuntimeContractError as err:
            raise self._fail(
                f"the A1 Runtime answered a Command with values that break its manifest: {err}"
            ) from err

    def _session_for_next_command(self) -> _CommandSession:
        session = self._command
        now = time.monotonic()
        if session is not None and now - session.last_ok <= RENEW_FRACTION * session.command_timeout_s:
            return session
        if session is None:
            reason = "no command session is open"
        else:
            reason = (
                f"no Command for {now - session.last_ok:.2f} s, about the runtime's "
                f"{session.command_timeout_s:.2f} s command timeout after which it closes the command "
                "session and holds the arm"
            )
        if not self.renew_idle_command_session:
            hint = (
                ""
                if session is None
                else (
                    f"; send actions at least every {RENEW_FRACTION * session.command_timeout_s:.2f} s or "
                    "set `renew_idle_command_session=true`"
                )
            )
            raise self._fail(reason + hint)
        log = logger.info if session is None or session.sequence == 0 else logger.warning
        log("A1: %s; opening a new command session (the arm resumes from its measured position).", reason)
        if session is not None:
            self._command = None
            self._control_call(
                "Close",
                pb.SessionRequest(session_id=session.session_id),
                self.rpc_timeout_s,
                "Close the idle command session",
            )
        try:
            self.open_command()
        except A1RuntimeFault as err:
            raise self._fail(str(err)) from err
        return self._command

    # ------------------------------------------------------------------ closing

    def close(self) -> list[str]:
        """Stop heartbeats, close the command session (the arm holds), the OBSERVE session and the channel.

        Never raises; returns what could not be done (the caller logs it).
        """
        problems = []
        self._heartbeat_stop.set()
        if self._heartbeat_thread is not None:
            self._heartbeat_thread.join(timeout=self.rpc_timeout_s + 1.0)
            if self._heartbeat_thread.is_alive():
                problems.append("the heartbeat thread did not stop")
            self._heartbeat_thread = None
        if self._stub is not None:
            for session_id, what in ((self.command_session_id, "command"), (self._observe_id, "observation")):
                if session_id is None:
                    continue
                try:
                    self._stub.Close(pb.SessionRequest(session_id=session_id), timeout=self.rpc_timeout_s)
                except grpc.RpcError as err:
                    problems.append(
                        f"could not close the {what} session: "
                        f"{self._describe('Close', err, self.rpc_timeout_s)}"
                    )
        self._command = None
        self._observe_id = None
        if self._channel is not None:
            self._channel.close()
        self._channel = None
        self._stub = None
        return problems

    # ------------------------------------------------------------------ internals

    def _check_usable(self) -> None:
        if self._fault is not None:
            raise A1RuntimeFault(
                f"A1 follower stopped after an earlier fault ({self._fault}); disconnect() and "
                "connect() again."
            )
        if self._heartbeat_fault is not None:
            raise self._fail(self._heartbeat_fault)

    def _call(self, method: str, request, timeout: float, op: str):
        """One RPC; a gRPC error becomes `A1RuntimeFault` (no hold: used while opening)."""
        try:
            return getattr(self._stub, method)(request, timeout=timeout)
        except grpc.RpcError as err:
            raise A1RuntimeFault(self._describe(op, err, timeout)) from err

    def _control_call(self, method: str, request, timeout: float, op: str):
        """One RPC during control; a gRPC error holds the arm, faults the link and raises."""
        try:
            return getattr(self._stub, method)(request, timeout=timeout)
        except grpc.RpcError as err:
            raise self._fail(self._describe(op, err, timeout)) from err

    def _fail(self, what: str) -> A1RuntimeFault:
        """Hold the arm (close the command session), remember the fault, return the error to raise."""
        session, self._command = self._command, None
        if session is None:
            held = "no command session was open, the arm was not under this client's command"
        else:
            try:
                self._stub.Close(pb.SessionRequest(session_id=session.session_id), timeout=self.rpc_timeout_s)
                held = "the command session was closed, so the runtime disabled motion and holds the arm"
            except grpc.RpcError as err:
                code = err.code().name if err.code() is not None else "UNKNOWN"
                held = (
                    f"the runtime could not be told to hold the arm (Close failed: {code}); it disables "
                    f"motion by itself {session.command_timeout_s:.2f} s after the last command"
                )
        self._fault = f"{what}; {held}"
        logger.error("A1 follower fault: %s", self._fault)
        return A1RuntimeFault(f"A1 follower: {self._fault}.")

    def _describe(self, op: str, err: grpc.RpcError, timeout: float) -> str:
        code = err.code() if hasattr(err, "code") else None
        details = (err.details() if hasattr(err, "details") else None) or "no details"
        if code == grpc.StatusCode.DEADLINE_EXCEEDED:
            return f"the A1 Runtime did not answer `{op}` within its {timeout:.3g} s deadline"
        if code == grpc.StatusCode.UNAVAILABLE:
            return (
                f"the A1 Runtime at {self.endpoint} is unreachable during `{op}` (is the runtime service "
                f"running? it may have stopped): {details}"
            )
        if code == grpc.StatusCode.RESOURCE_EXHAUSTED:
            return (
                f"the A1 Runtime refused `{op}`: {details} (stop the other client that holds command access)"
            )
        if code == grpc.StatusCode.FAILED_PRECONDITION:
            return f"the A1 Runtime refused `{op}`: {details}"
        name = code.name if code is not None else "UNKNOWN"
        return f"`{op}` failed at the A1 Runtime [{name}]: {details}"

    def _close_quietly(self, session_id: str) -> None:
        try:
            self._stub.Close(pb.SessionRequest(session_id=session_id), timeout=self.rpc_timeout_s)
        except grpc.RpcError as err:
            logger.warning("A1: could not close session %s: %s", session_id, err)

    def _heartbeat_loop(self, period: float) -> None:
        stub, request = self._stub, pb.SessionRequest(session_id=self._observe_id)
        timeout = min(self.rpc_timeout_s, period)
        while not self._heartbeat_stop.wait(period):
            try:
                stub.Heartbeat(request, timeout=timeout)
            except grpc.RpcError as err:
                if self._heartbeat_stop.is_set():
                    return
                what = self._describe("Heartbeat", err, timeout)
                if err.code() == grpc.StatusCode.DEADLINE_EXCEEDED:
                    logger.warning("A1: %s; retrying (the session lease decides).", what)
                    continue
                self._heartbeat_fault = what
                logger.error("A1: %s; the observation session is lost.", what)
                return
