"""NDI rate controller: tracking with the stated bandwidth, limits under saturation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.control import NDIConfig, NDIRateController


def _track(axis: int, ref_value: float, seconds: float = 2.0, vt: float = 750.0) -> np.ndarray:
    ac = F16()
    tp = ac.trim(vt, 15000.0)
    ctl = NDIRateController(ac)
    ac.reset(tp.state[None], tp.controls[None])
    ref = np.zeros((1, 3))
    ref[0, axis] = ref_value
    out = []
    for _ in range(int(seconds / 0.01)):
        x = np.array(ac.state)
        cmd = ctl.command(x, np.array(ac.controls), ref, x[:, 0] * 0 + vt, tp.controls[:1])
        ac.step(cmd, 0.01)
        out.append(ac.state[0, 6 + axis])
    return np.array(out)


@pytest.mark.parametrize(("axis", "value"), [(0, math.radians(30.0)), (1, math.radians(5.0))])
def test_rate_step_follows_first_order_bandwidth_without_steady_error(
    axis: int, value: float
) -> None:
    k = NDIConfig().bandwidth_rps[axis]
    resp = _track(axis, value)
    t = np.arange(1, resp.size + 1) * 0.01
    # one time constant plus the actuator lag (0.05 s): about 63 % of the step
    i = int(round((1.0 / k + 0.05) / 0.01)) - 1
    assert 0.5 * value < resp[i] < 0.8 * value
    ideal = value * (1 - np.exp(-k * np.maximum(t - 0.05, 0)))
    assert np.max(np.abs(resp - ideal)[t > 0.5]) < 0.1 * value  # shape of a first-order lag
    assert resp[-1] == pytest.approx(value, rel=0.02)  # no steady error


def test_commands_respect_limits_and_keep_direction_under_saturation() -> None:
    ac = F16()
    tp = ac.trim(600.0, 10000.0)
    ctl = NDIRateController(ac)
    x, u = tp.state[None], tp.controls[None]
    huge = np.array([[10.0, 0.0, 3.0]])
    cmd = ctl.command(x, u, huge, x[:, 0], u[:, 0])
    lim = ac.control_limits
    assert np.all(cmd >= lim.low - 1e-12) and np.all(cmd <= lim.high + 1e-12)
    # no surface is commanded further than its rate limit carries it in one controller period
    reach = lim.rate[1:] * ctl.config.command_period_s
    travel = np.abs(cmd[0, 1:] - u[0, 1:])
    assert np.all(travel <= reach + 1e-9)
    assert np.any(np.isclose(travel, reach))  # the binding surface sits on the box
    # direction-preserving: the saturated change is parallel to the unconstrained one
    small = ctl.command(x, u, huge * 1e-3, x[:, 0], u[:, 0])
    d_sat, d_lin = cmd[0, 1:] - u[0, 1:], small[0, 1:] - u[0, 1:]
    cos = d_sat @ d_lin / np.linalg.norm(d_sat) / np.linalg.norm(d_lin)
    assert cos > 0.99


def test_protection_caps_load_factor_and_alpha() -> None:
    ac = F16()
    tps = ac.trim_batch([900.0, 600.0], [10000.0, 20000.0])
    ctl = NDIRateController(ac)
    x0 = np.stack([t.state for t in tps])
    u0 = np.stack([t.controls for t in tps])
    ac.reset(x0, u0)
    pull = np.array([[0.0, 1.0, 0.0]] * 2)  # 57 deg/s: 13 g at 900 ft/s unprotected
    nz, alpha = [], []
    for _ in range(300):
        x = np.array(ac.state)
        ac.step(ctl.command(x, np.array(ac.controls), pull, x0[:, 0], u0[:, 0]), 0.01)
        nz.append(ac.load_factor)
        alpha.append(ac.state[:, 1].copy())
    assert np.max(nz) < 9.0
    assert np.max(alpha) < math.radians(40.0)


def test_bad_config() -> None:
    with pytest.raises(ValueError, match="bandwidth"):
        NDIConfig(bandwidth_rps=(1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="alpha limits"):
        NDIConfig(alpha_max_rad=math.radians(50))
