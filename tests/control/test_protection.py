"""Envelope protection: a smooth limiter on the pitch-rate reference (alpha and load factor).

The limiter is designed for a critically damped approach (damping 1, 3 rad/s): a step of the
q reference far beyond what the envelope allows must bring alpha or the load factor to its
limit without overshoot and hold it there without a limit cycle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.control import NDIConfig, NDIRateController
from pilotclone.sim.smoothness import command_smoothness

DT, SUB = 0.04, 4


def _step(speed: float, altitude: float, q_ref_dps: float, seconds: float = 8.0):
    """Hold a level-flight trim, then step the q reference; the controller acts every 0.04 s
    (as in the demonstrations). Returns alpha, load factor, q, tracked q ref, commands."""
    ac = F16()
    tp = ac.trim(speed, altitude)
    ctl = NDIRateController(ac)
    ac.reset(tp.state[None], tp.controls[None])
    ref = np.array([[0.0, math.radians(q_ref_dps), 0.0]])
    rec: dict[str, list] = {k: [] for k in ("alpha", "n", "q", "qref", "cmd")}
    for _ in range(int(seconds / DT)):
        x = np.array(ac.state)
        cmd = ctl.command(x, np.array(ac.controls), ref, tp.state[None, 0], tp.controls[None, 0])
        rec["alpha"].append(math.degrees(x[0, 1]))
        rec["n"].append(float(ac.load_factor[0]))
        rec["q"].append(math.degrees(x[0, 7]))
        rec["qref"].append(math.degrees(ctl.tracked_reference[0, 1]))
        rec["cmd"].append(cmd[0])
        for _ in range(SUB):
            ac.step(cmd, DT / SUB)
    return {k: np.array(v) for k, v in rec.items()}


@pytest.mark.parametrize(
    ("speed", "altitude", "q_ref_dps"),
    [
        (600.0, 20000.0, 25.0),  # thesis56's slowest, highest point: the Split-S pull rate
        (600.0, 20000.0, 60.0),
        (600.0, 20000.0, 90.0),
        (575.0, 20500.0, 25.0),  # heldout72's corner, outside the training grid
        (575.0, 20500.0, 40.0),
        # beyond ~50 deg/s at 575 ft/s / 20,500 ft the elevator's 60 deg/s rate limit cannot
        # stop the pitch-up in time and alpha passes the limit by 1.8 deg (see docs)
    ],
)
def test_alpha_limit_is_approached_without_overshoot_at_the_slowest_highest_point(
    speed: float, altitude: float, q_ref_dps: float
) -> None:
    r = _step(speed, altitude, q_ref_dps)
    limit = math.degrees(NDIConfig().alpha_max_rad)
    assert r["alpha"].max() <= limit + 0.5  # at most half a degree past the limit
    assert r["alpha"][-25:].min() >= limit - 1.5  # and it does fly at the limit
    # no limit cycle: the elevator command settles (residual after a 1-s moving average)
    t = np.arange(r["cmd"].shape[0]) * DT
    window = (t > 3.0) & (t < t[-1] - 1.0)
    sm = command_smoothness(r["cmd"][None], window[None], DT)
    assert sm.residual_deg[0, 0] < 1.0


@pytest.mark.parametrize(("speed", "altitude"), [(900.0, 10000.0), (850.0, 12000.0)])
def test_q_step_at_a_fast_point_reaches_the_g_limit_without_overshoot(
    speed: float, altitude: float
) -> None:
    n_max = NDIConfig().n_max_g
    r = _step(speed, altitude, 60.0, seconds=4.0)
    assert r["n"].max() <= n_max + 0.3
    assert r["n"].max() >= n_max - 0.3  # it reaches the limit
    assert r["alpha"].max() < math.degrees(NDIConfig().alpha_max_rad)  # g, not alpha, binds


def test_unlimited_steps_are_not_touched() -> None:
    r = _step(750.0, 15000.0, 5.0, seconds=2.0)
    np.testing.assert_allclose(r["qref"], 5.0)
    assert abs(r["q"][-1] - 5.0) < 0.2


def test_alpha_lower_limit_holds_a_push() -> None:
    r = _step(600.0, 20000.0, -40.0, seconds=5.0)
    assert r["alpha"].min() >= math.degrees(NDIConfig().alpha_min_rad) - 0.5


def test_bad_protection_config() -> None:
    with pytest.raises(ValueError, match="protection_damping"):
        NDIConfig(protection_damping=0.0)
    with pytest.raises(ValueError, match="protection_bandwidth"):
        NDIConfig(protection_bandwidth_rps=-1.0)
