"""The server stays real-time: the newest frame of a session wins, every reply carries its
age, a reply past the deadline is flagged LATE, and a version-1 client is refused clearly."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.aircraft.base import TrimPoint
from pilotclone.serve import PilotServer, expert_spec
from pilotclone.serve.client import PilotClient
from pilotclone.serve.server import ServerError
from pilotclone.serve.wire import (
    REPLY_SIZE,
    ErrorCode,
    MessageType,
    ReplyFlag,
    decode_reply,
    encode_request,
)


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _step(trim: TrimPoint, session: int, seq: int, t: float) -> bytes:
    return encode_request(MessageType.STEP, session, seq, t, trim.state, trim.controls, 1.0)


def _served(server: PilotServer, batch) -> list:
    out: list = []
    server.serve_batch(batch, lambda reply, addr: out.append((decode_reply(reply), addr)))
    return out


@pytest.fixture
def clocked() -> tuple[PilotServer, _Clock]:
    clock = _Clock()
    server = PilotServer(expert_spec(F16()), port=0, warm=False, clock=clock, deadline_s=0.02)
    yield server, clock
    server.stop()


def test_the_newest_step_of_a_session_wins(clocked, trims) -> None:
    server, clock = clocked
    a, b = ("127.0.0.1", 4000), ("127.0.0.1", 4001)
    batch = [
        (_step(trims[0], 7, 1, 0.0), a, clock.t),
        (_step(trims[0], 7, 2, 0.04), a, clock.t),
        (_step(trims[1], 7, 1, 0.0), b, clock.t),  # another simulator, the same session id
        (_step(trims[0], 7, 3, 0.08), a, clock.t),
    ]
    got = _served(server, batch)
    assert [(r.seq, addr) for r, addr in got] == [(1, a), (2, a), (1, b), (3, a)]
    assert [r.type for r, _ in got] == [
        MessageType.ERROR, MessageType.ERROR, MessageType.COMMAND, MessageType.COMMAND
    ]  # fmt: skip
    assert got[0][0].error == got[1][0].error == ErrorCode.SUPERSEDED
    assert got[0][0].detail == "superseded by seq 3"
    # the superseded frames were not applied: seq 3 starts the flight
    assert got[3][0].flags & ReplyFlag.NEW_FLIGHT and got[3][0].flight_step == 0
    c = server.counters()
    assert (c["error_superseded"], c["steps"], c["received"]) == (2, 2, 4)


def test_every_reply_carries_its_age_and_a_late_one_is_flagged(clocked, trims) -> None:
    server, clock = clocked
    a = ("127.0.0.1", 4000)
    arrived = clock.t
    clock.t += 0.005  # served 5 ms after it arrived: within the 20-ms deadline
    ((r, _),) = _served(server, [(_step(trims[0], 1, 1, 0.0), a, arrived)])
    assert r.age_us == 5000 and not r.flags & ReplyFlag.LATE
    arrived = clock.t
    clock.t += 0.030
    ((r, _),) = _served(server, [(_step(trims[0], 1, 2, 0.04), a, arrived)])
    assert r.type == MessageType.COMMAND and r.age_us == 30000 and r.flags & ReplyFlag.LATE
    assert server.counters()["late"] == 1
    # a repeated frame's reply carries its own age, not the first one's
    arrived = clock.t
    ((r, _),) = _served(server, [(_step(trims[0], 1, 2, 0.04), a, arrived)])
    assert r.flags & ReplyFlag.REPEATED and r.age_us == 0 and not r.flags & ReplyFlag.LATE


def test_no_deadline_flags_nothing(trims) -> None:
    clock = _Clock()
    with PilotServer(expert_spec(F16()), port=0, warm=False, clock=clock, deadline_s=None) as s:
        arrived = clock.t
        clock.t += 10.0
        ((r, _),) = _served(s, [(_step(trims[0], 1, 1, 0.0), ("127.0.0.1", 1), arrived)])
        assert r.age_us == 10_000_000 and not r.flags & ReplyFlag.LATE


def test_a_version_1_client_is_refused_naming_both_versions(expert_server) -> None:
    frame = bytearray(_step(F16().trim(750.0, 15000.0), 3, 1, 0.0))
    struct.pack_into("<H", frame, 4, 1)
    reply = expert_server.handle(bytes(frame), ("127.0.0.1", 9), 0.0)
    assert len(reply) == REPLY_SIZE
    r = decode_reply(reply)
    assert r.error == ErrorCode.BAD_VERSION
    assert r.detail.startswith("wire version 1; this server speaks version 2")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"deadline_s": 0.0}, "deadline must be a number of ms > 0"),
        ({"deadline_s": float("nan")}, "deadline must be a number of ms > 0"),
        ({"max_queue": 0}, "max queue must be an integer 1..65536"),
    ],
)
def test_bad_deadline_or_queue_is_refused(kwargs, message) -> None:
    with pytest.raises(ServerError, match=message):
        PilotServer(expert_spec(F16()), port=0, warm=False, **kwargs)


def test_a_burst_over_the_socket_gets_only_current_commands(expert_server, trims) -> None:
    """A simulator that sends 50 frames at once (it fell behind): every frame is answered,
    each either with a command or SUPERSEDED, and the last one with a command."""
    host, port = expert_server.address
    with PilotClient(host, port, session_id=11, timeout_s=2.0) as client:
        for k in range(50):
            client._sock.send(_step(trims[0], 11, k + 1, 0.04 * k))
        replies = {}
        while len(replies) < 50:
            r = decode_reply(client._sock.recv(4096))
            replies[r.seq] = r
    kinds = {r.type for r in replies.values()}
    assert kinds <= {MessageType.COMMAND, MessageType.ERROR}
    assert all(r.error in (ErrorCode.OK, ErrorCode.SUPERSEDED) for r in replies.values())
    assert replies[50].type == MessageType.COMMAND
    assert np.isfinite(replies[50].commands).all()
