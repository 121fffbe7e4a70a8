"""The native F-16 against the textbook's published numbers (Stevens & Lewis, 2nd ed.)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16

# Table 3.5-2 check case, xcg = 0.4
CHECK_X = np.array([500, 0.5, -0.2, -1, 1, -1, 0.7, -0.8, 0.9, 1000, 900, 10000, 90.0])
CHECK_U = np.array([0.9, 20, -15, -20.0])
CHECK_XDOT = (
    "-75.23724",
    "-0.8813491",
    "-0.4759990",
    "2.505734",
    "0.3250820",
    "2.145926",
    "12.62679",
    "0.9649671",
    "0.5809759",
    "342.4439",
    "-266.7707",
    "248.1241",
    "-58.68999",
)


def _half_ulp(printed: str) -> float:
    """Half a unit in the last printed digit."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0**-decimals


def _one_unit(printed: str) -> float:
    """One unit in the last printed digit. The check case is printed with 7 significant digits
    from the textbook's single-precision (REAL*4, ~7.2 digits) Fortran, so its last digit is
    itself uncertain by about one unit; trims are printed with fewer digits and are held to
    half a unit."""
    return 2.0 * _half_ulp(printed)


@pytest.fixture(scope="module")
def check_xdot() -> np.ndarray:
    return F16(xcg=0.4).derivatives(CHECK_X[None], CHECK_U[None])[0]


@pytest.mark.parametrize("i", [0, 1, 2, 3, 4, 5, 9, 10, 11, 12])
def test_check_case_to_printed_digits(check_xdot: np.ndarray, i: int) -> None:
    printed = CHECK_XDOT[i]
    assert abs(check_xdot[i] - float(printed)) <= _one_unit(printed) * 1.0001, (
        f"xdot[{i}] = {check_xdot[i]:.9g}, textbook {printed}"
    )


@pytest.mark.xfail(
    strict=True,
    reason="Pdot/Qdot/Rdot differ from Table 3.5-2 by 2e-4/6e-5/1e-4 relative; the three public "
    "table copies agree at this point, the cause is open (see README, 'Known differences')",
)
@pytest.mark.parametrize("i", [6, 7, 8])
def test_check_case_angular_accelerations_to_printed_digits(check_xdot: np.ndarray, i: int) -> None:
    printed = CHECK_XDOT[i]
    assert abs(check_xdot[i] - float(printed)) <= _one_unit(printed)


@pytest.mark.parametrize("i", [6, 7, 8])
def test_check_case_angular_accelerations_within_3e4(check_xdot: np.ndarray, i: int) -> None:
    ref = float(CHECK_XDOT[i])
    assert abs(check_xdot[i] - ref) <= 3e-4 * abs(ref)


@pytest.mark.parametrize(
    ("xcg", "throttle", "elevator", "alpha"),
    [
        (0.35, "0.1385", "-0.7588", "0.03691"),
        (0.30, "0.1485", "-1.931", "0.03936"),
        (0.38, "0.1325", "-0.0559", "0.03544"),
    ],
)
def test_table_3_6_3_level_trims(xcg: float, throttle: str, elevator: str, alpha: str) -> None:
    tp = F16(xcg=xcg).trim(502.0, 0.0)
    for got, printed in (
        (tp.controls[0], throttle),
        (tp.controls[1], elevator),
        (tp.state[1], alpha),
    ):
        assert abs(got - float(printed)) <= _half_ulp(printed), (xcg, got, printed)
    assert tp.residual < 1e-12


@pytest.mark.parametrize(
    ("vt", "throttle", "alpha_deg", "elevator"),
    [
        (200, ".287", "19.7", ".723"),
        (300, ".122", "8.49", "-.591"),
        (500, ".137", "2.14", "-.756"),
        (700, ".282", ".382", "-.9"),
        (800, ".378", "-.045", "-.943"),
    ],
)
def test_table_3_6_2_trim_versus_speed(
    vt: float, throttle: str, alpha_deg: str, elevator: str
) -> None:
    tp = F16(xcg=0.35).trim(vt, 0.0)
    assert abs(tp.controls[0] - float(throttle)) <= _half_ulp(throttle)
    assert abs(math.degrees(tp.state[1]) - float(alpha_deg)) <= _half_ulp(alpha_deg)
    assert abs(tp.controls[1] - float(elevator)) <= _half_ulp(elevator)


@pytest.mark.parametrize(("vt", "h"), [(502.0, 0.0), (600.0, 10000.0), (900.0, 20000.0)])
def test_trim_holds_for_10_s(vt: float, h: float) -> None:
    ac = F16()
    tp = ac.trim(vt, h)
    ac.reset(tp.state[None], tp.controls[None])
    for _ in range(1000):
        x = ac.step(tp.controls[None], 0.01)
    assert abs(x[0, 0] - vt) < 1.0
    assert abs(x[0, 11] - h) < 10.0
    assert abs(x[0, 9] - vt * math.cos(0.0) * 10.0) < 5.0  # flew 10 s of straight track north


# Coordinated turn at 0.3 rad/s, 502 ft/s, sea level, xcg 0.35: the trim the textbook prints
# with 7 digits (Stevens & Lewis, 2nd ed., Sec. 3.6, the turn example; also in casadi_f16's
# test_f16.py as test_trim6).
TURN_X = np.array([502.0, 2.392628e-1, 5.061803e-4, 1.366289, 5.000808e-2, 2.340769e-1,
                   -1.499617e-2, 2.933811e-1, 6.084932e-2, 0.0, 0.0, 0.0, 6.412363e1])  # fmt: skip
TURN_U = np.array([8.349601e-1, -1.481766, 9.553108e-2, -4.118124e-1])


def test_published_turn_trim_is_an_equilibrium_of_the_model() -> None:
    # exercises the full moment equations (inertia coupling, engine angular momentum) at
    # alpha 13.7 deg, bank 78 deg
    xd = F16(xcg=0.35).derivatives(TURN_X[None], TURN_U[None])[0]
    assert abs(xd[0]) < 1e-4
    assert np.all(np.abs(xd[[1, 2, 3, 4]]) < 1e-6)
    assert np.all(np.abs(xd[6:9]) < 1e-5)
    assert xd[5] == pytest.approx(0.3, abs=1e-6)


def test_turn_trim_reproduces_the_published_one() -> None:
    tp = F16(xcg=0.35).trim(502.0, 0.0, turn_rate_rps=0.3)
    # well-conditioned quantities to the printed digits (half a unit of the 7th digit)
    pairs = [(tp.controls[0], TURN_U[0]), (tp.state[1], TURN_X[1]), (tp.state[3], TURN_X[3]),
             (tp.state[7], TURN_X[7])]  # fmt: skip
    for got, want in pairs:
        assert got == pytest.approx(want, rel=1e-6)
    assert tp.controls[1] == pytest.approx(TURN_U[1], abs=5e-5)
    np.testing.assert_allclose(tp.state[[4, 6, 8]], TURN_X[[4, 6, 8]], rtol=1e-5)
    # the lateral trim is weakly determined (the textbook's minimiser stopped at its cost
    # tolerance): aileron and rudder agree to 3e-5 deg, sideslip to 4e-7 rad
    assert tp.controls[2] == pytest.approx(TURN_U[2], abs=5e-5)
    assert tp.controls[3] == pytest.approx(TURN_U[3], abs=1e-4)
    assert tp.state[2] == pytest.approx(TURN_X[2], abs=1e-6)
