"""Closed-loop outcomes of the expert: the Split-S from on- and off-grid trim points."""

from __future__ import annotations

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.control import NDIRateController
from pilotclone.maneuvers import SplitS, assess_split_s
from pilotclone.maneuvers.replay import RateProfile, Replay
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.rollout import rollout


def _fly(maneuver, points):
    ac = F16()
    trims = ac.trim_batch([p[0] for p in points], [p[1] for p in points])
    traj = rollout(ac, ExpertPilot(NDIRateController(ac), maneuver), trims)
    return traj, [
        assess_split_s(traj.time_s, traj.states[i], traj.load_factor[i], traj.meta["finished"][i])
        for i in range(traj.batch_size)
    ]


def test_guided_split_s_from_off_grid_points() -> None:
    pts = [(625, 11000), (875, 19000), (590, 9800), (910, 20300), (760, 14800)]
    traj, verdicts = _fly(SplitS(), pts)
    assert traj.states.shape == (5, 705, 13)
    for p, v in zip(pts, verdicts):
        assert v.success, (p, v.failed())
        assert v.criteria["max_load_factor_g"]["value"] <= 9.0


def test_replay_of_the_shipped_profile() -> None:
    _, verdicts = _fly(Replay(RateProfile.default_split_s()), [(750, 15000), (900, 10000)])
    assert verdicts[0].success, verdicts[0].failed()  # where it was recorded
    # from 900 ft/s the fixed profile cannot complete within the g limit: the verdict says why
    assert not verdicts[1].success
    assert "final_theta_deg" in verdicts[1].failed()
    assert verdicts[1].criteria["max_load_factor_g"]["value"] <= 9.0


def test_rollout_records_references_phases_and_labels() -> None:
    traj, _ = _fly(SplitS(), [(750, 15000)])
    ph = np.array(traj.meta["phase"][0])
    assert set(np.unique(ph)) >= {0, 1, 2, 3, 4, 5}
    roll = ph == 3
    assert np.allclose(np.degrees(traj.reference_rates[0, roll, 0]), 150.0)
    np.testing.assert_array_equal(traj.expert_label, traj.commands)


@pytest.mark.parametrize("bad", [-1, 0])
def test_rollout_rejects_bad_lengths(bad: int) -> None:
    ac = F16()
    with pytest.raises(ValueError, match="n_samples"):
        rollout(
            ac, ExpertPilot(NDIRateController(ac), SplitS()), [ac.trim(700, 12000)], n_samples=bad
        )
