"""Split-S verdicts and the phase tracker on kinematic trajectories, and rate-profile files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from splits_kinematic import LEVEL_S, PULL_DPS, ROLL_DPS, X, Y, fly, level_turn, split_s

from pilotclone.maneuvers import (
    TRACK_PHASES,
    SplitSCriteria,
    assess_split_s,
    body_z_down,
    track_split_s,
)
from pilotclone.maneuvers.replay import RateProfile, RateProfileError
from pilotclone.maneuvers.split_s import flight_path_angle

ALPHA = 0.03  # rad, the kinematic paths' constant angle of attack


def _good() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A real Split-S shape at 600 ft/s from 12,000 ft: level, roll inverted, half-loop
    through the vertical, level on the reciprocal heading 3,440 ft lower (20 s)."""
    return split_s()


def test_good_split_s_passes() -> None:
    t, x, nz = _good()
    v = assess_split_s(t, x, nz)
    assert v.success, v.failed()
    c = v.criteria
    assert c["heading_change_deg"]["value"] == pytest.approx(180.0, abs=0.1)
    assert c["min_flight_path_angle_deg"]["value"] < -88.0  # through the vertical
    assert c["altitude_loss_ft"]["value"] == pytest.approx(2 * 600 / math.radians(PULL_DPS), 5)
    assert c["inverted_episodes"]["value"] == 1
    assert c["total_rotation_deg"]["value"] == pytest.approx(360.0, abs=1.0)


def test_the_kinematic_split_s_flips_euler_angles_at_the_vertical() -> None:
    """What the tracker must survive: phi and psi jump by 180 deg where theta passes -90 deg,
    the body z-axis component cos(phi) cos(theta) does not."""
    t, x, _ = _good()
    jump = np.abs(np.angle(np.exp(1j * np.diff(x[:, 5]))))
    assert jump.max() > math.radians(170)
    assert np.abs(np.diff(np.cos(x[:, 3]))).max() > 1.9  # cos(phi) alone: upright at once
    # a unit vector's component moves at most |omega| dt per sample
    step = np.linalg.norm(x[:, 6:9], axis=1).max() * (t[1] - t[0])
    assert np.abs(np.diff(body_z_down(x))).max() <= step + 1e-9


def test_tracker_events_of_the_kinematic_split_s() -> None:
    t, x, _ = _good()
    tr = track_split_s(t, x)
    roll_end = LEVEL_S + 180.0 / ROLL_DPS
    assert tr.roll_start_s == pytest.approx(LEVEL_S + 15.0 / ROLL_DPS, abs=0.05)
    assert tr.inverted_s == pytest.approx(LEVEL_S + 150.0 / ROLL_DPS, abs=0.05)
    assert tr.dive_s == pytest.approx(roll_end + 30.0 / PULL_DPS, abs=0.05)
    assert tr.lowest_s == pytest.approx(roll_end + 90.0 / PULL_DPS, abs=0.05)
    assert tr.min_gamma_deg < -88.0
    assert tr.pulled_through_s == pytest.approx(roll_end + 175.0 / PULL_DPS, abs=0.05)
    assert tr.settled_s == pytest.approx(tr.pulled_through_s + 2.0, abs=1e-6)
    assert tr.finished and tr.inverted_episodes == 1
    # one sample per phase change, in order, every phase visited
    assert tr.phase.shape == t.shape
    assert np.all(np.diff(tr.phase) >= 0)
    assert set(np.unique(tr.phase)) == set(range(len(TRACK_PHASES)))
    for k, (name, when) in enumerate(tr.events().items(), start=1):
        assert t[np.argmax(tr.phase >= k)] == pytest.approx(when), name


@pytest.mark.parametrize("roll_dps", [ROLL_DPS, -ROLL_DPS])
@pytest.mark.parametrize("psi0", [0.0, 2.5, -3.0])
def test_tracker_is_indifferent_to_roll_direction_and_heading(roll_dps: float, psi0: float) -> None:
    t, x, nz = fly([(LEVEL_S, X, 0.0), (1.2, X, roll_dps), (9.0, Y, PULL_DPS)], psi0_rad=psi0)
    ref = track_split_s(*_good()[:2])
    tr = track_split_s(t, x)
    assert tr.events() == pytest.approx(ref.events())
    assert assess_split_s(t, x, nz).success


def test_tracker_on_a_level_turn_finds_no_split_s() -> None:
    t, x, _ = level_turn()
    tr = track_split_s(t, x)
    assert not tr.finished
    assert math.isnan(tr.inverted_s) and math.isnan(tr.pulled_through_s)
    assert tr.inverted_episodes == 0
    assert np.all(tr.phase == 0)


def test_tracker_matches_nothing_on_non_finite_samples() -> None:
    t, x, _ = _good()
    x[200:, :] = np.nan  # diverged in the dive
    tr = track_split_s(t, x)
    assert math.isfinite(tr.dive_s) and math.isnan(tr.pulled_through_s) and not tr.finished


def _set_final_gamma(x: np.ndarray, nz: np.ndarray) -> None:
    x[-1, 4], x[-1, 1] = math.radians(9.0), math.radians(-3.0)  # theta 9, gamma 12 deg


def _lower_everything(x: np.ndarray, nz: np.ndarray) -> None:
    x[:, 11] -= x[:, 11].min() - 900.0


LATE = 425  # t = 17 s: after the tracker has settled


@pytest.mark.parametrize(
    ("breaker", "expected"),
    [
        (lambda x, nz: x.__setitem__((slice(None), 5), 0.3), {"heading_change_deg"}),
        (lambda x, nz: x.__setitem__((-1, 3), math.radians(30)), {"final_phi_deg"}),
        (  # a nose-up attitude also lifts the flight path
            lambda x, nz: x.__setitem__((-1, 4), math.radians(20) + ALPHA),
            {"final_theta_deg", "final_gamma_deg"},
        ),
        (_set_final_gamma, {"final_gamma_deg"}),
        (lambda x, nz: nz.__setitem__(250, 9.5), {"max_load_factor_g"}),
        (lambda x, nz: x.__setitem__((LATE, 1), math.radians(50)), {"alpha_max_deg"}),
        (lambda x, nz: x.__setitem__((LATE, 1), math.radians(-12)), {"alpha_min_deg"}),
        (_lower_everything, {"min_altitude_ft"}),
    ],
)
def test_each_end_state_criterion_broken_alone_fails(breaker, expected: set[str]) -> None:
    t, x, nz = _good()
    breaker(x, nz)
    v = assess_split_s(t, x, nz)
    assert not v.success
    assert set(v.failed()) == expected


def test_unsettled_and_nonfinite_fail() -> None:
    # the run ends 1.2 s after the pull-through: level, but not yet settled for 2 s
    t, x, nz = split_s(t_end=14.2)
    assert assess_split_s(t, x, nz).failed() == ["finished"]
    t, x, nz = _good()
    x[10, 0] = np.nan
    assert assess_split_s(t, x, nz).failed() == ["finite"]
    t, x, nz = _good()
    nz[300] = np.inf
    assert assess_split_s(t, x, nz).failed() == ["finite"]


def test_the_old_finished_argument_is_refused() -> None:
    t, x, nz = _good()
    with pytest.raises(TypeError, match="no longer takes `finished`"):
        assess_split_s(t, x, nz, True)  # type: ignore[arg-type]


def test_altitude_loss_band_scales_with_the_half_loop_at_the_g_limit() -> None:
    c = SplitSCriteria()
    lo, hi = c.altitude_loss_bounds_ft(600.0)
    d = 2 * 600.0**2 / (32.17 * 9.0)
    assert (lo, hi) == pytest.approx((0.3 * d, 3.0 * d))
    assert c.altitude_loss_bounds_ft(100.0)[0] == c.min_altitude_loss_ft
    v = assess_split_s(*_good())
    assert v.criteria["altitude_loss_ft"]["min"] == pytest.approx(lo)


def test_verdict_to_dict_is_strict_json() -> None:
    v = assess_split_s(*level_turn())
    d = v.to_dict()
    back = json.loads(json.dumps(d, allow_nan=False))
    assert back["success"] is False and back["failed"] == v.failed()
    assert back["criteria"]["pulled_through"] == {"value": None, "ok": False}
    assert back["criteria"]["finished"]["ok"] is False
    assert all(type(c["ok"]) is bool for c in back["criteria"].values())


def test_flight_path_angle_of_the_kinematic_path() -> None:
    t, x, _ = _good()
    gamma = flight_path_angle(x)
    hdot = np.gradient(x[:, 11], t)
    np.testing.assert_allclose(np.sin(gamma[5:-5]), hdot[5:-5] / 600.0, atol=0.01)


def test_default_profile_is_shipped_and_round_trips(tmp_path: Path) -> None:
    p = RateProfile.default_split_s()
    assert p.time_s.size == 705 and p.rates_rps.shape == (705, 3)
    assert np.degrees(p.rates_rps[:, 0]).max() > 100  # the 180 deg roll
    back = RateProfile.from_csv(p.to_csv(tmp_path / "r.csv"))
    np.testing.assert_allclose(back.rates_rps, p.rates_rps, atol=1e-7)


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("t,p,q,r\n", "line 1 must be the header time_s,p_dps,q_dps,r_dps"),
        ("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n1,0,abc,0\n", "line 3, column q_dps: 'abc'"),
        ("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n1,0,0\n", "line 3 has 3 fields"),
        ("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n0,0,0,0\n", "line 3, column time_s: times must"),
        ("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n", "at least 2 rows after the header"),
    ],
)
def test_malformed_rate_csv_names_line_and_column(tmp_path: Path, text: str, msg: str) -> None:
    f = tmp_path / "rates.csv"
    f.write_text(text)
    with pytest.raises(RateProfileError, match=msg):
        RateProfile.from_csv(f)
