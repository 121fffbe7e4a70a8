"""Command smoothness: the measure that shows a limit cycle, and the expert passing it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.control import NDIConfig, NDIRateController
from pilotclone.maneuvers import SplitS
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.grids import grid_axes, grid_points
from pilotclone.sim.rollout import rollout
from pilotclone.sim.smoothness import command_smoothness, split_s_pull_window

DT = 0.04


def _commands(elevator: np.ndarray) -> np.ndarray:
    c = np.zeros((1, elevator.size, 4))
    c[0, :, 1] = elevator
    return c


def test_an_oscillation_is_measured_and_a_smooth_ramp_is_not() -> None:
    t = np.arange(400) * DT
    window = ((t > 2.0) & (t < 14.0))[None]
    osc = command_smoothness(_commands(5.0 * np.sin(2 * math.pi * 1.0 * t)), window, DT)
    # a 1-Hz sine's 1-s average is zero: the residual is its amplitude, its RMS 5/sqrt(2)
    assert osc.residual_deg[0, 0] == pytest.approx(5.0, rel=0.02)
    assert osc.hf_rms_deg[0, 0] == pytest.approx(5.0 / math.sqrt(2.0), rel=0.05)
    ramp = command_smoothness(_commands(-10.0 + 1.5 * t), window, DT)
    assert ramp.residual_deg[0, 0] < 1e-9
    assert ramp.hf_rms_deg[0, 0] < 1e-9
    slow = command_smoothness(_commands(3.0 * np.sin(2 * math.pi * 0.1 * t)), window, DT)
    assert slow.hf_rms_deg[0, 0] < 0.05  # 0.1 Hz is a manoeuvre, not an oscillation


def test_short_or_missing_windows_give_nan() -> None:
    t = np.arange(100) * DT
    sm = command_smoothness(_commands(np.sin(t)), (t < 1.0)[None], DT)
    assert np.isnan(sm.residual_deg).all() and sm.run(0)["elevator_residual_deg"] is None


@pytest.fixture(scope="module")
def expert_flights():
    out = {}
    ac = F16()
    for g in ("thesis147", "heldout72"):
        s, a = grid_points(*grid_axes(g))
        trims = ac.trim_batch(list(s), list(a))
        out[g] = rollout(ac, ExpertPilot(NDIRateController(ac), SplitS()), trims)
    return out


@pytest.mark.parametrize("grid", ["thesis147", "heldout72"])
def test_expert_pulls_through_without_a_limit_cycle(expert_flights, grid: str) -> None:
    """Issue acceptance: every run's elevator residual <= 2 deg (the former protection's
    limit cycle reached 9.3 deg in 61 of 147 and 31 of 72 runs); q follows the protected
    reference within 2 deg/s RMS over the same window; alpha stays within 2 deg of the upper
    protection limit and above -10 deg."""
    traj = expert_flights[grid]
    window = split_s_pull_window(traj)
    assert window.any(axis=1).all()
    sm = command_smoothness(traj.commands, window, DT)
    assert np.nanmax(sm.residual_deg[:, 0]) <= 2.0
    e = np.degrees(traj.states[:, :, 7] - traj.reference_rates[:, :, 1])
    rmse = np.sqrt(np.nanmean(np.where(window, e**2, np.nan), axis=1))
    assert rmse.max() <= 2.0
    alpha = np.degrees(traj.states[:, :, 1])
    assert alpha.max() <= math.degrees(NDIConfig().alpha_max_rad) + 2.0
    assert alpha.min() >= -10.0
