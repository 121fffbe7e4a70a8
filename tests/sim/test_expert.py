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
        assess_split_s(traj.time_s, traj.states[i], traj.load_factor[i])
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


class _Recording(ExpertPilot):
    """The expert, keeping a copy of its controller's internal reference at every step."""

    def __init__(self, *a, **k) -> None:
        super().__init__(*a, **k)
        self.seen: list[np.ndarray] = []

    def act(self, t, x, u):
        cmd = super().act(t, x, u)
        self.seen.append(self.controller.tracked_reference.copy())
        return cmd


def test_recorded_reference_is_what_the_controller_tracked() -> None:
    """``reference_rates`` (and the ``*_ref_rps`` columns) hold the controller's reference after
    protection; the maneuver's own reference is kept beside it (``*_maneuver_rps``). At the
    slowest, highest point the alpha limit binds in the pull-through, so the two differ."""
    from pilotclone.data.files import trajectory_table

    ac = F16()
    trims = ac.trim_batch([600.0, 750.0], [20000.0, 15000.0])
    pilot = _Recording(NDIRateController(ac), SplitS())
    traj = rollout(ac, pilot, trims)
    seen = np.stack(pilot.seen, axis=1)
    np.testing.assert_array_equal(traj.reference_rates, seen)
    table = trajectory_table(traj)
    for j, axis in enumerate("pqr"):
        np.testing.assert_array_equal(
            table[f"{axis}_ref_rps"].to_numpy(), traj.reference_rates[:, :, j].ravel()
        )
        np.testing.assert_array_equal(
            table[f"{axis}_maneuver_rps"].to_numpy(), traj.maneuver_rates[:, :, j].ravel()
        )
    pull = np.asarray(traj.meta["phase"][0]) == 4
    cut = traj.maneuver_rates[0, pull, 1] - traj.reference_rates[0, pull, 1]
    assert np.degrees(cut.max()) > 5.0  # the limiter took more than 5 deg/s off the pull
    assert np.all(cut >= -1e-12)  # and never added to it
