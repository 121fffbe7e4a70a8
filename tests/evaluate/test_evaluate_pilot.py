"""evaluate_pilot flies any pilot by one code path; results are typed and JSON at the edge."""

from __future__ import annotations

import json

import numpy as np

from pilotclone.aircraft import F16
from pilotclone.control import NDIRateController
from pilotclone.evaluate.closed_loop import (
    Evaluation,
    evaluate_pilot,
    expert_reference,
    trim_points,
)
from pilotclone.maneuvers import SplitS
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.gate import GatedPilot


class Hold:
    """A pilot that holds the trim controls: it never flies a Split-S."""

    name = "hold"

    def reset(self, trims) -> None:
        self.u0 = np.stack([tp.controls for tp in trims])

    def act(self, t, x, u):
        return self.u0

    reference_rates = property(lambda self: np.full((self.u0.shape[0], 3), np.nan))
    maneuver_rates = property(lambda self: np.full((self.u0.shape[0], 3), np.nan))
    phase = property(lambda self: np.full(self.u0.shape[0], -1, dtype=np.int8))
    finished = property(lambda self: np.zeros(self.u0.shape[0], dtype=bool))


def test_expert_hold_and_gate_by_one_code_path() -> None:
    ac = F16()
    trims, skipped = trim_points(ac, [650.0, 850.0, 5000.0], [12000.0, 18000.0, 15000.0])
    assert len(trims) == 2 and "5000" in json.dumps(skipped)  # out of range: named, skipped
    expert = expert_reference(ac, trims)
    pilot = ExpertPilot(NDIRateController(ac), SplitS())
    ev, _, _ = evaluate_pilot(pilot, ac, trims, expert=expert)
    assert isinstance(ev, Evaluation) and ev.n_success == 2
    d = ev.to_dict()
    assert d["median_position_rmse_ft"] == 0.0 and d["departed_runs"] == 0
    assert d["worst_elevator_residual_deg"] < 2.0
    json.dumps(d, allow_nan=False)  # strict JSON
    hold, _, _ = evaluate_pilot(Hold(), ac, trims, expert=expert)
    assert hold.n_success == 0
    assert {"inverted_before_dive", "pulled_through"} <= set(hold.failures_by_criterion())
    # it leaves the expert as the expert's roll starts (the tracker's roll begins once the
    # bank passes 15 deg, so the first sample past the 60 deg/s rate bound is still "level")
    assert all(r["departure_phase"] in ("level", "roll") for r in hold.to_dict()["runs"])
    assert all(2.9 < r["departure_time_s"] < 3.6 for r in hold.to_dict()["runs"])
    gate = GatedPilot(Hold(), ExpertPilot(NDIRateController(ac), SplitS()), 20.0)
    gated, flown, _ = evaluate_pilot(gate, ac, trims, expert=expert)
    assert gated.n_success == 2  # the expert takes over when the held pilot misses the roll
    assert flown.pilot_names == ("hold", "expert") and (flown.pilot == 1).any()
