"""The wire format at the byte offsets docs/wire-format.md gives."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from pilotclone.serve.wire import (
    REPLY_SIZE,
    REQUEST_SIZE,
    STATS_FIELDS,
    STATS_REPLY_SIZE,
    ErrorCode,
    MessageType,
    ReplyFlag,
    RequestFlag,
    WireError,
    decode_reply,
    decode_request,
    decode_stats,
    encode_reply,
    encode_request,
    encode_stats,
)


def test_request_bytes_at_the_documented_offsets() -> None:
    x = np.arange(1.0, 14.0)
    u = np.array([0.5, -2.0, 3.0, -4.0])
    d = encode_request(MessageType.STEP, 0xA1B2C3D4, 2**40 + 7, 12.5, x, u, 1.25)
    assert len(d) == REQUEST_SIZE == 176
    assert d[:4] == b"PCLP"
    assert struct.unpack_from("<HHIIQ", d, 4) == (2, 1, 0xA1B2C3D4, 3, 2**40 + 7)
    assert struct.unpack_from("<d", d, 24)[0] == 12.5
    assert struct.unpack_from("<13d", d, 32) == tuple(x)  # vt at 32 ... pow at 128
    assert struct.unpack_from("<d", d, 120)[0] == 12.0  # h
    assert struct.unpack_from("<4d", d, 136) == tuple(u)
    assert struct.unpack_from("<d", d, 168)[0] == 1.25
    r = decode_request(d)
    assert r.has_power and r.has_load_factor and r.seq == 2**40 + 7
    np.testing.assert_array_equal(r.state, x)
    # 12 states and no load factor: flags 0, power and load factor not sent
    d12 = encode_request(MessageType.STEP, 1, 1, 0.0, x[:12], u)
    assert struct.unpack_from("<I", d12, 12)[0] == 0
    assert decode_request(d12).flags == RequestFlag(0)
    with pytest.raises(ValueError, match="state must have 12 or 13 entries"):
        encode_request(MessageType.STEP, 1, 1, 0.0, x[:5], u)


def test_reply_bytes_at_the_documented_offsets() -> None:
    d = encode_reply(
        MessageType.COMMAND,
        9,
        44,
        flags=ReplyFlag.NEW_FLIGHT | ReplyFlag.FINISHED,
        time_s=3.0,
        commands=[0.3, 1.0, -2.0, 0.5],
        flight_time_s=0.0,
        flight_step=17,
        phase=4,
        detail="x" * 60,
    )
    assert len(d) == REPLY_SIZE == 136
    assert struct.unpack_from("<HHIIQ", d, 4) == (2, 16, 9, 5, 44)
    assert struct.unpack_from("<5d", d, 24) == (3.0, 0.3, 1.0, -2.0, 0.5)
    assert struct.unpack_from("<dIHh", d, 64) == (0.0, 17, 0, 4)
    assert struct.unpack_from("<II", d, 80) == (0, 0)  # the age (set when sent), reserved
    assert d[88:] == b"x" * 48  # the detail is cut to its 48 bytes
    r = decode_reply(d)
    assert r.flight_step == 17 and r.phase == 4 and r.error == ErrorCode.OK


def test_stats_reply_layout() -> None:
    counters = {k: i * 3 for i, k in enumerate(STATS_FIELDS)}
    d = encode_stats(2, 5, counters)
    assert len(d) == STATS_REPLY_SIZE == 224 and len(STATS_FIELDS) == 24
    assert struct.unpack_from("<II", d, 24) == (24, 0)
    assert STATS_FIELDS[10] == "late" and STATS_FIELDS[-1] == "error_superseded"
    assert struct.unpack_from("<Q", d, 32 + 8 * 23)[0] == 69  # error_superseded, last
    assert decode_stats(d) == counters


def test_a_reply_is_not_a_request() -> None:
    with pytest.raises(WireError, match="message type 17 is not a request") as e:
        decode_request(encode_reply(MessageType.ACK, 1, 1) + b"\0" * 48)
    assert e.value.code == ErrorCode.BAD_TYPE
