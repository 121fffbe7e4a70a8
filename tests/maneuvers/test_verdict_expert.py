"""The Split-S verdict judges the manoeuvre, not only the end state: look-alikes fail, each shape
criterion can fail alone, and the guided expert passes everywhere on the thesis grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from splits_kinematic import LEVEL_S, PULL_DPS, ROLL_DPS, X, Y, fly, level_turn, split_s

from pilotclone.aircraft import get_aircraft
from pilotclone.control import NDIRateController
from pilotclone.maneuvers import SplitS, SplitSCriteria, assess_split_s, track_split_s
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.grids import grid_axes, grid_points
from pilotclone.sim.rollout import rollout
from pilotclone.sim.trajectory import Trajectory

END_STATE = {
    "finite",
    "heading_change_deg",
    "final_phi_deg",
    "final_theta_deg",
    "final_gamma_deg",
    "max_load_factor_g",
    "alpha_max_deg",
    "alpha_min_deg",
    "min_altitude_ft",
}
LEVEL = (LEVEL_S, X, 0.0)
ROLL = (180.0 / ROLL_DPS, X, ROLL_DPS)
PULL = (180.0 / PULL_DPS, Y, PULL_DPS)  # ends at 13.2 s; the tracker settles at 14.96 s


def _failed(path: tuple[np.ndarray, np.ndarray, np.ndarray]) -> set[str]:
    v = assess_split_s(*path)
    assert v.success is not v.failed()
    return set(v.failed())


def test_a_level_180_turn_passes_the_end_state_but_fails_the_shape() -> None:
    """The old verdict's loophole: an 80 deg-bank level turn ends level on the reciprocal
    heading within every end-state limit."""
    path = level_turn()
    v = assess_split_s(*path)
    assert not v.success
    assert set(v.failed()) == {
        "inverted_before_dive",
        "min_flight_path_angle_deg",
        "pulled_through",
        "altitude_loss_ft",
        "inverted_episodes",
        "finished",
    }
    assert not END_STATE & set(v.failed())
    assert v.criteria["altitude_loss_ft"]["value"] == pytest.approx(0.0, abs=1.0)


def test_a_tumble_that_ends_level_on_the_reciprocal_heading_fails() -> None:
    """A Split-S, then two full rolls at 180 deg/s: still level on the reciprocal heading at
    the end, and settled, but it went inverted three times and rotated 1,080 deg."""
    path = fly([LEVEL, ROLL, PULL, (1.8, X, 0.0), (4.0, X, 180.0)], t_end=20.5)
    v = assess_split_s(*path)
    assert set(v.failed()) == {"inverted_episodes", "total_rotation_deg"}
    assert v.criteria["inverted_episodes"]["value"] == 3
    assert v.criteria["heading_change_deg"]["ok"] and v.criteria["final_phi_deg"]["ok"]


_WOBBLE = [(0.125, X, 20.0)] + [(0.25, X, s * 20.0) for s in (-1, 1, -1, 1, -1, 1)]
_WAG = [(0.25, X, 180.0)] + [(0.5, X, s * 180.0) for s in (-1, 1) * 6] + [(0.25, X, -180.0)]

SHAPE_BREAKERS = {
    # pushes over to a 40 deg dive, rolls inverted there, pulls through
    "push-over first": (
        lambda: fly([LEVEL, (2.0, Y, -20.0), ROLL, (140.0 / PULL_DPS, Y, PULL_DPS)]),
        {"inverted_before_dive"},
    ),
    # the loop plane tilted 45 deg from the vertical (rolls back to 135 deg before pulling):
    # it bottoms out at -45 deg and is only 124 deg banked at the dive entry; a plane tilted
    # less than 30 deg reaches -60 deg, so these two criteria go together
    "tilted loop": (
        lambda: fly([LEVEL, ROLL, (0.3, X, -150.0), PULL, (1.0, X, -45.0)]),
        {"inverted_before_dive", "min_flight_path_angle_deg"},
    ),
    # the run ends in the pull-out, nose 70 deg down, still pulling
    "ends in the dive": (
        lambda: split_s(t_end=9.6),
        {
            "pulled_through",
            "finished",
            "final_theta_deg",
            "final_gamma_deg",
            "final_body_rate_dps",
        },
    ),
    # a lazy 5 deg/s pull-through: 13,750 ft lost, > 3 half-loop diameters at 9 g
    "lazy pull-out": (
        lambda: fly([LEVEL, ROLL, (36.0, Y, 5.0)], t_end=45.0, h0_ft=20000.0),
        {"altitude_loss_ft"},
    ),
    # still rocking the wings +-2.5 deg at 20 deg/s in the last 1.5 s
    "wobbling at the end": (
        lambda: fly([LEVEL, ROLL, PULL, (5.3, X, 0.0), *_WOBBLE]),
        {"final_body_rate_dps"},
    ),
    # a second, full roll during the recovery
    "second roll": (
        lambda: fly([LEVEL, ROLL, PULL, (2.8, X, 0.0), (2.4, X, 150.0)]),
        {"inverted_episodes"},
    ),
    # wing rock of +-45 deg at 180 deg/s for 6.5 s: never inverted, 1,530 deg rotated
    "wing rock": (
        lambda: fly([LEVEL, ROLL, PULL, (2.3, X, 0.0), *_WAG], t_end=24.0),
        {"total_rotation_deg"},
    ),
    # ends 1.2 s after the pull-through: level, but not settled for 2 s
    "not settled": (lambda: split_s(t_end=14.2), {"finished"}),
}


@pytest.mark.parametrize("name", list(SHAPE_BREAKERS))
def test_each_shape_criterion_broken_alone_fails(name: str) -> None:
    make, expected = SHAPE_BREAKERS[name]
    assert _failed(make()) == expected


def test_the_breakers_cover_every_shape_criterion() -> None:
    broken = set().union(*(e for _, e in SHAPE_BREAKERS.values())) - END_STATE
    t, x, nz = split_s()
    assert broken == set(assess_split_s(t, x, nz).criteria) - END_STATE


def test_a_non_finite_run_fails() -> None:
    t, x, nz = split_s()
    x[300:, :] = np.nan  # diverged in the pull-out
    v = assess_split_s(t, x, nz)
    assert not v.success and v.failed() == ["finite"]


# --- the guided expert ------------------------------------------------------------------------


def _fly_expert(grid: str) -> Trajectory:
    ac = get_aircraft("f16")
    trims = ac.trim_batch(*grid_points(*grid_axes(grid)))
    return rollout(ac, ExpertPilot(NDIRateController(ac), SplitS()), trims, maneuver="split-s")


@pytest.fixture(scope="module")
def thesis56() -> Trajectory:
    return _fly_expert("thesis56")


@pytest.fixture(scope="module")
def heldout72() -> Trajectory:
    return _fly_expert("heldout72")


def test_every_expert_run_of_thesis56_passes(thesis56: Trajectory) -> None:
    traj = thesis56
    assert traj.batch_size == 56
    bad = []
    for i in range(traj.batch_size):
        v = assess_split_s(traj.time_s, traj.states[i], traj.load_factor[i])
        if not v.success:
            tp = traj.meta["trim_points"][i]
            bad.append((tp["speed_fps"], tp["altitude_ft"], v.failed()))
    assert not bad


def test_the_expert_clears_the_shape_thresholds_with_margin(thesis56: Trajectory) -> None:
    """The expert's worst run is at least half-way from the ideal to each threshold, so the
    thresholds are not tuned against it (measured: bank >= 179 deg at the dive entry, lowest
    flight-path angle -84..-89 deg, altitude loss 0.77..1.4 D, final rates <= 2 deg/s, total
    rotation <= 570 deg)."""
    traj, c = thesis56, SplitSCriteria()
    crit = [
        assess_split_s(traj.time_s, traj.states[i], traj.load_factor[i]).criteria
        for i in range(traj.batch_size)
    ]

    def worst(name: str, f=min) -> float:
        return f(k[name]["value"] for k in crit)

    assert worst("inverted_before_dive") >= 180.0 - c.inverted_tol_deg / 2
    assert worst("min_flight_path_angle_deg", max) <= (c.max_min_gamma_deg - 90.0) / 2
    loss = [k["altitude_loss_ft"] for k in crit]
    assert min(v["value"] / v["min"] for v in loss) >= 2.0
    assert max(v["value"] / v["max"] for v in loss) <= 0.6
    assert worst("final_body_rate_dps", max) <= c.max_final_rate_dps / 2
    assert worst("total_rotation_deg", max) <= (360.0 + c.max_total_rotation_deg) / 2


@pytest.mark.parametrize("grid", ["thesis56", "heldout72"])
def test_tracker_agrees_with_the_experts_own_phase_machine(grid: str, request) -> None:
    """Judged from the states alone, the expert finishes exactly when its phase machine says:
    the pull-through on the same sample, the settling within one sample."""
    traj: Trajectory = request.getfixturevalue(grid)
    t = traj.time_s
    phase = np.asarray(traj.meta["phase"])
    for i in range(traj.batch_size):
        tr = track_split_s(t, traj.states[i])
        assert tr.finished == bool(traj.meta["finished"][i])
        if (phase[i] >= 5).any():
            assert tr.pulled_through_s == pytest.approx(t[np.argmax(phase[i] >= 5)])
        if (phase[i] >= 6).any():
            assert abs(tr.settled_s - t[np.argmax(phase[i] >= 6)]) <= t[1] - t[0] + 1e-9
        assert math.isfinite(tr.inverted_s) and tr.inverted_s < tr.dive_s < tr.lowest_s
