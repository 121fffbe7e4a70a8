"""Physics invariants of the native F-16 beyond the published tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16, check_aircraft
from pilotclone.aircraft.f16 import data as d
from pilotclone.aircraft.f16 import kernel as k
from pilotclone.aircraft.lookup import lerp1, lerp2
from pilotclone.errors import SimulationDivergedError


def _random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.column_stack(
        [
            rng.uniform(300, 900, n),
            rng.uniform(-0.1, 0.6, n),
            rng.uniform(-0.3, 0.3, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-1, 1, n),
            rng.uniform(-1, 1, n),
            rng.uniform(-1, 1, n),
            rng.uniform(-1e4, 1e4, n),
            rng.uniform(-1e4, 1e4, n),
            rng.uniform(0, 4e4, n),
            rng.uniform(0, 100, n),
        ]
    )
    u = np.column_stack(
        [
            rng.uniform(0, 1, n),
            rng.uniform(-25, 25, n),
            rng.uniform(-21.5, 21.5, n),
            rng.uniform(-30, 30, n),
        ]
    )
    return x, u


def test_batch_equals_single_evaluations(rng: np.random.Generator) -> None:
    ac = F16()
    x, u = _random_states(rng, 200)
    batch = ac.derivatives(x, u)
    singles = np.concatenate([ac.derivatives(x[i], u[i]) for i in range(200)])
    assert np.array_equal(batch, singles)
    assert np.isfinite(batch).all()


def test_heading_rotates_only_position_rates(rng: np.random.Generator) -> None:
    ac = F16()
    x, u = _random_states(rng, 50)
    x2 = x.copy()
    dpsi = 0.7
    x2[:, 5] += dpsi
    a, b = ac.derivatives(x, u), ac.derivatives(x2, u)
    others = [i for i in range(13) if i not in (9, 10)]
    np.testing.assert_allclose(b[:, others], a[:, others], rtol=1e-12, atol=1e-12)
    c, s = math.cos(dpsi), math.sin(dpsi)
    np.testing.assert_allclose(b[:, 9], c * a[:, 9] - s * a[:, 10], rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(b[:, 10], s * a[:, 9] + c * a[:, 10], rtol=1e-10, atol=1e-8)


def test_no_thrust_no_aero_is_free_fall(rng: np.random.Generator) -> None:
    x, _ = _random_states(rng, 20)
    x[:, 6:9] = 0.0  # no rotation: the body-axis acceleration is gravity alone
    for xi in x:
        out = np.empty(13)
        k.rigid_body(xi, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, out)
        # velocity in NED from the position rates; its time derivative must be (0, 0, g)
        vt, alpha, beta = xi[0], xi[1], xi[2]
        uvw = vt * np.array(
            [math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)]
        )
        cb, sb = math.cos(beta), math.sin(beta)
        ca, sa = math.cos(alpha), math.sin(alpha)
        vdot, adot, bdot = out[0], out[1], out[2]
        duvw = np.array(
            [
                vdot * ca * cb - vt * sa * cb * adot - vt * ca * sb * bdot,
                vdot * sb + vt * cb * bdot,
                vdot * sa * cb + vt * ca * cb * adot - vt * sa * sb * bdot,
            ]
        )
        phi, th, psi = xi[3], xi[4], xi[5]
        # body-to-NED rotation (3-2-1)
        cph, sph, cth, sth, cps, sps = (
            math.cos(phi),
            math.sin(phi),
            math.cos(th),
            math.sin(th),
            math.cos(psi),
            math.sin(psi),
        )
        r = np.array(
            [
                [cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
                [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
                [-sth, sph * cth, cph * cth],
            ]
        )
        np.testing.assert_allclose(r @ duvw, [0.0, 0.0, d.G_FPS2], atol=1e-9)
        np.testing.assert_allclose(out[3:9], 0.0, atol=1e-12)
        np.testing.assert_allclose(out[9:12], [*(r @ uvw)[:2], -(r @ uvw)[2]], rtol=1e-12)


@pytest.mark.parametrize(
    ("table", "x0", "dx", "name"),
    [(d.CZ, -10.0, 5.0, "CZ"), (d.DAMP[6], -10.0, 5.0, "Cmq")],
)
def test_1d_lookup_returns_node_values(table: np.ndarray, x0: float, dx: float, name: str) -> None:
    for i, v in enumerate(table):
        assert lerp1(np.ascontiguousarray(table), x0 + i * dx, x0, dx) == pytest.approx(
            v, abs=1e-15
        )


@pytest.mark.parametrize(
    ("table", "r0", "dr", "name"),
    [
        (d.CX, -24.0, 12.0, "CX"),
        (d.CM, -24.0, 12.0, "CM"),
        (d.DLDA, -30.0, 10.0, "DLDA"),
        (d.CL, 0.0, 5.0, "CL"),
    ],
)
def test_2d_lookup_returns_node_values(table: np.ndarray, r0: float, dr: float, name: str) -> None:
    t = np.ascontiguousarray(table)
    for i, j in np.ndindex(t.shape):
        got = lerp2(t, r0 + i * dr, r0, dr, -10.0 + 5.0 * j, -10.0, 5.0)
        assert got == pytest.approx(t[i, j], abs=1e-15), (name, i, j)


def test_thrust_at_nodes_and_between() -> None:
    # military power (50 %) at node (Mach 0.4, 20,000 ft) is the table value
    assert k.thrust(50.0, 20000.0, 0.4) == pytest.approx(d.THRUST_MIL[2, 2])
    assert k.thrust(0.0, 10000.0, 0.6) == pytest.approx(d.THRUST_IDLE[3, 1])
    assert k.thrust(100.0, 0.0, 1.0) == pytest.approx(d.THRUST_MAX[5, 0])
    mid = k.thrust(50.0, 15000.0, 0.4)
    assert mid == pytest.approx(0.5 * (d.THRUST_MIL[2, 1] + d.THRUST_MIL[2, 2]))


def test_outside_table_range_extrapolates_linearly() -> None:
    t = np.ascontiguousarray(d.CZ)
    slope_hi = (t[-1] - t[-2]) / 5.0
    assert lerp1(t, 50.0, -10.0, 5.0) == pytest.approx(t[-1] + 5.0 * slope_hi)
    slope_lo = (t[1] - t[0]) / 5.0
    assert lerp1(t, -20.0, -10.0, 5.0) == pytest.approx(t[0] - 10.0 * slope_lo)
    assert math.isnan(lerp1(t, math.nan, -10.0, 5.0))
    # the model stays finite (and defined) above the data range in alpha and altitude
    ac = F16()
    x = np.array([[600, math.radians(60), 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 55000, 50.0]])
    assert np.isfinite(ac.derivatives(x, np.array([[0.5, 0, 0, 0.0]]))).all()


def test_engine_power_lag_reaches_command() -> None:
    # TGEAR(0.5) = 32.47 %: the power state rises to it with RTAU time constant 1 s (dp <= 25)
    assert k.tgear(0.5) == pytest.approx(32.47)
    assert k.power_rate(30.0, k.tgear(0.5)) == pytest.approx(2.47)
    # afterburner to afterburner: rate 5/s
    assert k.power_rate(60.0, k.tgear(1.0)) == pytest.approx(5.0 * (100.0 - 60.0))


def test_actuators_respect_position_and_rate_limits() -> None:
    ac = F16()
    tp = ac.trim(600.0, 10000.0)
    ac.reset(tp.state[None], tp.controls[None])
    cmd = np.array([[2.0, 90.0, -90.0, 90.0]])  # far beyond every limit
    prev = ac.controls.copy()
    for _ in range(30):
        ac.step(cmd, 0.01)
        now = ac.controls.copy()
        rate = np.abs(now - prev)[0, 1:] / 0.01
        assert np.all(rate <= ac.control_limits.rate[1:] + 1e-9)
        prev = now
    assert now[0, 0] == 1.0
    ac.reset(tp.state[None], tp.controls[None])
    for _ in range(300):
        ac.step(cmd, 0.01)
    np.testing.assert_allclose(ac.controls[0, 1:], [25.0, -21.5, 30.0], atol=1e-9)


def test_actuator_lag_time_constant() -> None:
    ac = F16()
    tp = ac.trim(600.0, 10000.0)
    ac.reset(tp.state[None], tp.controls[None])
    cmd = tp.controls[None].copy()
    cmd[0, 2] = 0.5  # small aileron step: no rate limiting (0.5 * 20.2 = 10 deg/s < 80)
    for _ in range(5):  # one time constant is 4.95 steps; take 5 steps = 0.05 s
        ac.step(cmd, 0.01)
    expected = 0.5 * (1 - math.exp(-0.05 * 20.2))
    assert ac.controls[0, 2] - tp.controls[2] == pytest.approx(
        expected - tp.controls[2] * 0, rel=1e-3
    )


def test_check_aircraft_passes_for_native_f16() -> None:
    check_aircraft(F16())
    check_aircraft(F16(xcg=0.30), speed_fps=800.0, altitude_ft=20000.0)


@pytest.mark.parametrize(
    ("x", "msg"),
    [
        (np.zeros((3, 12)), r"x must have shape \(B, 13\)"),
        (np.zeros((2, 3, 13)), r"x must have shape \(B, 13\)"),
        (np.full((2, 13), np.nan), r"x contains non-finite values"),
    ],
)
def test_bad_state_raises_value_error(x: np.ndarray, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        F16().derivatives(x, np.zeros((x.shape[0], 4)))


def test_bad_controls_and_batch_mismatch() -> None:
    ac = F16()
    with pytest.raises(ValueError, match=r"u must have shape \(B, 4\)"):
        ac.derivatives(np.ones((2, 13)), np.zeros((2, 5)))
    with pytest.raises(ValueError, match="same batch size"):
        ac.derivatives(np.ones((2, 13)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="xcg"):
        F16(xcg=1.5)
    with pytest.raises(TypeError):
        F16(0.35)  # type: ignore[misc]  # xcg is keyword-only
    tp = ac.trim(600.0, 10000.0)
    ac.reset(np.tile(tp.state, (2, 1)))
    with pytest.raises(ValueError, match=r"commands must have shape \(2, 4\)"):
        ac.step(np.zeros((3, 4)), 0.01)
    with pytest.raises(ValueError, match="dt"):
        ac.step(np.zeros((2, 4)), 0.0)


def test_step_before_reset_and_divergence_are_reported() -> None:
    ac = F16()
    with pytest.raises(RuntimeError, match="reset"):
        ac.step(np.zeros((1, 4)), 0.01)
    tp = ac.trim(600.0, 10000.0)
    ac.reset(np.tile(tp.state, (2, 1)), np.tile(tp.controls, (2, 1)))
    before = np.array(ac.state)
    cmd = np.tile(tp.controls, (2, 1))
    cmd[1, 0] = np.nan
    with pytest.raises(SimulationDivergedError, match=r"batch rows \[1\]"):
        ac.step(cmd, 0.01)
    np.testing.assert_array_equal(ac.state, before)  # nothing of the last good state lost


def test_euler_quaternion_round_trip(rng: np.random.Generator) -> None:
    for _ in range(200):
        phi, th, psi = rng.uniform(-3.1, 3.1), rng.uniform(-1.5, 1.5), rng.uniform(-3.1, 3.1)
        got = k.quaternion_to_euler(*k.euler_to_quaternion(phi, th, psi))
        np.testing.assert_allclose(got, (phi, th, psi), atol=1e-12)


def test_step_pulls_through_vertical_without_euler_singularity() -> None:
    # nose-down pitch through theta = -90 deg (as in a Split-S): the quaternion attitude keeps
    # the step regular; the Euler angles flip (phi, psi by 180 deg) instead of blowing up
    ac = F16()
    x0 = np.array(
        [[700.0, 0.05, 0.0, 0.0, np.radians(-85.0), 0.0, 0.0, -0.4, 0.0, 0, 0, 15000, 50]]
    )
    ac.reset(x0, np.array([[0.5, 0.0, 0.0, 0.0]]))
    thetas = []
    for _ in range(100):
        x = ac.step(np.array([[0.5, 0.0, 0.0, 0.0]]), 0.01)
        thetas.append(x[0, 4])
    assert np.isfinite(x).all()
    assert min(thetas) > -np.pi / 2 - 1e-9
    assert abs(abs(x[0, 3]) - np.pi) < 0.2 and abs(abs(x[0, 5]) - np.pi) < 0.2  # flipped
