"""The pilot server's wire format, version 2: fixed-size little-endian UDP datagrams.

The byte-level specification, with offsets, is ``docs/wire-format.md``; this module is its
implementation, shared by the server (:mod:`pilotclone.serve.server`) and the client
(:mod:`pilotclone.serve.client`). Every datagram starts with the same 24-byte header::

    offset  size  type     field
    0       4     bytes    magic  b"PCLP"
    4       2     u16      version (2)
    6       2     u16      message type (:class:`MessageType`)
    8       4     u32      session id (chosen by the client, not 0)
    12      4     u32      flags (:class:`RequestFlag` / :class:`ReplyFlag`)
    16      8     u64      sequence number (chosen by the client, increasing per session)

A request (``STEP``, ``RESET``, ``CLOSE``, ``STATS``) is always :data:`REQUEST_SIZE` bytes:
the header, the time (f64), the 13 states (f64, :data:`~pilotclone.aircraft.base.STATE_NAMES`
order and units), the 4 applied controls (f64, throttle 0..1 and surfaces in deg) and the
normal load factor (f64, g). Only ``STEP`` reads the body. A reply (``COMMAND``, ``ACK``,
``ERROR``) is :data:`REPLY_SIZE` bytes; a ``STATS_REPLY`` is :data:`STATS_REPLY_SIZE` bytes.

Decoding never raises anything but :class:`WireError`, whose :attr:`WireError.code` is the
:class:`ErrorCode` the server answers with.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import numpy as np

from pilotclone.aircraft.base import CONTROL_NAMES, N_CONTROLS, N_STATES, STATE_NAMES, Array
from pilotclone.errors import PilotcloneError

MAGIC = b"PCLP"
VERSION = 2
#: What changed from version 1: the reply's age field (u32 microseconds) and a reserved u32
#: before the detail (a reply is 136 bytes, was 128), the SUPERSEDED error, the LATE flag and
#: the ``late`` counter. A version-1 client is refused.

_HEADER = struct.Struct("<4sHHIIQ")
_REQUEST = struct.Struct(f"<4sHHIIQd{N_STATES}d{N_CONTROLS}dd")
_REPLY = struct.Struct(f"<4sHHIIQd{N_CONTROLS}ddIHhII48s")
DETAIL_BYTES = 48
#: byte offset of the reply's age field (u32, microseconds)
AGE_OFFSET = 80

HEADER_SIZE = _HEADER.size  # 24
REQUEST_SIZE = _REQUEST.size  # 176
REPLY_SIZE = _REPLY.size  # 136


class MessageType(IntEnum):
    """The ``message type`` header field. 1-4 are requests, 16-19 replies."""

    STEP = 1  #: a frame: time, states, applied controls, load factor -> COMMAND
    RESET = 2  #: end the session's flight; the next STEP starts a new one -> ACK
    CLOSE = 3  #: end the flight and forget the session -> ACK
    STATS = 4  #: the server's counters -> STATS_REPLY
    COMMAND = 16  #: the pilot's commands for a STEP
    ACK = 17  #: RESET or CLOSE done
    ERROR = 18  #: the request was not applied; ``error code`` says why
    STATS_REPLY = 19  #: the counters of :data:`STATS_FIELDS`


REQUEST_TYPES = frozenset(
    {MessageType.STEP, MessageType.RESET, MessageType.CLOSE, MessageType.STATS}
)


class RequestFlag(IntFlag):
    """Flags of a STEP. Bits not named here must be 0."""

    HAS_POWER = 1  #: state[12] (engine power, percent) is given
    HAS_LOAD_FACTOR = 2  #: the load factor field is given


REQUEST_FLAGS_MASK = int(RequestFlag.HAS_POWER | RequestFlag.HAS_LOAD_FACTOR)


class ReplyFlag(IntFlag):
    """Flags of a reply."""

    NEW_FLIGHT = 1  #: this STEP started a flight: its state is the trim point, its time zero
    REPEATED = 2  #: the reply to a repeated sequence number (sent again, not re-applied)
    FINISHED = 4  #: the pilot's own phase machine has finished the maneuver
    FLIGHT_ENDED = 8  #: the session's flight was ended (PILOT_FAILED); the next STEP starts one
    TIMED_OUT = 16  #: the session's previous flight had timed out before this request
    LATE = 32  #: the reply left the server later than its deadline after the frame arrived


class ErrorCode(IntEnum):
    """The ``error code`` of an ERROR reply (0 in every other reply)."""

    OK = 0
    BAD_MAGIC = 1  #: not a pilotclone datagram (first 4 bytes are not b"PCLP")
    TRUNCATED = 2  #: shorter than the header or than its message type's size
    BAD_VERSION = 3  #: a version this server does not speak
    BAD_TYPE = 4  #: not a request type
    BAD_SIZE = 5  #: longer than its message type's size
    NON_FINITE = 6  #: NaN or infinity in a field that is read
    BAD_FIELD = 7  #: a field outside its valid values (session 0, reserved flags, speed <= 0)
    STALE = 8  #: sequence number below the session's last applied one
    TIME_NOT_INCREASING = 9  #: a STEP's time not after the flight's previous STEP
    BUSY = 10  #: every flight slot is taken (``max_sessions``)
    MISSING_FIELD = 11  #: power or load factor not given and this server cannot compute it
    PILOT_FAILED = 12  #: the pilot raised or gave non-finite commands; the flight was ended
    SUPERSEDED = 13  #: a newer STEP of the session arrived before this one was served: not applied


#: The counters of a STATS_REPLY, in order (u64 each): totals, then errors by code.
STATS_FIELDS: tuple[str, ...] = (
    "received",
    "replies",
    "steps",
    "flights_started",
    "flights_active",
    "repeated",
    "resets",
    "closes",
    "timeouts",
    "send_failures",
    "late",
    *(f"error_{c.name.lower()}" for c in ErrorCode if c != ErrorCode.OK),
)
_STATS_REPLY = struct.Struct(f"<4sHHIIQII{len(STATS_FIELDS)}Q")
STATS_REPLY_SIZE = _STATS_REPLY.size


class WireError(PilotcloneError, ValueError):
    """A datagram that cannot be applied; ``code`` is the :class:`ErrorCode` to answer with,
    ``session``/``seq`` what its header said (0 where it could not be read)."""

    def __init__(self, code: ErrorCode, message: str, session: int = 0, seq: int = 0) -> None:
        super().__init__(message)
        self.code = ErrorCode(code)
        self.session = session
        self.seq = seq


@dataclass(frozen=True)
class Request:
    """A decoded request. ``state`` (13,) and ``controls`` (4,) are float64; ``power`` and
    ``load factor`` are only meaningful with their :class:`RequestFlag`."""

    type: MessageType
    session: int
    flags: RequestFlag
    seq: int
    time_s: float
    state: Array
    controls: Array
    load_factor: float

    @property
    def has_power(self) -> bool:
        return bool(self.flags & RequestFlag.HAS_POWER)

    @property
    def has_load_factor(self) -> bool:
        return bool(self.flags & RequestFlag.HAS_LOAD_FACTOR)


@dataclass(frozen=True)
class Reply:
    """A decoded COMMAND, ACK or ERROR. ``commands`` (4,) NaN unless COMMAND."""

    type: MessageType
    session: int
    flags: ReplyFlag
    seq: int
    time_s: float
    commands: Array
    flight_time_s: float
    flight_step: int
    error: ErrorCode
    phase: int
    #: microseconds from the frame's arrival at the server to the reply's sending
    age_us: int
    detail: str


_FIELD_NAMES = (
    "time_s",
    *(f"state[{i}] ({n})" for i, n in enumerate(STATE_NAMES)),
    *(f"controls[{i}] ({n})" for i, n in enumerate(CONTROL_NAMES)),
    "load_factor",
)


_BODY_FIELDS = len(_FIELD_NAMES)  # 19 f64 after the header
#: Which body fields a STEP with given flags reads (power and load factor only if flagged).
_READ = {
    f: np.array(
        [True] * (1 + N_STATES - 1)
        + [bool(f & RequestFlag.HAS_POWER)]
        + [True] * N_CONTROLS
        + [bool(f & RequestFlag.HAS_LOAD_FACTOR)]
    )
    for f in range(REQUEST_FLAGS_MASK + 1)
}


def encode_request(
    type: MessageType,
    session: int,
    seq: int,
    time_s: float = 0.0,
    state: Array | None = None,
    controls: Array | None = None,
    load_factor: float | None = None,
) -> bytes:
    """A request datagram. ``state`` may have 12 entries (no engine power) or 13; the flags
    say which of power and load factor are given."""
    flags = 0
    x = np.zeros(N_STATES) if state is None else np.asarray(state, dtype=np.float64).ravel()
    if x.size == N_STATES:
        if state is not None:
            flags |= RequestFlag.HAS_POWER
    elif x.size == N_STATES - 1:
        x = np.append(x, 0.0)
    else:
        raise ValueError(f"state must have 12 or 13 entries ({STATE_NAMES}), got {x.size}")
    u = np.zeros(N_CONTROLS) if controls is None else np.asarray(controls, np.float64).ravel()
    if u.size != N_CONTROLS:
        raise ValueError(f"controls must have 4 entries ({CONTROL_NAMES}), got {u.size}")
    if load_factor is not None:
        flags |= RequestFlag.HAS_LOAD_FACTOR
    an = 0.0 if load_factor is None else float(load_factor)
    return _REQUEST.pack(
        MAGIC, VERSION, int(type), session, flags, seq, float(time_s), *x.tolist(), *u.tolist(), an
    )


def _header(data: bytes) -> tuple[int, int, int, int]:
    """(type, session, flags, seq) of a datagram whose magic, size >= header and version are
    right; :class:`WireError` otherwise."""
    if len(data) >= 4 and data[:4] != MAGIC:
        raise WireError(ErrorCode.BAD_MAGIC, f"not a pilotclone datagram (magic {data[:4]!r})")
    if len(data) < HEADER_SIZE:
        raise WireError(
            ErrorCode.TRUNCATED, f"{len(data)} bytes, shorter than the {HEADER_SIZE}-byte header"
        )
    _, version, mtype, session, flags, seq = _HEADER.unpack_from(data)
    if version != VERSION:
        raise WireError(
            ErrorCode.BAD_VERSION,
            f"wire version {version}; this server speaks version {VERSION}",
            session,
            seq,
        )
    return mtype, session, flags, seq


def decode_request(data: bytes) -> Request:
    """Check and decode a request datagram (the checks of ``docs/wire-format.md``, in order).

    A STEP's time, its 12 flight states, its controls and, when flagged, its power and load
    factor must be finite and its speed positive.
    """
    mtype, session, flags, seq = _header(data)
    if mtype not in REQUEST_TYPES:
        raise WireError(
            ErrorCode.BAD_TYPE,
            f"message type {mtype} is not a request (1 STEP, 2 RESET, 3 CLOSE, 4 STATS)",
            session,
            seq,
        )
    if len(data) != REQUEST_SIZE:
        code = ErrorCode.TRUNCATED if len(data) < REQUEST_SIZE else ErrorCode.BAD_SIZE
        raise WireError(code, f"{len(data)} bytes, a request is {REQUEST_SIZE}", session, seq)
    if session == 0:
        raise WireError(ErrorCode.BAD_FIELD, "session id 0 is reserved", session, seq)
    if flags & ~REQUEST_FLAGS_MASK:
        raise WireError(
            ErrorCode.BAD_FIELD,
            f"reserved flag bits set (flags {flags:#x}, valid bits {REQUEST_FLAGS_MASK:#x})",
            session,
            seq,
        )
    body = np.frombuffer(data, dtype="<f8", count=_BODY_FIELDS, offset=HEADER_SIZE).copy()
    mt = MessageType(mtype)
    if mt == MessageType.STEP:
        bad = _READ[flags] & ~np.isfinite(body)  # only the fields that are read
        if bad.any():
            i = int(np.argmax(bad))
            raise WireError(ErrorCode.NON_FINITE, f"{_FIELD_NAMES[i]} is {body[i]}", session, seq)
        if not body[1] > 0.0:
            raise WireError(
                ErrorCode.BAD_FIELD, f"state[0] (vt) is {body[1]} ft/s; must be > 0", session, seq
            )
    return Request(
        type=mt,
        session=session,
        flags=RequestFlag(flags),
        seq=seq,
        time_s=float(body[0]),
        state=body[1 : 1 + N_STATES],
        controls=body[1 + N_STATES : 1 + N_STATES + N_CONTROLS],
        load_factor=float(body[-1]),
    )


def encode_reply(
    type: MessageType,
    session: int,
    seq: int,
    *,
    flags: int = 0,
    time_s: float = math.nan,
    commands: Array | None = None,
    flight_time_s: float = math.nan,
    flight_step: int = 0,
    error: ErrorCode = ErrorCode.OK,
    phase: int = -1,
    detail: str = "",
    age_us: int = 0,
) -> bytes:
    """A COMMAND, ACK or ERROR datagram; ``detail`` is cut to 48 ASCII bytes; ``age_us``
    the reply's age (microseconds from the frame's arrival; the server writes it when it
    sends the reply, :func:`set_age`)."""
    c = (math.nan,) * N_CONTROLS if commands is None else np.asarray(commands, np.float64).tolist()
    text = detail.encode("ascii", "replace")[:DETAIL_BYTES]
    return _REPLY.pack(
        MAGIC,
        VERSION,
        int(type),
        session,
        int(flags),
        seq,
        float(time_s),
        *c,
        float(flight_time_s),
        flight_step,
        int(error),
        phase,
        min(max(int(age_us), 0), 2**32 - 1),
        0,
        text,
    )


def set_age(reply: bytearray, age_s: float, late: bool) -> None:
    """Write the age (seconds, stored in microseconds) into a reply about to be sent, and the
    LATE flag when ``late``."""
    struct.pack_into("<I", reply, AGE_OFFSET, min(max(round(age_s * 1e6), 0), 2**32 - 1))
    if late:
        (flags,) = struct.unpack_from("<I", reply, 12)
        struct.pack_into("<I", reply, 12, flags | int(ReplyFlag.LATE))


def decode_reply(data: bytes) -> Reply:
    """Decode a COMMAND, ACK or ERROR datagram (:class:`WireError` if it is none of them)."""
    mtype, session, flags, seq = _header(data)
    if mtype not in (MessageType.COMMAND, MessageType.ACK, MessageType.ERROR):
        raise WireError(ErrorCode.BAD_TYPE, f"message type {mtype} is not a reply", session, seq)
    if len(data) != REPLY_SIZE:
        raise WireError(ErrorCode.BAD_SIZE, f"{len(data)} bytes, a reply is {REPLY_SIZE}")
    v = _REPLY.unpack_from(data)
    try:
        err = ErrorCode(v[13])
    except ValueError:
        raise WireError(ErrorCode.BAD_FIELD, f"unknown error code {v[13]}") from None
    return Reply(
        type=MessageType(mtype),
        session=session,
        flags=ReplyFlag(flags),
        seq=seq,
        time_s=v[6],
        commands=np.array(v[7 : 7 + N_CONTROLS]),
        flight_time_s=v[11],
        flight_step=v[12],
        error=err,
        phase=v[14],
        age_us=v[15],
        detail=v[17].rstrip(b"\0").decode("ascii", "replace"),
    )


def encode_stats(session: int, seq: int, counters: dict[str, int]) -> bytes:
    """A STATS_REPLY with ``counters`` (every name of :data:`STATS_FIELDS`)."""
    return _STATS_REPLY.pack(
        MAGIC,
        VERSION,
        int(MessageType.STATS_REPLY),
        session,
        0,
        seq,
        len(STATS_FIELDS),
        0,
        *(int(counters[k]) for k in STATS_FIELDS),
    )


def decode_stats(data: bytes) -> dict[str, int]:
    """The counters of a STATS_REPLY datagram, by name."""
    mtype, session, _, seq = _header(data)
    if mtype != MessageType.STATS_REPLY or len(data) != STATS_REPLY_SIZE:
        raise WireError(
            ErrorCode.BAD_TYPE,
            f"not a STATS_REPLY (type {mtype}, {len(data)} bytes, expected {STATS_REPLY_SIZE})",
            session,
            seq,
        )
    v = _STATS_REPLY.unpack_from(data)
    return dict(zip(STATS_FIELDS, v[8:], strict=True))


def header_of(data: bytes) -> tuple[int, int, int]:
    """(type, session, seq) of any datagram with a complete header (no other checks), for
    matching replies; (0, 0, 0) when shorter than the header."""
    if len(data) < HEADER_SIZE:
        return 0, 0, 0
    _, _, mtype, session, _, seq = _HEADER.unpack_from(data)
    return mtype, session, seq


def step_of(data: bytes) -> tuple[int, int] | None:
    """(session, seq) of a datagram that is a STEP of this version and size (its body
    unchecked), else None: what the server needs to tell which STEP of a session is newest."""
    if len(data) != REQUEST_SIZE or data[:4] != MAGIC:
        return None
    _, version, mtype, session, _, seq = _HEADER.unpack_from(data)
    if version != VERSION or mtype != MessageType.STEP:
        return None
    return session, seq
