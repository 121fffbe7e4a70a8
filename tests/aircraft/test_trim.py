"""Trim options, the batched grid, and bad requests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16, TrimError, get_aircraft
from pilotclone.aircraft.trim import G_FPS2
from pilotclone.errors import UnknownNameError


def test_grid_trim_matches_single_trims() -> None:
    ac = F16()
    grid = ac.trim_grid([600.0, 750.0, 900.0], [10000.0, 20000.0])
    assert [(p.speed_fps, p.altitude_ft) for p in grid] == [
        (s, h) for s in (600.0, 750.0, 900.0) for h in (10000.0, 20000.0)
    ]
    for p in grid:
        one = ac.trim(p.speed_fps, p.altitude_ft)
        np.testing.assert_allclose(p.controls, one.controls, atol=1e-7)
        assert p.residual < 1e-12


def test_climb_trim_has_the_flight_path_angle() -> None:
    tp = F16().trim(600.0, 10000.0, gamma_rad=math.radians(5.0))
    x = tp.state
    xd = F16().derivatives(x[None], tp.controls[None])[0]
    gamma = math.asin(xd[11] / x[0])
    assert gamma == pytest.approx(math.radians(5.0), abs=1e-9)


def test_coordinated_turn_trim() -> None:
    rate = math.radians(10.0)
    ac = F16(xcg=0.30)
    tp = ac.trim(502.0, 0.0, turn_rate_rps=rate)
    xd = ac.derivatives(tp.state[None], tp.controls[None])[0]
    assert xd[5] == pytest.approx(rate, rel=1e-9)  # psi_dot is the turn rate
    assert abs(xd[3]) < 1e-9 and abs(xd[4]) < 1e-9  # phi, theta steady
    assert abs(tp.state[2]) < 1e-3  # coordinated: near-zero sideslip
    # bank close to the level-turn value tan(phi) = G / cos(alpha) with G = psi_dot V / g
    g_ = rate * 502.0 / G_FPS2
    assert tp.state[3] == pytest.approx(math.atan(g_ / math.cos(tp.state[1])), abs=1e-3)


def test_pullup_trim() -> None:
    ac = F16(xcg=0.30)
    tp = ac.trim(502.0, 0.0, pullup_rate_rps=0.1)
    assert tp.state[7] == pytest.approx(0.1)
    xd = ac.derivatives(tp.state[None], tp.controls[None])[0]
    assert xd[4] == pytest.approx(0.1)
    assert tp.residual < 1e-12


def test_pullup_beyond_full_throttle_names_the_limit() -> None:
    # the textbook's 0.3 rad/s pull-up at 502 ft/s needs throttle 1.023 (Table 3.6-3)
    with pytest.raises(TrimError, match="at its limit: throttle"):
        F16(xcg=0.30).trim(502.0, 0.0, pullup_rate_rps=0.3)


@pytest.mark.parametrize(
    ("vt", "h", "msg"),
    [
        (600.0, 55000.0, r"altitude 55000 ft: outside the engine data range 0\.\.50000 ft"),
        (600.0, -100.0, r"outside the engine data range"),
        (1200.0, 10000.0, r"Mach 1\.1\d\d is outside the data range 0\.\.1"),
        (0.0, 10000.0, r"must be > 0"),
        (100.0, 0.0, r"did not converge.*at its limit: .*alpha"),
    ],
)
def test_trim_outside_range_raises(vt: float, h: float, msg: str) -> None:
    with pytest.raises(TrimError, match=msg):
        F16().trim(vt, h)


def test_non_strict_batch_marks_failures() -> None:
    errors: list[tuple[int, str]] = []
    pts = F16().trim_batch([100.0, 600.0, 600.0], [0.0, 10000.0, 60000.0], strict=False,
                           errors=errors)  # fmt: skip
    assert pts[0] is None and pts[1] is not None and pts[2] is None
    assert [i for i, _ in errors] == [2, 0]  # range checks first, then the solver
    assert "outside the engine data range 0..50000 ft" in errors[0][1]
    assert "did not converge" in errors[1][1] and "at its limit" in errors[1][1]


def test_unknown_aircraft_names_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match="unknown aircraft 'f99'; valid: f16"):
        get_aircraft("f99")
    with pytest.raises(KeyError):
        get_aircraft("f99")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"turn_rate_rps": float("inf")}, "turn rate of inf deg/s: valid -180..180 deg/s"),
        ({"turn_rate_rps": 2.4e78}, "turn rate of 1.3751e\\+80 deg/s: valid -180..180"),
        ({"pullup_rate_rps": float("nan")}, "pull-up rate of nan deg/s: valid -180..180 deg/s"),
        ({"gamma_rad": float("inf")}, "flight-path angle of inf deg: it must lie strictly"),
        ({"gamma_rad": -np.pi / 2}, "flight-path angle of -90 deg: it must lie strictly between"),
    ],
)
def test_a_flight_condition_without_steady_flight_is_named(kwargs, message) -> None:
    """Found by the fuzz suite: an infinite or huge turn rate reached the solver as a numpy
    warning."""
    import warnings

    from pilotclone.errors import TrimError

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TrimError, match=message):
            F16().trim(700.0, 10000.0, **kwargs)
