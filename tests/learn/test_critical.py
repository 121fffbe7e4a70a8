"""Critical-error search: the bisected limits hold when re-flown, and the file round-trips."""

from __future__ import annotations

import math

import numpy as np

from pilotclone.aircraft import F16
from pilotclone.control import NDIRateController
from pilotclone.learn.critical import DIRECTIONS, read_critical_error, search_critical_error
from pilotclone.maneuvers import SplitS, assess_split_s
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.rollout import rollout


def _passes(ac, trim, case, e_dps: float) -> bool:
    k = int(round(case["time_s"] / 0.04))
    kick = np.radians(e_dps) * np.asarray(DIRECTIONS[case["direction"]])

    def perturb(i, x):
        if i != k:
            return None
        x[:, 6:9] += kick
        return x

    traj = rollout(ac, ExpertPilot(NDIRateController(ac), SplitS()), [trim], perturb=perturb)
    return assess_split_s(traj.time_s, traj.states[0], traj.load_factor[0]).success


def test_limits_hold_when_reflown_and_round_trip(tmp_path) -> None:
    ac = F16()
    trims = ac.trim_batch([700.0], [15000.0])
    ce = search_critical_error(
        ac, trims, phases=("roll", "dive"), directions=("+p", "-q"), iterations=3
    )
    assert set(ce.per_phase) == {"roll", "dive"} and len(ce.cases) == 4
    assert ce.limit_dps == min(p["p10_dps"] for p in ce.per_phase.values())
    for c in ce.cases:
        lo, hi = c["bracket_dps"]
        assert 0.0 <= lo <= hi <= 240.0 and hi - lo <= 240.0 / 2**3 + 1e-9
    # re-flown independently: the found limit passes, the bracket's upper end fails
    case = max(ce.cases, key=lambda c: c["limit_dps"])
    lo, hi = case["bracket_dps"]
    assert lo > 0.0 and _passes(ac, trims[0], case, lo)
    if hi > lo:
        assert not _passes(ac, trims[0], case, hi)
    ce.write(tmp_path)
    back = read_critical_error(tmp_path, aircraft="f16", maneuver="split-s")
    assert math.isclose(back.limit_dps, ce.limit_dps) and back.per_phase == ce.per_phase
