"""The native F-16 against the textbook's published numbers (Stevens & Lewis, 2nd ed.)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from textbook_single import angular_accelerations

from pilotclone.aircraft import F16
from pilotclone.aircraft.f16 import data as d
from pilotclone.aircraft.f16 import kernel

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


@pytest.mark.parametrize("i", [0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12])
def test_check_case_to_printed_digits(check_xdot: np.ndarray, i: int) -> None:
    printed = CHECK_XDOT[i]
    assert abs(check_xdot[i] - float(printed)) <= _one_unit(printed) * 1.0001, (
        f"xdot[{i}] = {check_xdot[i]:.9g}, textbook {printed}"
    )


def test_check_case_qdot_within_the_textbooks_single_precision_rounding(
    check_xdot: np.ndarray,
) -> None:
    # Qdot = 0.96496688 in double precision against the printed 0.9649671 (2.2 units of the
    # last digit). The textbook's own arithmetic replayed in float32 gives 0.9649672: its
    # rounding moves Qdot by 3.3e-7, so the double-precision value is held to that envelope
    # and the float32 replay to one unit (next test).
    qdot32 = angular_accelerations(CHECK_X, CHECK_U, 0.4)[1]
    assert abs(check_xdot[7] - qdot32) < 4e-7
    assert abs(check_xdot[7] - float(CHECK_XDOT[7])) <= 3 * _one_unit(CHECK_XDOT[7])


@pytest.mark.parametrize("i", [6, 7, 8])
def test_check_case_angular_accelerations_in_single_precision(i: int) -> None:
    # the float32 replay of the textbook's build-up prints the same digits (to one unit)
    got = angular_accelerations(CHECK_X, CHECK_U, 0.4)[i - 6]
    printed = CHECK_XDOT[i]
    assert abs(got - float(printed)) <= _one_unit(printed) * 1.0001, (got, printed)


def test_check_case_needs_the_textbooks_rounded_inertia_constants() -> None:
    # c1..c9 are the inertias of Table 3.4-1 rounded to the printed digits (c1 = -.770 to
    # three, the others to four significant digits) ...
    jx, jy, jz, jxz = d.JXX, d.JYY, d.JZZ, d.JXZ
    gam = jx * jz - jxz**2
    exact = [
        ((jy - jz) * jz - jxz**2) / gam, (jx - jy + jz) * jxz / gam, jz / gam, jxz / gam,
        (jz - jx) / jy, jxz / jy, 1 / jy, (jx * (jx - jy) + jxz**2) / gam, jx / gam,
    ]  # fmt: skip
    rounded = [d.C1, d.C2, d.C3, d.C4, d.C5, d.C6, d.C7, d.C8, d.C9]
    digits = [3, 4, 4, 4, 4, 4, 4, 4, 4]
    for c, e, n in zip(rounded, exact, digits, strict=True):
        half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(c))) - n + 1)
        assert abs(c - e) <= half_unit, (c, e)
        assert abs(c - e) > 1e-6 * abs(e)  # really rounded, not the exact value
    # ... and the printed Pdot is only reached with the rounded ones: the unrounded inertias
    # give 12.62427, 250 units of the last printed digit away
    x, u = CHECK_X, CHECK_U
    cl, cn = _roll_yaw_coefficients(x, u)
    qbsb = _qbar(x) * d.S_FT2 * d.B_FT
    p, q, r = x[6:9]
    pdot_exact = (exact[1] * p + exact[0] * r + exact[3] * d.HENG) * q + qbsb * (
        exact[2] * cl + exact[3] * cn
    )
    assert abs(pdot_exact - 12.62679) > 2e-3


def _qbar(x: np.ndarray) -> float:
    return kernel.atmosphere(x[0], x[11])[1]


def _roll_yaw_coefficients(x: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    c = kernel.aero_coefficients(x[0], x[1], x[2], x[6], x[7], x[8], u[1], u[2], u[3], 0.4)
    return c[3], c[5]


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
