"""Client of the pilot server: what a simulator calls each frame.

::

    from pilotclone.serve.client import PilotClient

    with PilotClient("127.0.0.1", 5555) as pilot:
        for frame in my_simulation:                       # at the policy's sample period
            cmd = pilot.step(frame.t, frame.state, frame.controls, load_factor=frame.nz)
            my_simulation.apply(cmd.commands)             # throttle 0..1, surfaces deg

:class:`PilotClient` holds one session (one aircraft) on its own UDP socket; each call sends
one request and waits for its reply (matched by session id and sequence number; replies to
earlier requests that arrive late are dropped and counted). A lost datagram is sent again
``retries`` times with the same sequence number, which the server answers from its cache
without applying the frame twice. An ERROR reply raises :class:`ServerErrorReply` with its
code.

:class:`RemotePilot` is the :class:`~pilotclone.sim.pilot.Pilot` protocol over the server,
one session per aircraft of the batch, so that :func:`~pilotclone.sim.rollout.rollout` (or
anything that flies a pilot) can fly through the server exactly as it flies in-process.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pilotclone.aircraft.base import N_CONTROLS, Array, TrimPoint
from pilotclone.errors import PilotcloneError
from pilotclone.serve.server import DEFAULT_HOST, DEFAULT_PORT
from pilotclone.serve.wire import (
    REPLY_SIZE,
    ErrorCode,
    MessageType,
    Reply,
    ReplyFlag,
    WireError,
    decode_reply,
    decode_stats,
    encode_request,
    header_of,
)

DEFAULT_TIMEOUT_S = 0.25


class ServerErrorReply(PilotcloneError, RuntimeError):
    """The server answered a request with an ERROR reply; ``code`` says why."""

    def __init__(self, reply: Reply) -> None:
        super().__init__(f"pilot server error {reply.error.name} (seq {reply.seq}): {reply.detail}")
        self.code = reply.error
        self.reply = reply


class NoReplyError(PilotcloneError, TimeoutError):
    """No reply from the server within the timeout (after every retry)."""


@dataclass(frozen=True)
class Command:
    """The pilot's answer to one frame."""

    commands: Array  #: (4,) throttle 0..1, elevator, aileron, rudder deg
    flight_time_s: float  #: the pilot's time: this frame's time minus the flight's first
    flight_step: int  #: 0 at the flight's first frame
    phase: int  #: the pilot's maneuver phase (-1: a learned pilot has none)
    flags: ReplyFlag

    @property
    def new_flight(self) -> bool:
        """This frame started a flight (after a reset, a timeout, or the session's first)."""
        return bool(self.flags & ReplyFlag.NEW_FLIGHT)

    @property
    def timed_out(self) -> bool:
        return bool(self.flags & ReplyFlag.TIMED_OUT)

    @property
    def finished(self) -> bool:
        return bool(self.flags & ReplyFlag.FINISHED)


class PilotClient:
    """One session with the pilot server at ``host``:``port``.

    ``session_id`` (1..2**32-1) names the session; two clients on different sockets never
    share a session whatever their ids. ``first_seq`` is the first sequence number (a
    restarted client on the same socket would continue above its last one). ``timeout_s``
    is how long to wait for each reply, ``retries`` how often to resend on silence.
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        session_id: int = 1,
        first_seq: int = 1,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = 2,
    ) -> None:
        if not (isinstance(session_id, int) and 1 <= session_id < 2**32):
            raise ValueError(f"session_id must be an integer in 1..2**32-1, got {session_id!r}")
        if not (timeout_s > 0 and retries >= 0):
            raise ValueError(f"timeout_s must be > 0 and retries >= 0, got {timeout_s}, {retries}")
        self.server = (host, port)
        self.session_id = session_id
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self._seq = int(first_seq) - 1
        self.late_replies = 0  #: replies to earlier requests that came after their wait
        family = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0][0]
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.connect(self.server)

    def close(self) -> None:
        """Close the socket (the server's session ends by timeout; see :meth:`end`)."""
        self._sock.close()

    def __enter__(self) -> PilotClient:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.end()
        except (NoReplyError, ServerErrorReply, OSError):
            pass
        self.close()

    @property
    def seq(self) -> int:
        """The sequence number of the last request sent."""
        return self._seq

    def _exchange(self, packet_for: Callable[[int], bytes], expect: int = REPLY_SIZE) -> bytes:
        self._seq += 1
        seq = self._seq
        packet = packet_for(seq)
        for _ in range(self.retries + 1):
            self._sock.send(packet)
            deadline = time.monotonic() + self.timeout_s
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._sock.settimeout(left)
                try:
                    data = self._sock.recv(4096)
                except TimeoutError:
                    break
                except ConnectionRefusedError:
                    raise NoReplyError(
                        f"no pilot server at {self.server[0]}:{self.server[1]} (port closed)"
                    ) from None
                _, session, rseq = header_of(data)
                if session == self.session_id and rseq == seq:
                    return data
                self.late_replies += 1
        raise NoReplyError(
            f"no reply from the pilot server at {self.server[0]}:{self.server[1]} to seq "
            f"{seq} within {self.timeout_s:g} s ({self.retries + 1} tries)"
        )

    def _reply(self, data: bytes) -> Reply:
        try:
            r = decode_reply(data)
        except WireError as e:
            raise ServerErrorReply(
                Reply(
                    MessageType.ERROR,
                    e.session,
                    ReplyFlag(0),
                    e.seq,
                    math.nan,
                    np.full(N_CONTROLS, np.nan),
                    math.nan,
                    0,
                    e.code,
                    -1,
                    0,
                    f"unreadable reply: {e}",
                )
            ) from None
        if r.type == MessageType.ERROR:
            raise ServerErrorReply(r)
        return r

    def step(
        self,
        time_s: float,
        state: Array,
        controls: Array,
        *,
        load_factor: float | None = None,
    ) -> Command:
        """Send a frame (time s, states (12,) or (13,) with engine power, applied controls (4,),
        normal load factor in g if known) and return the pilot's commands."""
        r = self._reply(
            self._exchange(
                lambda seq: encode_request(
                    MessageType.STEP,
                    self.session_id,
                    seq,
                    time_s,
                    state,
                    controls,
                    load_factor,
                )
            )
        )
        return Command(r.commands, r.flight_time_s, r.flight_step, r.phase, r.flags)

    def reset(self) -> None:
        """End the session's flight; the next :meth:`step` starts a new one at its state."""
        self._reply(self._exchange(lambda s: encode_request(MessageType.RESET, self.session_id, s)))

    def end(self) -> None:
        """End the flight and have the server forget the session."""
        self._reply(self._exchange(lambda s: encode_request(MessageType.CLOSE, self.session_id, s)))

    def stats(self) -> dict[str, int]:
        """The server's counters (:data:`~pilotclone.serve.wire.STATS_FIELDS`)."""
        data = self._exchange(lambda s: encode_request(MessageType.STATS, self.session_id, s))
        return decode_stats(data)


class RemotePilot:
    """The :class:`~pilotclone.sim.pilot.Pilot` protocol over the pilot server: one
    :class:`PilotClient` session per aircraft of the batch, created at :meth:`reset`.

    ``load_factor_fn()`` returns the batch's load factor (B,) sent with each frame (the
    learned pilot's ``an`` feature); without it the server computes it from its model.
    ``reset`` ends the sessions' flights, so the first ``act`` starts new ones at the trim
    states, as in-process.
    """

    name = "remote"

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        load_factor_fn: Callable[[], Array] | None = None,
        first_session_id: int = 1,
        **client_kwargs: object,
    ) -> None:
        self.server = (host, port)
        self._lf = load_factor_fn
        self._first_id = first_session_id
        self._kwargs = client_kwargs
        self.clients: list[PilotClient] = []
        self._last: list[Command] = []

    @classmethod
    def for_aircraft(cls, aircraft: object, host: str, port: int, **kwargs: object) -> RemotePilot:
        """Sending ``aircraft.load_factor`` with each frame, as the in-process pilot reads it."""
        return cls(host, port, load_factor_fn=lambda: aircraft.load_factor, **kwargs)  # type: ignore[attr-defined]

    def reset(self, trims: list[TrimPoint]) -> None:
        b = len(trims)
        while len(self.clients) < b:
            sid = self._first_id + len(self.clients)
            self.clients.append(PilotClient(*self.server, session_id=sid, **self._kwargs))  # type: ignore[arg-type]
        for c in self.clients[b:]:
            c.__exit__()
        del self.clients[b:]
        for c in self.clients:
            c.reset()
        self._last = []

    def act(self, t: float, x: Array, u: Array) -> Array:
        an = None if self._lf is None else np.asarray(self._lf(), dtype=np.float64)
        self._last = [
            c.step(t, x[i], u[i], load_factor=None if an is None else float(an[i]))
            for i, c in enumerate(self.clients)
        ]
        return np.stack([c.commands for c in self._last])

    def close(self) -> None:
        for c in self.clients:
            c.__exit__()
        self.clients = []

    @property
    def reference_rates(self) -> Array:
        return np.full((len(self.clients), 3), np.nan)

    @property
    def maneuver_rates(self) -> Array:
        return np.full((len(self.clients), 3), np.nan)

    @property
    def phase(self) -> np.ndarray:
        return np.array([c.phase for c in self._last] or [-1] * len(self.clients), dtype=np.int8)

    @property
    def finished(self) -> np.ndarray:
        return np.array([c.finished for c in self._last] or [False] * len(self.clients))


__all__ = [
    "Command",
    "ErrorCode",
    "NoReplyError",
    "PilotClient",
    "RemotePilot",
    "ServerErrorReply",
]
