"""The Limit-DAgger gate: switching at the threshold, hysteresis, labels, caught departures."""

from __future__ import annotations

import numpy as np
import pytest

from pilotclone.aircraft import F16
from pilotclone.control import NDIRateController
from pilotclone.control.ndi import NDIConfig
from pilotclone.maneuvers import SplitS
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.gate import EXPERT, LEARNER, Envelope, GatedPilot, GateError
from pilotclone.sim.rollout import rollout


class StuckPilot:
    """A pilot that holds the trim controls plus a fixed surface offset (a stuck stick):
    it drifts away from the maneuver at a steady rate, so the gate must step in."""

    name = "stuck"

    def __init__(self, offset_deg: tuple[float, float, float]) -> None:
        self.offset = np.r_[0.0, offset_deg]

    def reset(self, trims) -> None:
        self.u0 = np.stack([tp.controls for tp in trims])
        self._b = len(trims)

    def act(self, t, x, u):
        return self.u0 + self.offset

    reference_rates = property(lambda self: np.full((self._b, 3), np.nan))
    maneuver_rates = property(lambda self: np.full((self._b, 3), np.nan))
    phase = property(lambda self: np.full(self._b, -1, dtype=np.int8))
    finished = property(lambda self: np.zeros(self._b, dtype=bool))


class Recorder(GatedPilot):
    def reset(self, trims) -> None:
        super().reset(trims)
        self.errors, self.who = [], []

    def act(self, t, x, u):
        cmd = super().act(t, x, u)
        self.errors.append(self.error_dps.copy())
        self.who.append(self.flying.copy())
        return cmd


def _fly(learner, threshold=20.0, **kw):
    ac = F16()
    trims = ac.trim_batch([650.0, 800.0], [12000.0, 18000.0])
    gate = Recorder(learner, ExpertPilot(NDIRateController(ac), SplitS()), threshold, **kw)
    traj = rollout(ac, gate, trims, n_samples=400)
    return traj, gate, ac, trims


def test_gate_switches_exactly_at_the_threshold() -> None:
    traj, gate, _, _ = _fly(StuckPilot((0.0, 3.0, 0.0)))
    err, who = np.array(gate.errors), np.array(gate.who)
    for b in range(2):
        first = int(np.argmax(err[:, b] > gate.threshold_dps))
        assert err[first, b] > gate.threshold_dps >= err[:first, b].max()
        assert (who[:first, b] == LEARNER).all() and (who[first:, b] == EXPERT).all()
        # the recorded who-flew is the gate's, and the step that crossed is flown by the expert
        np.testing.assert_array_equal(traj.pilot[b], who[:, b])
    assert traj.pilot_names == ("stuck", "expert")
    assert (gate.hand_overs == 1).all()  # never handed back by default


def test_hysteresis_hands_back_only_under_the_stricter_threshold() -> None:
    _traj, gate, _, _ = _fly(StuckPilot((0.0, 3.0, 0.0)), hand_back=0.3)
    err, who = np.array(gate.errors), np.array(gate.who)
    back = (who[:-1] == EXPERT) & (who[1:] == LEARNER)
    assert back.any()  # the expert corrected and gave the aircraft back
    t, b = np.nonzero(back)
    assert (err[t + 1, b] < 0.3 * gate.threshold_dps).all()
    assert (gate.hand_overs >= 2).any()  # the stuck stick pulled it off again
    # while the expert flies, an error between the two thresholds does not switch
    between = (err[1:] >= 0.3 * gate.threshold_dps) & (who[:-1] == EXPERT)
    assert (who[1:][between] == EXPERT).all()


def test_labels_are_the_experts_command_at_the_visited_state() -> None:
    traj, _gate, ac, trims = _fly(StuckPilot((0.0, 2.0, 1.0)))
    replay = ExpertPilot(NDIRateController(ac), SplitS())
    replay.reset(trims)
    for i in range(traj.n_samples):
        cmd = replay.act(float(traj.time_s[i]), traj.states[:, i], traj.controls[:, i])
        np.testing.assert_allclose(traj.expert_label[:, i], cmd, rtol=0, atol=1e-12)


def test_a_departing_learned_pilot_is_caught() -> None:
    """Full nose-down elevator and full aileron: alone it tumbles the aircraft; gated, the
    expert takes over within a few samples and every recorded state stays finite."""
    traj, _gate, _, _ = _fly(StuckPilot((-25.0, 21.5, 0.0)))
    assert np.isfinite(traj.states).all() and np.isfinite(traj.expert_label).all()
    first = np.argmax(traj.pilot == EXPERT, axis=1)
    assert (first < 15).all()


def test_bad_gates_are_refused() -> None:
    ac = F16()
    ex = ExpertPilot(NDIRateController(ac), SplitS())
    with pytest.raises(GateError, match="positive"):
        GatedPilot(StuckPilot((0, 0, 0)), ex, 0.0)
    with pytest.raises(GateError, match="hand_back"):
        GatedPilot(StuckPilot((0, 0, 0)), ex, 10.0, hand_back=1.5)
    with pytest.raises(GateError, match="same-time"):
        GatedPilot(StuckPilot((0, 0, 0)), ex, 10.0, reference="same-time")
    with pytest.raises(GateError, match="the nearest reference needs the expert's flight"):
        GatedPilot(StuckPilot((0, 0, 0)), ex, 10.0, reference="nearest")
    with pytest.raises(KeyError, match="guided"):
        GatedPilot(StuckPilot((0, 0, 0)), ex, 10.0, reference="closest")


class EnvelopeRecorder(Recorder):
    def reset(self, trims) -> None:
        super().reset(trims)
        self.n = []

    def act(self, t, x, u):
        cmd = super().act(t, x, u)
        self.n.append(self.expert.controller.load_factor.copy())
        return cmd


def _over_puller(ac):
    """The expert with its load-factor limit raised to 10.5 g: it flies the Split-S as the
    expert does but over-g's the fast points by a pitch rate only ~3 deg/s above the
    expert's, far under any rate threshold."""
    return ExpertPilot(NDIRateController(ac, NDIConfig(n_max_g=10.5)), SplitS())


@pytest.mark.parametrize(
    "envelope", [Envelope(), Envelope(n_g=(-2.8, 8.9), back_n_g=0.3)], ids=["8.7-0.5", "8.9-0.3"]
)
def test_envelope_guard_hands_over_on_the_load_factor_the_rate_error_misses(
    envelope: Envelope,
) -> None:
    top, back_at = envelope.n_g[1], envelope.n_g[1] - envelope.back_n_g
    ac = F16()
    trims = ac.trim_batch([900.0, 880.0], [10000.0, 11000.0])
    alone = rollout(ac, _over_puller(ac), trims)
    assert (np.nanmax(alone.load_factor, axis=1) > 9.5).all()  # over the verdict's 9 g

    def gated(envelope):
        gate = EnvelopeRecorder(
            _over_puller(ac),
            ExpertPilot(NDIRateController(ac), SplitS()),
            26.0,
            hand_back=0.3,
            envelope=envelope,
        )
        return rollout(ac, gate, trims), gate

    plain, g0 = gated(None)
    assert (g0.hand_overs == 0).all()  # the rate error never sees it
    assert (np.nanmax(plain.load_factor, axis=1) > 9.5).all()
    traj, gate = gated(envelope)
    n, who = np.array(gate.n), np.array(gate.who)
    for b in range(2):
        first = int(np.argmax(n[:, b] > top))
        assert n[:first, b].max() <= top and (who[:first, b] == LEARNER).all()
        assert who[first, b] == EXPERT  # the step that left the band is the expert's
    assert (gate.hand_overs_envelope >= 1).all() and (gate.hand_overs_rate == 0).all()
    # the expert stops the pull: the over-puller's momentum still carries it a little over
    peak, peak_alone = np.nanmax(traj.load_factor, axis=1), np.nanmax(plain.load_factor, axis=1)
    assert (peak < top + 0.5).all() and (peak < peak_alone - 1.0).all()
    # it hands back only inside the inner band
    back = (who[:-1] == EXPERT) & (who[1:] == LEARNER)
    t, b = np.nonzero(back)
    assert (n[t + 1, b] <= back_at + 1e-12).all()


def test_bad_envelopes_are_refused() -> None:
    with pytest.raises(GateError, match="increasing"):
        Envelope(n_g=(9.0, 8.0))
    with pytest.raises(GateError, match="empty band"):
        Envelope(n_g=(0.0, 1.0), back_n_g=0.6)


def test_the_expert_flying_as_the_learned_pilot_is_never_handed_over() -> None:
    """The guided reference's timing tolerance: the expert's own roll lags the ideal
    first-order response (surface rate limits); without the tolerance the gate would take the
    aircraft from the expert itself at every roll's start (errors 38-69 deg/s)."""
    from pilotclone.sim.grids import grid_axes, grid_points

    ac = F16()
    s, a = grid_points(*grid_axes("thesis56"))
    trims = ac.trim_batch(s[::3].tolist(), a[::3].tolist())

    def gate(tol):
        g = Recorder(
            ExpertPilot(NDIRateController(ac), SplitS()),
            ExpertPilot(NDIRateController(ac), SplitS()),
            26.0,
            hand_back=0.3,
            lag_tolerance_s=tol,
        )
        rollout(ac, g, trims)
        return g

    strict, tolerant = gate(0.0), gate(0.2)
    assert (strict.hand_overs >= 1).all()
    assert (tolerant.hand_overs == 0).all()
    assert np.array(tolerant.errors).max() < 0.6 * 26.0


class LateDrifter(ExpertPilot):
    """The expert, but from its recovery phase on a constant aileron offset: a slow roll-off
    at the end of the maneuver, where the verdict wants the aircraft level and settled."""

    name = "drifter"

    def act(self, t, x, u):
        cmd = super().act(t, x, u).copy()
        cmd[self.phase >= 5, 2] += 1.5
        return cmd


def test_recovery_limit_applies_from_the_recovery_phase_on() -> None:
    ac = F16()
    trims = ac.trim_batch([700.0, 800.0], [12000.0, 16000.0])

    class PhaseRecorder(Recorder):
        def reset(self, trims) -> None:
            super().reset(trims)
            self.phases, self.thresholds = [], []

        def act(self, t, x, u):
            self.phases.append(self.expert.phase.copy())  # the phase the decision is made in
            cmd = super().act(t, x, u)
            self.thresholds.append(self.thresholds_dps.copy())
            return cmd

    def fly(limit):
        g = PhaseRecorder(
            LateDrifter(NDIRateController(ac), SplitS()),
            ExpertPilot(NDIRateController(ac), SplitS()),
            26.0,
            hand_back=0.3,
            recovery_limit_dps=limit,
        )
        rollout(ac, g, trims)
        return g

    loose, strict = fly(None), fly(10.0)
    assert (loose.hand_overs == 0).all()  # the drift never reaches 26 deg/s
    err, who = np.array(strict.errors), np.array(strict.who)
    th = np.array(strict.thresholds)
    assert set(np.unique(th)) == {10.0, 26.0}
    take = (who[1:] == EXPERT) & (who[:-1] == LEARNER)
    t, b = np.nonzero(take)
    assert t.size >= 2 and (th[t + 1, b] == 10.0).all()
    assert ((err[t + 1, b] > 10.0) & (err[t + 1, b] <= 26.0)).all()
    with pytest.raises(GateError, match="recovery_limit_dps"):
        GatedPilot(StuckPilot((0, 0, 0)), strict.expert, 26.0, recovery_limit_dps=0.0)


@pytest.mark.jsbsim
def test_the_nearest_reference_does_not_hand_over_an_expert_whose_ailerons_saturate(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """JSBSim's F-16 at 600 ft/s rolls at 70-90 deg/s with its ailerons pinned, where the guided
    ideal response asks 150: the guided gate hands the expert itself over, the nearest one
    (the nearer of that and the expert's own flight) does not, and still catches a stuck
    stick."""
    pytest.importorskip("jsbsim")
    from pilotclone.aircraft import get_aircraft
    from pilotclone.control.identify import identify_schedule
    from pilotclone.control.indi import INDIRateController

    jsb = get_aircraft("jsbsim:f16:surface", cache_dir=tmp_path_factory.mktemp("jsbsim-cache"))
    sched = identify_schedule(jsb, (500.0, 700.0), (15000.0, 20000.0))
    trims = jsb.trim_batch([600.0], [20000.0])

    def expert() -> ExpertPilot:
        return ExpertPilot(INDIRateController(jsb, sched), SplitS())

    n = 200  # 8 s: level, the roll and the start of the pull
    own = rollout(jsb, expert(), trims, maneuver="split-s", n_samples=n)
    errors = {}
    for ref in ("guided", "nearest"):
        gate = Recorder(expert(), expert(), 26.0, reference=ref, expert_flight=own)
        rollout(jsb, gate, trims, maneuver="split-s", n_samples=n)
        errors[ref] = np.array(gate.errors)[:, 0]
        assert gate.hand_overs[0] == (1 if ref == "guided" else 0), ref
    assert errors["guided"].max() > 60.0  # measured: 83 deg/s, the ailerons at -21.5 deg
    assert errors["nearest"].max() < 1.0  # the expert is its own flight
    assert np.all(errors["nearest"] <= errors["guided"] + 1e-9)
    stuck = Recorder(StuckPilot((0.0, 5.0, 0.0)), expert(), 26.0, reference="nearest",
                     expert_flight=own)  # fmt: skip
    traj = rollout(jsb, stuck, trims, maneuver="split-s", n_samples=n)
    assert stuck.hand_overs[0] >= 1 and (traj.pilot[0] == EXPERT).any()
