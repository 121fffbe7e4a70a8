"""The pilot server: an external simulator sends a frame over UDP, the pilot answers.

One datagram in, one datagram out (:mod:`pilotclone.serve.wire`, ``docs/wire-format.md``).
The server is one thread around one UDP socket; it never blocks on a client and nothing a
client sends makes it raise: a datagram that cannot be applied is answered with an ERROR
reply carrying an :class:`~pilotclone.serve.wire.ErrorCode` and counted.

Sessions. A session is keyed by the client's address and the session id in the header, so
two simulators never share one even if they pick the same id. Each session has its own
pilot: **one pilot of batch 1 per session** (a :class:`~pilotclone.policy.PolicyPilot` with
its own rolling window, or an :class:`~pilotclone.sim.expert.ExpertPilot`). Frames of
different simulators arrive at their own times, so a batched pilot would have to hold early
frames back until the batch is full (adding latency) or run every row for one (wasting it);
a batch-1 pass costs about what one row of a batch does. Finished sessions give their pilot
back to a pool (``reset`` refills the window), so a new session does not build a network.

A session's **flight** starts with its first STEP, or the first after a RESET, a timeout or
a failure: that frame's state and applied controls are the trim point the pilot is reset at
(the learned pilot fills its window with it, the expert takes its speed and throttle as the
speed hold's reference) and its time is time zero (the pilot sees ``t - t_first``). This is
how :func:`~pilotclone.sim.rollout.rollout` starts a pilot, so a simulator that starts from
a trim state gets the commands of an in-process rollout.

Rules (``docs/wire-format.md`` states them for simulator owners):

* sequence numbers: a request with the sequence number of the session's last applied one
  gets that reply again (flag REPEATED; nothing is applied twice), a lower one an ERROR
  ``STALE``; gaps are allowed (a lost frame is simply not seen by the pilot);
* time: a STEP's time must be after the flight's previous STEP (``TIME_NOT_INCREASING``);
* timeout: a flight with no applied request for ``session_timeout_s`` ends; the next STEP
  starts a new flight (flags NEW_FLIGHT and TIMED_OUT);
* engine power and load factor may be left out (flags): the server puts in the aircraft
  model's equilibrium power for the applied throttle and the model's load factor at the
  state (``MISSING_FIELD`` where the model cannot tell and the pilot needs it).
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.aircraft.base import Aircraft, Array, TrimPoint, out_of_range
from pilotclone.errors import PilotcloneError
from pilotclone.serve.wire import (
    STATS_FIELDS,
    ErrorCode,
    MessageType,
    ReplyFlag,
    Request,
    WireError,
    decode_request,
    encode_reply,
    encode_stats,
    set_age,
    step_of,
)
from pilotclone.sim.pilot import Pilot

log = logging.getLogger("pilotclone.serve")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 5555
#: A flight with no applied request for this long ends (s).
DEFAULT_SESSION_TIMEOUT_S = 2.0
#: Flights at once (each holds a pilot).
DEFAULT_MAX_SESSIONS = 64
#: How often (s) the server looks for timed-out flights when no datagram comes.
SWEEP_INTERVAL_S = 0.1
_RECV_BYTES = 65536
#: The socket receive buffer the server asks for: some 4,000 frames queued (a datagram takes
#: about 1 KiB of kernel memory), 4 s at 1,000 Hz.
RECEIVE_BUFFER_BYTES = 4 << 20
#: Datagrams read from the socket in one turn, before any is answered: of the STEPs of one
#: session among them only the newest is served, the others get SUPERSEDED.
DEFAULT_MAX_QUEUE = 256
#: A reply that leaves the server later than this after its frame arrived is flagged LATE (s):
#: one sample period of the learned pilot (25 Hz).
DEFAULT_DEADLINE_S = 0.04


class PortInUseError(PilotcloneError, OSError):
    """The UDP port the server was asked to listen on is taken."""


class ServerError(PilotcloneError, RuntimeError):
    """The server cannot start (bad address, options)."""


@dataclass(frozen=True)
class PilotSpec:
    """How the server makes one session's pilot.

    ``make(load_factor_fn)`` returns a fresh batch-1 :class:`~pilotclone.sim.pilot.Pilot`;
    ``load_factor_fn()`` returns the session's current load factor (1,) (what a learned
    pilot's ``an`` feature reads). ``aircraft`` is the model the pilot flies (its control
    limits; equilibrium power and load factor where a frame leaves them out); ``needs_power``
    says whether the pilot reads the engine power state (the model-based expert does).
    """

    name: str
    aircraft: Aircraft
    make: Callable[[Callable[[], Array]], Pilot]
    needs_power: bool = False
    description: str = ""


def policy_spec(policy: Any, aircraft: Aircraft, *, threads: int | None = 1) -> PilotSpec:
    """The learned pilot of ``policy`` on ``aircraft``: a
    :class:`~pilotclone.policy.PolicyCheckpoint` flies on torch
    (:class:`~pilotclone.policy.PolicyPilot`), an exported
    :class:`~pilotclone.policy.onnx.OnnxPolicy` on onnxruntime
    (:class:`~pilotclone.policy.onnx.OnnxPilot`), each on ``threads`` threads."""
    from pilotclone.policy import PolicyCheckpoint, PolicyPilot

    limits = aircraft.control_limits
    if isinstance(policy, PolicyCheckpoint):
        backend = "torch"

        def make(load_factor_fn: Callable[[], Array]) -> Pilot:
            return PolicyPilot(policy, limits, threads=threads, load_factor_fn=load_factor_fn)

    else:
        from pilotclone.policy.onnx import OnnxPilot, OnnxPolicy

        if not isinstance(policy, OnnxPolicy):
            raise TypeError(
                f"a learned pilot flies a PolicyCheckpoint or an OnnxPolicy, not a "
                f"{type(policy).__name__}"
            )
        backend = "onnxruntime"

        def make(load_factor_fn: Callable[[], Array]) -> Pilot:
            return OnnxPilot(policy, limits, threads=threads, load_factor_fn=load_factor_fn)

    cfg = policy.config
    return PilotSpec(
        "policy",
        aircraft,
        make,
        needs_power=False,
        description=(
            f"learned pilot ({cfg.feature_set}, window {cfg.window}, {backend}) on {aircraft.name}"
        ),
    )


#: The learned pilot's backends: ``auto`` is onnxruntime (the faster, docs/wire-format.md)
#: for a checkpoint when onnxruntime is installed and the export passes its parity check,
#: else torch; an ``.onnx`` file always runs on onnxruntime.
BACKENDS = ("auto", "torch", "onnxruntime")


def _onnx_available() -> str | None:
    """None when the ONNX export and onnxruntime can be imported, else why not."""
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError as e:
        return str(e)
    return None


def load_served_policy(
    path: str | Path,
    backend: str = "auto",
    *,
    aircraft: str | None = None,
    say: Callable[[str], None] | None = None,
    xcg: float | None = None,
    allow_context_mismatch: bool = False,
) -> Any:
    """The policy of ``path`` as the server flies it on ``backend`` (:data:`BACKENDS`): an
    :class:`~pilotclone.policy.onnx.OnnxPolicy` (onnxruntime) or a
    :class:`~pilotclone.policy.PolicyCheckpoint` (torch).

    A checkpoint on ``onnxruntime`` (and on ``auto``, the default, unless its network runs one
    sample at a time, ``stream``, as the ``tcn`` does: that is served on torch, where the
    runtime steps it, faster than onnxruntime's pass over the whole window) is exported at
    start to a
    temporary ONNX model by :func:`~pilotclone.policy.onnx.export_onnx`, which refuses an
    export whose commands differ from torch's by more than its
    :data:`~pilotclone.policy.onnx.PARITY_ATOL`. With ``auto``, a missing onnxruntime or a
    failed export falls back to torch (said through ``say``); with ``onnxruntime`` it is an
    error. ``aircraft``: the aircraft it will fly, refused (before any export) when the
    policy was trained for another; with ``xcg`` too, the policy's whole flight context is
    checked on ``get_aircraft(aircraft or the policy's, xcg=xcg)`` before any export
    (:func:`~pilotclone.policy.context.check_policy_context`). ``allow_context_mismatch``
    serves it anyway, warning. ``say`` gets one-line progress messages."""
    from pilotclone.errors import UnknownNameError
    from pilotclone.policy.context import (
        ALLOW_OPTION,
        FlightContextError,
        check_policy_context,
        context_of,
        same_aircraft,
    )
    from pilotclone.policy.loading import ONNX_SUFFIX, load_policy

    say = say or (lambda msg: None)
    if backend not in BACKENDS:
        raise UnknownNameError("backend", backend, BACKENDS)
    path = Path(path)
    is_onnx = path.suffix.lower() == ONNX_SUFFIX
    if backend == "torch" and is_onnx:
        raise ServerError(f"{path}: an exported ONNX model runs on onnxruntime, not torch")
    loaded = load_policy(path)
    if (
        aircraft is not None
        and not allow_context_mismatch
        and not same_aircraft(aircraft, context_of(loaded)["aircraft"])
    ):
        raise FlightContextError(
            f"{path}: a policy for {context_of(loaded)['aircraft']!r}, not for {aircraft!r}; "
            f"transfer it (`pilotclone transfer`) or pass {ALLOW_OPTION} to serve it anyway"
        )
    if xcg is not None:
        from pilotclone.aircraft import get_aircraft

        ac = get_aircraft(aircraft or loaded.aircraft, xcg=xcg)
        check_policy_context(loaded, ac, allow_mismatch=allow_context_mismatch, where=path)
    if backend == "torch" or is_onnx:
        return loaded
    if backend == "auto" and hasattr(loaded.build(), "stream"):  # as PolicyPilot steps it
        say(f"serving {path} on torch: a {loaded.config.network} network is stepped one sample "
            "at a time there, faster than onnxruntime's pass over the whole window")  # fmt: skip
        return loaded
    missing = _onnx_available()
    if missing is not None:
        if backend == "onnxruntime":
            raise ServerError(
                f"--backend onnxruntime needs onnx and onnxruntime ({missing}): "
                "pip install onnx onnxruntime, or --backend torch"
            )
        say(f"onnxruntime is not installed ({missing}): serving {path} on torch")
        return loaded
    import tempfile

    from pilotclone.policy.onnx import OnnxPolicyError, export_onnx, load_onnx_policy

    say(f"exporting {path} to ONNX for onnxruntime (parity with torch checked) ...")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "policy.onnx"
        try:
            res = export_onnx(loaded, out)
        except OnnxPolicyError as e:
            if backend == "onnxruntime":
                raise
            say(f"the ONNX export failed ({e}): serving {path} on torch")
            return loaded
        say(f"exported: onnxruntime within {res.parity_max_abs_diff:.2g} of torch")
        return load_onnx_policy(out)  # holds the model's bytes; the file may go


def expert_spec(aircraft: Aircraft, expert: str = "ndi") -> PilotSpec:
    """The guided expert ``expert`` (``ndi``, ``indi``, ``ndi:max-g=8``: a name
    :func:`~pilotclone.sim.experts.parse_expert` reads) flying the Split-S on
    ``aircraft`` (for testing a client). The INDI expert's effectiveness table is found once,
    here, and shared by the sessions."""
    from pilotclone.sim.experts import check_expert, expert_kind, guided_expert

    who = check_expert(expert)
    table = None
    if expert_kind(who) == "indi":
        from pilotclone.control.identify import load_or_identify

        table = load_or_identify(aircraft)

    def make(load_factor_fn: Callable[[], Array]) -> Pilot:
        return guided_expert(aircraft, who, schedule=table)

    kind = "NDI" if expert_kind(who) == "ndi" else "INDI"
    limit = "" if ":" not in who else f" ({who.partition(':')[2]})"
    return PilotSpec(
        "expert",
        aircraft,
        make,
        needs_power=True,
        description=f"{kind} expert{limit}, guided Split-S, on {aircraft.name}",
    )


@dataclass
class _Slot:
    """A pilot and the load factor its ``load_factor_fn`` reads."""

    pilot: Pilot
    an: Array


@dataclass
class _Flight:
    slot: _Slot
    t0: float
    last_t: float
    step: int = 0


@dataclass
class _Session:
    key: tuple[str, int, int]
    last_seq: int = -1
    last_active: float = 0.0
    last_reply: bytes | None = None
    flight: _Flight | None = None
    timed_out: bool = False


@dataclass
class ServerCounters:
    """What the server has seen (read with :meth:`PilotServer.counters`)."""

    received: int = 0
    replies: int = 0
    steps: int = 0
    flights_started: int = 0
    repeated: int = 0
    resets: int = 0
    closes: int = 0
    timeouts: int = 0
    send_failures: int = 0
    late: int = 0
    errors: dict[ErrorCode, int] = field(
        default_factory=lambda: {c: 0 for c in ErrorCode if c != ErrorCode.OK}
    )


def _bind(host: str, port: int) -> socket.socket:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as e:
        raise ServerError(f"cannot resolve host {host!r} ({e})") from None
    family, _, _, _, sockaddr = infos[0]
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.bind(sockaddr)  # no SO_REUSEADDR: a second server on the port must fail
    except OSError as e:
        sock.close()
        if e.errno in (98, 48, 10048):  # EADDRINUSE on Linux, macOS, Windows
            raise PortInUseError(
                f"UDP port {port} on {host} is in use (another `pilotclone serve`?); "
                "stop that process or choose another port with --port"
            ) from None
        raise ServerError(f"cannot listen on {host}:{port} ({e.strerror or e})") from None
    try:  # room for a burst while the pilot computes (the kernel caps it at rmem_max)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
    except OSError:
        pass
    return sock


class PilotServer:
    """The pilot server on ``host``:``port`` (port 0: any free port, see :attr:`address`).

    Run it with :meth:`serve_forever` (blocks; :meth:`stop` from another thread ends it) or
    :meth:`start` (a background thread); as a context manager it starts and stops itself.
    :meth:`handle` is the protocol without the socket (one datagram in, the reply out);
    :meth:`serve_batch` answers the datagrams read in one turn (at most ``max_queue``): of a
    session's STEPs among them only the newest is served, each older one gets an ERROR
    ``SUPERSEDED``. Every reply carries its age, from its frame's arrival to its sending; one
    older than ``deadline_s`` (None: no deadline) is flagged LATE.
    """

    def __init__(
        self,
        spec: PilotSpec,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        session_timeout_s: float = DEFAULT_SESSION_TIMEOUT_S,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
        forget_after_s: float = 60.0,
        warm: bool = True,
        clock: Callable[[], float] = time.monotonic,
        deadline_s: float | None = DEFAULT_DEADLINE_S,
        max_queue: int = DEFAULT_MAX_QUEUE,
    ) -> None:
        if not session_timeout_s > 0 or not math.isfinite(session_timeout_s):
            raise ServerError(f"session timeout must be > 0 s, got {session_timeout_s}")
        if not (isinstance(max_sessions, int) and max_sessions >= 1):
            raise ServerError(f"max sessions must be an integer >= 1, got {max_sessions!r}")
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ServerError(f"port must be 0..65535, got {port!r}")
        if deadline_s is not None and not (deadline_s > 0 and math.isfinite(deadline_s)):
            raise ServerError(f"deadline must be a number of ms > 0, got {deadline_s * 1e3:g}")
        if not (isinstance(max_queue, int) and 1 <= max_queue <= 65536):
            raise ServerError(f"max queue must be an integer 1..65536, got {max_queue!r}")
        self.deadline_s = deadline_s
        self.max_queue = max_queue
        self.spec = spec
        self.session_timeout_s = float(session_timeout_s)
        self.max_sessions = max_sessions
        self.forget_after_s = max(float(forget_after_s), self.session_timeout_s)
        self._max_records = max(1024, 16 * max_sessions)
        self._clock = clock
        self._ac = spec.aircraft
        self._has_power_model = hasattr(self._ac, "engine_power")
        self._has_nz_model = hasattr(self._ac, "derivatives_and_load_factor")
        self._sessions: dict[tuple[str, int, int], _Session] = {}
        self._pool: list[_Slot] = []
        self._active = 0
        self.stats = ServerCounters()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._sock = _bind(host, port)
        if warm:
            self._warm()

    # --- life cycle ------------------------------------------------------------------------
    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the server listens on."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def start(self) -> PilotServer:
        """Serve in a background thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(
                target=self.serve_forever, name="pilotclone-serve", daemon=True
            )
            self._thread.start()
        return self

    def stop(self) -> None:
        """End :meth:`serve_forever` (within :data:`SWEEP_INTERVAL_S`) and close the socket."""
        self._stopping.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> PilotServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Answer datagrams until :meth:`stop` (or KeyboardInterrupt): wait for one, read
        every one queued behind it (up to ``max_queue``), answer them (:meth:`serve_batch`)."""
        sock = self._sock
        sock.setblocking(False)
        buf = bytearray(_RECV_BYTES)
        view = memoryview(buf)
        last_sweep = self._clock()

        def send(reply: bytes, addr: tuple) -> None:
            try:
                sock.sendto(reply, addr)
                self.stats.replies += 1
            except OSError:
                self.stats.send_failures += 1

        while not self._stopping.is_set():
            try:
                ready, _, _ = select.select([sock], [], [], SWEEP_INTERVAL_S)
            except (OSError, ValueError):  # the socket was closed by stop()
                break
            batch: list[tuple[bytes, tuple, float]] = []
            while ready and len(batch) < self.max_queue:
                try:
                    n, addr = sock.recvfrom_into(buf)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    if self._stopping.is_set():
                        break
                    continue  # e.g. an ICMP error reported on the socket: nothing to answer
                batch.append((bytes(view[:n]), addr, self._clock()))
            if batch:
                self.serve_batch(batch, send)
            now = self._clock()
            if now - last_sweep >= SWEEP_INTERVAL_S:
                self.sweep(now)
                last_sweep = now

    def serve_batch(
        self, batch: list[tuple[bytes, tuple, float]], send: Callable[[bytes, tuple], None]
    ) -> None:
        """Answer ``batch``, the datagrams read in one turn as (data, address, arrival clock
        seconds), in order, each reply passed to ``send`` as soon as it is made: a STEP with a
        newer STEP of the same session later in the batch gets an ERROR ``SUPERSEDED`` (not
        applied), every other datagram :meth:`handle`'s reply. Each reply gets its age and,
        past the deadline, the LATE flag."""
        # each datagram's (session key, seq) when it is a STEP, and each session's newest seq
        steps = []
        newest: dict[tuple[str, int, int], int] = {}
        for data, addr, _ in batch:
            k = step_of(data)
            key = None if k is None else (str(addr[0]), int(addr[1]), k[0])
            steps.append((key, k))
            if k is not None:
                newest[key] = max(newest.get(key, k[1]), k[1])
        for (data, addr, arrived), (key, k) in zip(batch, steps):
            try:
                if k is not None and k[1] < newest[key]:
                    self.stats.received += 1
                    reply: bytes | None = self._error(
                        ErrorCode.SUPERSEDED, f"superseded by seq {newest[key]}", k[0], k[1]
                    )
                else:
                    reply = self.handle(data, addr, arrived)
            except Exception:  # a bug: log it, keep serving
                log.exception("unexpected error handling a datagram from %s", addr)
                reply = None
            if reply is None:
                continue
            out = bytearray(reply)
            age = self._clock() - arrived
            late = self.deadline_s is not None and age > self.deadline_s
            if late:
                self.stats.late += 1
            set_age(out, age, late)
            send(bytes(out), addr)

    # --- counters --------------------------------------------------------------------------
    def counters(self) -> dict[str, int]:
        """Every counter of :data:`~pilotclone.serve.wire.STATS_FIELDS`, by name."""
        s = self.stats
        out = {
            "received": s.received,
            "replies": s.replies,
            "steps": s.steps,
            "flights_started": s.flights_started,
            "flights_active": self._active,
            "repeated": s.repeated,
            "resets": s.resets,
            "closes": s.closes,
            "timeouts": s.timeouts,
            "send_failures": s.send_failures,
            "late": s.late,
        }
        out.update({f"error_{c.name.lower()}": n for c, n in s.errors.items()})
        assert tuple(out) == STATS_FIELDS
        return out

    # --- the protocol ----------------------------------------------------------------------
    def _error(self, code: ErrorCode, detail: str, session: int, seq: int, flags: int = 0) -> bytes:
        self.stats.errors[code] += 1
        log.debug("error %s to session %d seq %d: %s", code.name, session, seq, detail)
        return encode_reply(MessageType.ERROR, session, seq, flags=flags, error=code, detail=detail)

    def handle(self, data: bytes, addr: tuple, now: float) -> bytes | None:
        """The reply to datagram ``data`` from ``addr`` received at ``now`` (clock seconds)."""
        self.stats.received += 1
        try:
            req = decode_request(data)
        except WireError as e:
            return self._error(e.code, str(e), e.session, e.seq)
        if req.type == MessageType.STATS:
            return encode_stats(req.session, req.seq, self.counters())
        key = (str(addr[0]), int(addr[1]), req.session)
        sess = self._sessions.get(key)
        if sess is None:
            if len(self._sessions) >= self._max_records:
                self._forget_oldest()
            sess = self._sessions[key] = _Session(key, last_active=now)
        if req.seq == sess.last_seq and sess.last_reply is not None:
            self.stats.repeated += 1
            return _with_flag(sess.last_reply, ReplyFlag.REPEATED)
        if req.seq < sess.last_seq:
            return self._error(
                ErrorCode.STALE,
                f"seq {req.seq} < last applied {sess.last_seq}",
                req.session,
                req.seq,
            )
        if sess.flight is not None and now - sess.last_active > self.session_timeout_s:
            self._end_flight(sess, timed_out=True)
        if req.type == MessageType.STEP:
            return self._step(sess, req, now)
        self._end_flight(sess)
        flags = self._take_timeout_flag(sess)
        reply = encode_reply(MessageType.ACK, req.session, req.seq, flags=flags)
        if req.type == MessageType.RESET:
            self.stats.resets += 1
            self._applied(sess, req, reply, now)
        else:
            self.stats.closes += 1
            del self._sessions[key]
        return reply

    def _applied(self, sess: _Session, req: Request, reply: bytes, now: float) -> None:
        sess.last_seq, sess.last_reply, sess.last_active = req.seq, reply, now

    def _take_timeout_flag(self, sess: _Session) -> int:
        if sess.timed_out:
            sess.timed_out = False
            return int(ReplyFlag.TIMED_OUT)
        return 0

    def _step(self, sess: _Session, req: Request, now: float) -> bytes:
        x, u = req.state, req.controls
        why = out_of_range(self._ac, x, u)  # before anything is computed from the state
        if why is not None:
            return self._error(ErrorCode.BAD_FIELD, why, req.session, req.seq)
        if not req.has_power:
            if self._has_power_model:
                x[12] = float(self._ac.engine_power(u[0]))
            elif self.spec.needs_power:
                return self._error(
                    ErrorCode.MISSING_FIELD,
                    "the expert needs state[12] (pow): set flag 1",
                    req.session,
                    req.seq,
                )
            else:
                x[12] = 0.0  # not read by this pilot
        if req.has_load_factor:
            an = req.load_factor
        elif self._has_nz_model:
            an = float(self._ac.derivatives_and_load_factor(x[None], u[None])[1][0])
        else:
            return self._error(
                ErrorCode.MISSING_FIELD,
                "no load factor model: set flag 2 and send it",
                req.session,
                req.seq,
            )
        flight = sess.flight
        flags = 0
        if flight is None:
            if self._active >= self.max_sessions:
                return self._error(
                    ErrorCode.BUSY,
                    f"all {self.max_sessions} flight slots are taken",
                    req.session,
                    req.seq,
                )
            slot = self._pool.pop() if self._pool else self._new_slot()
            flight = _Flight(slot, t0=req.time_s, last_t=req.time_s)
            slot.an[0] = an
            trim = TrimPoint(self._ac.name, float(x[0]), float(x[11]), x, u, math.nan)
            try:
                slot.pilot.reset([trim])
            except Exception as e:
                log.warning("pilot reset failed for %s", sess.key, exc_info=True)
                return self._error(
                    ErrorCode.PILOT_FAILED,
                    f"reset: {type(e).__name__}: {e}",
                    req.session,
                    req.seq,
                )
            sess.flight = flight
            self._active += 1
            self.stats.flights_started += 1
            flags |= ReplyFlag.NEW_FLIGHT
        elif not req.time_s > flight.last_t:
            return self._error(
                ErrorCode.TIME_NOT_INCREASING,
                f"time {req.time_s:.6g} <= previous {flight.last_t:.6g}",
                req.session,
                req.seq,
            )
        flags |= self._take_timeout_flag(sess)
        t = req.time_s - flight.t0
        flight.slot.an[0] = an
        try:
            with np.errstate(all="ignore"):
                cmd = np.asarray(flight.slot.pilot.act(t, x[None], u[None]), dtype=np.float64)
            ok = cmd.shape == (1, 4) and bool(np.isfinite(cmd).all())
            why = "" if ok else f"non-finite or misshapen commands {cmd.ravel()[:4]}"
        except Exception as e:
            log.warning("pilot failed for %s at t=%g", sess.key, t, exc_info=True)
            ok, why = False, f"{type(e).__name__}: {e}"
        if not ok:
            self._end_flight(sess)
            return self._error(
                ErrorCode.PILOT_FAILED,
                why,
                req.session,
                req.seq,
                flags=int(ReplyFlag.FLIGHT_ENDED),
            )
        pilot = flight.slot.pilot
        if bool(np.asarray(pilot.finished)[0]):
            flags |= ReplyFlag.FINISHED
        reply = encode_reply(
            MessageType.COMMAND,
            req.session,
            req.seq,
            flags=flags,
            time_s=req.time_s,
            commands=cmd[0],
            flight_time_s=t,
            flight_step=flight.step,
            phase=int(np.asarray(pilot.phase)[0]),
        )
        flight.last_t = req.time_s
        flight.step += 1
        self.stats.steps += 1
        self._applied(sess, req, reply, now)
        return reply

    # --- flights and the pool --------------------------------------------------------------
    def _new_slot(self) -> _Slot:
        an = np.ones(1)
        return _Slot(self.spec.make(lambda: an), an)

    def _end_flight(self, sess: _Session, *, timed_out: bool = False) -> None:
        if sess.flight is None:
            return
        if len(self._pool) < self.max_sessions:
            self._pool.append(sess.flight.slot)
        sess.flight = None
        self._active -= 1
        if timed_out:
            self.stats.timeouts += 1
            sess.timed_out = True

    def sweep(self, now: float) -> None:
        """End flights idle for longer than the timeout; forget long-idle sessions."""
        for key, sess in list(self._sessions.items()):
            idle = now - sess.last_active
            if sess.flight is not None and idle > self.session_timeout_s:
                self._end_flight(sess, timed_out=True)
            elif sess.flight is None and idle > self.forget_after_s:
                del self._sessions[key]

    def _forget_oldest(self) -> None:
        idle = [s for s in self._sessions.values() if s.flight is None]
        for s in sorted(idle, key=lambda s: s.last_active)[: max(1, len(idle) // 4)]:
            del self._sessions[s.key]

    def _warm(self) -> None:
        """Build one pilot and fly it a few frames from a trim point, so that the first
        session meets a warm pilot (compiled model code, allocated buffers)."""
        try:
            tp = self._ac.trim(750.0, 15000.0)
        except Exception:  # an aircraft that cannot trim there: the first session warms up
            log.debug("warm-up trim failed; skipping", exc_info=True)
            return
        slot = self._new_slot()
        x, u = tp.state[None], tp.controls[None]
        slot.pilot.reset([tp])
        for i in range(3):
            slot.pilot.act(0.04 * i, x, u)
        self._pool.append(slot)


def _with_flag(reply: bytes, flag: ReplyFlag) -> bytes:
    """``reply`` with ``flag`` set in its header's flags (bytes 12..15)."""
    b = bytearray(reply)
    flags = int.from_bytes(b[12:16], "little") | int(flag)
    b[12:16] = flags.to_bytes(4, "little")
    return bytes(b)
