"""What the pilot server does with datagrams it cannot apply, stale frames, silence, a full
house and a taken port: an error reply with its code and a counter, and it keeps serving."""

from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest
from serve_helpers import CLIENT, RawPeer

from pilotclone.aircraft import F16
from pilotclone.policy import PolicyPilot
from pilotclone.serve import (
    ErrorCode,
    MessageType,
    PilotClient,
    PilotServer,
    PortInUseError,
    ServerErrorReply,
    expert_spec,
    policy_spec,
)
from pilotclone.serve.wire import REQUEST_SIZE, ReplyFlag, encode_request
from pilotclone.sim.rollout import rollout


def _frame(flight, i: int) -> tuple[float, np.ndarray, np.ndarray, float]:
    return flight.time_s[i], flight.states[0, i], flight.controls[0, i], flight.load_factor[0, i]


def _step(session: int, seq: int, flight, i: int) -> bytes:
    return encode_request(MessageType.STEP, session, seq, *_frame(flight, i))


def _patch(packet: bytes, offset: int, fmt: str, value: object) -> bytes:
    b = bytearray(packet)
    struct.pack_into(fmt, b, offset, value)
    return bytes(b)


def test_malformed_datagrams_get_errors_and_the_server_keeps_serving(
    policy_server: PilotServer, tiny_policy, trims
) -> None:
    ac = F16()
    local = rollout(ac, PolicyPilot.for_aircraft(tiny_policy, ac), trims[:1], n_samples=30)
    peer = RawPeer(policy_server.address)
    good = _step(5, 1, local, 0)
    rng = np.random.default_rng(20261214)
    cases: list[tuple[bytes, ErrorCode, str]] = [
        (rng.bytes(int(n)), ErrorCode.BAD_MAGIC, "not a pilotclone datagram")
        for n in rng.integers(4, 400, size=20)
    ]
    cases += [
        (b"", ErrorCode.TRUNCATED, "0 bytes"),
        (b"PC", ErrorCode.TRUNCATED, "2 bytes"),
        (good[:20], ErrorCode.TRUNCATED, "shorter than the 24-byte header"),
        (good[:100], ErrorCode.TRUNCATED, "100 bytes, a request is 176"),
        (good + b"\0" * 8, ErrorCode.BAD_SIZE, "184 bytes, a request is 176"),
        (_patch(good, 4, "<H", 3), ErrorCode.BAD_VERSION, "wire version 3; this server speaks"),
        (_patch(good, 6, "<H", 16), ErrorCode.BAD_TYPE, "message type 16 is not a request"),
        (_patch(good, 8, "<I", 0), ErrorCode.BAD_FIELD, "session id 0 is reserved"),
        (_patch(good, 12, "<I", 8 | 3), ErrorCode.BAD_FIELD, "reserved flag bits"),
        (_patch(good, 24, "<d", math.inf), ErrorCode.NON_FINITE, "time_s is inf"),
        (_patch(good, 32 + 8 * 3, "<d", math.nan), ErrorCode.NON_FINITE, "state[3] (phi) is nan"),
        (_patch(good, 32 + 8 * 12, "<d", math.nan), ErrorCode.NON_FINITE, "state[12] (pow)"),
        (_patch(good, 136 + 8, "<d", -math.inf), ErrorCode.NON_FINITE, "controls[1] (elevator)"),
        (_patch(good, 168, "<d", math.nan), ErrorCode.NON_FINITE, "load_factor is nan"),
        (_patch(good, 32, "<d", 0.0), ErrorCode.BAD_FIELD, "state[0] (vt) is 0.0 ft/s"),
    ]
    expected: dict[ErrorCode, int] = {}
    for data, code, detail in cases:
        r = peer.send(data)
        assert r.type == MessageType.ERROR and r.error == code, (data[:32], r)
        assert detail in r.detail, r.detail
        assert np.isnan(r.commands).all()
        expected[code] = expected.get(code, 0) + 1
    # a wrong-version or NaN datagram names its session and sequence number in the reply
    r = peer.send(_patch(good, 4, "<H", 9))
    assert (r.session, r.seq) == (5, 1)
    expected[ErrorCode.BAD_VERSION] += 1
    # fields that the flags say are absent are not read: NaN there is no error
    absent = _patch(_patch(good, 12, "<I", 0), 168, "<d", math.nan)
    absent = _patch(absent, 32 + 8 * 12, "<d", math.nan)
    r = peer.send(absent)
    assert r.type == MessageType.COMMAND and r.flags & ReplyFlag.NEW_FLIGHT
    peer.send(encode_request(MessageType.RESET, 5, 2))
    # the server still serves: a session among garbage flies as it does in-process
    with PilotClient(*policy_server.address, session_id=9, **CLIENT) as client:
        for i in range(30):
            if i % 5 == 2:  # garbage and a NaN frame of the live session, in between
                peer.send(rng.bytes(64))
                bad = _patch(_step(9, client.seq + 1, local, i), 32 + 8, "<d", math.nan)
                client._sock.send(bad)
                assert client._sock.recv(4096)[6] == MessageType.ERROR
                expected[ErrorCode.BAD_MAGIC] += 1
                expected[ErrorCode.NON_FINITE] += 1
            cmd = client.step(*_frame(local, i)[:3], load_factor=_frame(local, i)[3])
            np.testing.assert_array_equal(cmd.commands, local.commands[0, i])
        stats = client.stats()
    for code in ErrorCode:
        if code != ErrorCode.OK:
            assert stats[f"error_{code.name.lower()}"] == expected.get(code, 0), code
    peer.close()


def test_sequence_numbers_and_time(expert_server: PilotServer, trims) -> None:
    """Same sequence number: the same reply again, not applied twice; lower: STALE; a gap is
    fine; time must go forward within a flight."""
    ac = F16()
    tp = trims[0]
    peer = RawPeer(expert_server.address)
    x, u = tp.state, tp.controls
    first = peer.send(encode_request(MessageType.STEP, 3, 10, 5.0, x, u, 1.0))
    assert first.flags & ReplyFlag.NEW_FLIGHT and first.flight_time_s == 0.0
    again = peer.send(encode_request(MessageType.STEP, 3, 10, 5.0, x, u, 1.0))
    assert again.flags & ReplyFlag.REPEATED
    np.testing.assert_array_equal(again.commands, first.commands)
    assert expert_server.counters()["steps"] == 1
    stale = peer.send(encode_request(MessageType.STEP, 3, 9, 5.04, x, u, 1.0))
    assert stale.error == ErrorCode.STALE and "seq 9 < last applied 10" in stale.detail
    back = peer.send(encode_request(MessageType.STEP, 3, 11, 5.0, x, u, 1.0))
    assert back.error == ErrorCode.TIME_NOT_INCREASING
    gap = peer.send(encode_request(MessageType.STEP, 3, 50, 5.04, x, u, 1.0))
    assert gap.type == MessageType.COMMAND and gap.flight_step == 1
    assert gap.flight_time_s == pytest.approx(0.04, abs=1e-12)  # the pilot's clock: t - t0
    assert expert_server.counters()["repeated"] == 1
    peer.close()
    del ac


def test_timeout_and_reset_start_a_new_flight(tiny_policy, trims) -> None:
    ac = F16()
    local = rollout(ac, PolicyPilot.for_aircraft(tiny_policy, ac), trims[:1], n_samples=20)
    with (
        PilotServer(policy_spec(tiny_policy, F16()), port=0, session_timeout_s=0.2) as server,
        PilotClient(*server.address, **CLIENT) as client,
    ):
        for i in range(10):
            client.step(*_frame(local, i)[:3], load_factor=_frame(local, i)[3])
        time.sleep(0.5)  # silence beyond the timeout: the sweep ends the flight
        assert server.counters()["flights_active"] == 0
        # the next frame starts a flight from itself: the commands of a flight from there
        cmd = client.step(*_frame(local, 0)[:3], load_factor=_frame(local, 0)[3])
        assert cmd.new_flight and cmd.timed_out and cmd.flight_step == 0
        np.testing.assert_array_equal(cmd.commands, local.commands[0, 0])
        for i in range(1, 5):
            cmd = client.step(*_frame(local, i)[:3], load_factor=_frame(local, i)[3])
            np.testing.assert_array_equal(cmd.commands, local.commands[0, i])
            assert not cmd.new_flight and cmd.flight_step == i
        client.reset()
        cmd = client.step(*_frame(local, 0)[:3], load_factor=_frame(local, 0)[3])
        assert cmd.new_flight and not cmd.timed_out
        c = server.counters()
        assert (c["timeouts"], c["resets"], c["flights_started"]) == (1, 1, 3)


def test_timeout_without_sweep(tiny_policy, trims) -> None:
    """A flight found idle when its next datagram arrives ends then (clock given to handle)."""
    server = PilotServer(policy_spec(tiny_policy, F16()), port=0, session_timeout_s=1.0)
    try:
        tp = trims[0]
        addr = ("127.0.0.1", 40000)
        r = server.handle(
            encode_request(MessageType.STEP, 1, 1, 0.0, tp.state, tp.controls), addr, 10.0
        )
        assert r[6] == MessageType.COMMAND
        r = server.handle(
            encode_request(MessageType.STEP, 1, 2, 0.04, tp.state, tp.controls), addr, 10.9
        )
        assert int.from_bytes(r[12:16], "little") & ReplyFlag.NEW_FLIGHT == 0
        r = server.handle(
            encode_request(MessageType.STEP, 1, 3, 0.08, tp.state, tp.controls), addr, 12.0
        )
        flags = ReplyFlag(int.from_bytes(r[12:16], "little"))
        assert ReplyFlag.NEW_FLIGHT in flags and ReplyFlag.TIMED_OUT in flags
    finally:
        server.stop()


def test_busy_when_every_flight_slot_is_taken(trims) -> None:
    tp = trims[0]
    with PilotServer(expert_spec(F16()), port=0, max_sessions=1) as server:
        a = PilotClient(*server.address, session_id=1, **CLIENT)
        b = PilotClient(*server.address, session_id=2, **CLIENT)
        a.step(0.0, tp.state, tp.controls)
        with pytest.raises(ServerErrorReply, match=r"BUSY.*all 1 flight slots are taken") as e:
            b.step(0.0, tp.state, tp.controls)
        assert e.value.code == ErrorCode.BUSY
        a.end()  # CLOSE frees the slot
        assert b.step(0.0, tp.state, tp.controls).new_flight
        a.close()
        b.__exit__()


def test_port_in_use_is_a_clear_error() -> None:
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        with pytest.raises(PortInUseError, match=f"UDP port {port} on 127.0.0.1 is in use"):
            PilotServer(expert_spec(F16()), port=port, warm=False)
    finally:
        taken.close()


def test_request_size_is_the_documented_one() -> None:
    assert REQUEST_SIZE == 176


@pytest.mark.parametrize("server", ["policy_server", "expert_server"])
def test_physically_absurd_states_are_bad_fields_naming_the_range(
    request: pytest.FixtureRequest, server: str, trims
) -> None:
    """Finite but outside what the F-16 model is defined for (the altitude and Mach number
    of its engine data, alpha and beta within their definitions) or the control limits:
    BAD_FIELD with the field, its value and the valid range; no flight starts and no numpy
    warning is raised; the same session then flies a valid frame."""
    import warnings

    srv: PilotServer = request.getfixturevalue(server)
    tp = trims[0]
    peer = RawPeer(srv.address)
    cases = [
        (0, 1e300, "state[0] vt 1e+300 ft/s: Mach 9.47e+296 > 1"),
        (1, 1e6, "state[1] alpha 1e+06 not in -3.142..3.142 rad"),
        (2, -2.0, "state[2] beta -2 not in -1.571..1.571 rad"),
        (11, -1e9, "state[11] h -1e+09 not in 0..50000 ft"),
    ]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        for seq, (i, value, detail) in enumerate(cases, start=1):
            x = tp.state.copy()
            x[i] = value
            r = peer.send(encode_request(MessageType.STEP, 4, seq, 0.0, x, tp.controls, 1.0))
            assert r.type == MessageType.ERROR and r.error == ErrorCode.BAD_FIELD, r
            assert r.detail == detail, r.detail
        u = tp.controls.copy()
        u[0] = 50.0
        r = peer.send(encode_request(MessageType.STEP, 4, 9, 0.0, tp.state, u, 1.0))
        assert r.error == ErrorCode.BAD_FIELD and r.detail == "controls[0] throttle 50 not in 0..1"
        ok = peer.send(encode_request(MessageType.STEP, 4, 10, 0.0, tp.state, tp.controls, 1.0))
    assert ok.type == MessageType.COMMAND and ok.flags & ReplyFlag.NEW_FLIGHT
    assert not [w for w in seen if issubclass(w.category, RuntimeWarning)], seen
    peer.close()
