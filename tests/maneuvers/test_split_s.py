"""Split-S verdicts on hand-made trajectories, and rate-profile files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pilotclone.maneuvers import assess_split_s
from pilotclone.maneuvers.replay import RateProfile, RateProfileError


def _good() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0, 20, 201)
    x = np.zeros((t.size, 13))
    x[:, 0] = 700.0
    x[:, 1] = 0.03
    x[:, 4] = 0.03  # level: theta = alpha, gamma 0
    psi = np.linspace(0, math.pi, t.size)
    x[:, 5] = np.angle(np.exp(1j * psi))  # wrapped, as the simulation reports it
    x[:, 11] = np.linspace(15000, 11000, t.size)
    nz = np.full(t.size, 1.0)
    nz[80:120] = 8.0
    return t, x, nz


def test_good_split_s_passes() -> None:
    t, x, nz = _good()
    v = assess_split_s(t, x, nz, True)
    assert v.success, v.failed()
    assert v.criteria["heading_change_deg"]["value"] == pytest.approx(180.0)


@pytest.mark.parametrize(
    ("criterion", "breaker"),
    [
        ("heading_change_deg", lambda x, nz: x.__setitem__((slice(None), 5), 0.0)),
        ("final_phi_deg", lambda x, nz: x.__setitem__((-1, 3), math.radians(30))),
        ("final_theta_deg", lambda x, nz: x.__setitem__((-1, 4), math.radians(20) + 0.03)),
        ("max_load_factor_g", lambda x, nz: nz.__setitem__(100, 9.5)),
        ("alpha_max_deg", lambda x, nz: x.__setitem__((50, 1), math.radians(50))),
        ("alpha_min_deg", lambda x, nz: x.__setitem__((50, 1), math.radians(-12))),
        ("min_altitude_ft", lambda x, nz: x.__setitem__((150, 11), 500.0)),
    ],
)
def test_each_criterion_broken_alone_fails(criterion: str, breaker) -> None:
    t, x, nz = _good()
    breaker(x, nz)
    v = assess_split_s(t, x, nz, True)
    assert not v.success
    assert criterion in v.failed()
    assert set(v.failed()) <= {criterion, "final_gamma_deg"}  # theta also moves gamma


def test_unfinished_and_nonfinite_fail() -> None:
    t, x, nz = _good()
    assert assess_split_s(t, x, nz, False).failed() == ["finished"]
    x[10, 0] = np.nan
    assert assess_split_s(t, x, nz, True).failed() == ["finite"]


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
