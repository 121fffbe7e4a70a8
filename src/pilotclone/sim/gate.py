"""The Limit-DAgger gate: a pilot that lets a learned pilot fly and hands over to the expert
when the learned pilot's angular-rate tracking error passes a critical limit.

Every step both pilots are asked: the learned pilot (so its window of observations stays
current) and the expert (so every visited state is labelled with the expert's command). The
error is ``||(p, q, r) - (p, q, r)_ref||`` in deg/s against one of two references:

* ``"guided"`` (default): the rates the expert's own rate loop would be flying now — the
  guided expert's tracked reference at the current state (its phase machine advances on the
  flown states) passed through the NDI's desired first-order dynamics ``w' = K (w_ref - w)``
  (bandwidths of the expert's controller), with a timing tolerance: the error is the distance
  to the nearest value this ideal response took over the last ``lag_tolerance_s`` (0.2 s). The
  ideal first-order response cannot be flown exactly — the surfaces move at their rate limits
  (the aileron needs ~0.27 s to full travel), so the expert's own roll lags it — and without
  the tolerance the gate hands the *expert itself* over at every roll's start and stop
  (measured on ``thesis56`` with the expert as the "learned" pilot: errors of 38-69 deg/s in
  every run, two hand-overs per run at a 26 deg/s limit); with 0.2 s its largest error is
  13.6 deg/s in any run. A reference step (the roll's start) therefore does not read as an
  error of the learned pilot, a lag of up to 0.2 s behind the ideal response does not, while
  a learned pilot that rolls early, much late or the wrong way does.
* ``"same-time"`` (the thesis' choice): the expert's body rates at the same time of its own
  flight from the same trim point. A learned pilot that is a little late in a fast roll reads
  as far off, so this hands over earlier and more often.
* ``"nearest"``: the nearer of the two (the same-time reference with the same timing
  tolerance). The guided reference's ideal response assumes the surfaces can deliver it; where
  they saturate, the expert itself falls behind it. On ``jsbsim:f16:surface`` the ailerons
  pin at their -21.5 deg limit in the slow rolls and the aircraft rolls at 70-90 deg/s against
  the ideal 150: flown as its own "learned" pilot over ``thesis56``, the INDI expert reads
  79-83 deg/s of guided error at 600 ft/s and more than 26 deg/s in 24 of the 56 runs (every
  run at 600-700 ft/s), so the guided gate hands over a pilot that flies exactly as the
  expert. The expert's own flight from the same point shows what the surfaces deliver; a
  learned pilot is judged by whichever reference it is nearer, so it is handed over only
  when it is far from both the ideal response and the expert's actual flight.

The learned pilot flies while the error is at most ``limit_dps x margin``; above it the expert
takes over. Control goes back when the error falls below ``hand_back x limit_dps x margin``
(hysteresis; the Limit-DAgger loop's default is 0.3) or never (``hand_back=None`` or 0: once
the expert has the aircraft it finishes the run). The switch acts on the state of the step
it is decided at: the command of that step is already the new pilot's.

**Recovery limit** (``recovery_limit_dps``, optional; the Limit-DAgger loop's default is the
verdict's own 10 deg/s): from the expert's recovery phase on (level out, turn to the
reciprocal heading, hold) the threshold is this instead of the critical limit. The critical
error is what the expert can still recover the maneuver from; at the end of the maneuver the
verdict itself allows only 10 deg/s of body rate and 15 deg of bank, so there an error of
26 deg/s is never recoverable — a learned pilot left to drift there under the critical limit
ends with a bank, a heading error or body rates the verdict fails, and the gate would never
show it the expert's correction.

**Envelope guard** (``envelope``, optional; the Limit-DAgger loop's default): the rate error
does not see a learned pilot that holds the right pitch rate a little too hard — at the fast
points the expert pulls through at its 8.5-g limit and a learned pilot 1 deg/s above it in q
over-g's the aircraft past the verdict's 9 g while its rate error stays far under the limit.
With an :class:`Envelope` the expert also takes over when the normal load factor (the
expert's model at the current state) or alpha leaves the guard's band, and hands back only
once the rate error is under the hand-back threshold *and* the state is back inside the
band's inner (hand-back) limits. Hand-overs are counted by cause (``hand_overs_rate``,
``hand_overs_envelope``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pilotclone.aircraft.base import Array, TrimPoint
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.maneuvers.split_s import PHASES
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.pilot import Pilot
from pilotclone.sim.trajectory import Trajectory

REFERENCES = ("guided", "same-time", "nearest")
#: the expert's phase index (maneuvers.split_s.PHASES) from which the recovery limit applies
RECOVERY_PHASE = PHASES.index("recovery")
LEARNER, EXPERT = 0, 1


class GateError(PilotcloneError, ValueError):
    """A gate that cannot be built as asked."""


@dataclass(frozen=True)
class Envelope:
    """The envelope guard's bands: take over outside ``n_g`` / ``alpha_deg``, hand back only
    inside them shrunk by ``back_n_g`` / ``back_alpha_deg``.

    Defaults: between the expert's own protection limits (-2.5..8.5 g, -8..30 deg, which the
    expert holds) and the Split-S verdict's (9 g, alpha -10..45 deg), so the guard hands over
    before a verdict limit is crossed but never while the learned pilot flies the expert's
    own limit."""

    n_g: tuple[float, float] = (-2.8, 8.7)
    alpha_deg: tuple[float, float] = (-9.0, 32.0)
    back_n_g: float = 0.5
    back_alpha_deg: float = 2.0

    def __post_init__(self) -> None:
        (nl, nh), (al, ah) = self.n_g, self.alpha_deg
        if not (nl < nh and al < ah and self.back_n_g >= 0 and self.back_alpha_deg >= 0):
            raise GateError(f"envelope bands must be increasing with margins >= 0, got {self}")
        if nh - nl <= 2 * self.back_n_g or ah - al <= 2 * self.back_alpha_deg:
            raise GateError(f"envelope hand-back margins leave an empty band: {self}")

    def outside(self, n: Array, alpha_deg: Array) -> Array:
        (nl, nh), (al, ah) = self.n_g, self.alpha_deg
        with np.errstate(invalid="ignore"):
            inside = (n >= nl) & (n <= nh) & (alpha_deg >= al) & (alpha_deg <= ah)
        return ~inside

    def well_inside(self, n: Array, alpha_deg: Array) -> Array:
        (nl, nh), (al, ah) = self.n_g, self.alpha_deg
        dn, da = self.back_n_g, self.back_alpha_deg
        with np.errstate(invalid="ignore"):
            return (n >= nl + dn) & (n <= nh - dn) & (alpha_deg >= al + da) & (alpha_deg <= ah - da)


class GatedPilot:
    """Pilot protocol over a learned pilot and the expert, switched by the tracking error."""

    name = "gate"

    def __init__(
        self,
        learner: Pilot,
        expert: ExpertPilot,
        limit_dps: float,
        *,
        margin: float = 1.0,
        hand_back: float | None = None,
        reference: str = "guided",
        expert_flight: Trajectory | None = None,
        envelope: Envelope | None = None,
        recovery_limit_dps: float | None = None,
        lag_tolerance_s: float = 0.2,
        sample_dt_s: float = 0.04,
    ) -> None:
        if reference not in REFERENCES:
            raise UnknownNameError("gate reference", reference, REFERENCES)
        if not (limit_dps > 0 and margin > 0):
            raise GateError(f"limit_dps and margin must be positive, got {limit_dps}, {margin}")
        if hand_back == 0.0:
            hand_back = None  # 0: never hand back
        if hand_back is not None and not 0.0 < hand_back < 1.0:
            raise GateError(f"hand_back must be in [0, 1) or None, got {hand_back}")
        if reference != "guided" and expert_flight is None:
            raise GateError(f"the {reference} reference needs the expert's flight (expert_flight)")
        self.learner, self.expert = learner, expert
        self.limit_dps, self.margin, self.hand_back = float(limit_dps), float(margin), hand_back
        self.reference = reference
        self.expert_flight = expert_flight
        self.envelope = envelope
        if recovery_limit_dps is not None and not recovery_limit_dps > 0:
            raise GateError(f"recovery_limit_dps must be positive, got {recovery_limit_dps}")
        self.recovery_limit_dps = recovery_limit_dps
        if not lag_tolerance_s >= 0:
            raise GateError(f"lag_tolerance_s must be >= 0, got {lag_tolerance_s}")
        self.dt = sample_dt_s
        self.lag_tolerance_s = float(lag_tolerance_s)
        self._n_lag = int(round(lag_tolerance_s / sample_dt_s))
        self.pilot_names = (learner.name, expert.name)
        self._k = np.asarray(expert.controller.config.bandwidth_rps, dtype=np.float64)
        self._b = 0
        self.flying = np.zeros(0, dtype=np.int8)
        self.error_dps = np.zeros(0)
        self.hand_overs = np.zeros(0, dtype=np.int32)
        self.hand_overs_envelope = np.zeros(0, dtype=np.int32)
        self._model = np.zeros((0, 3))
        self._history = np.zeros((0, 0, 3))
        self._label = np.zeros((0, 4))
        self._i = 0

    @property
    def hand_overs_rate(self) -> np.ndarray:
        """Hand-overs caused by the rate error (the rest were the envelope guard's)."""
        return self.hand_overs - self.hand_overs_envelope

    @property
    def thresholds_dps(self) -> Array:
        """The threshold of each run now (B,): the recovery limit from the expert's recovery
        phase on, else the critical limit x margin."""
        th = np.full(self._b, self.threshold_dps)
        if self.recovery_limit_dps is not None:
            th[self.expert.phase >= RECOVERY_PHASE] = self.recovery_limit_dps
        return th

    @property
    def threshold_dps(self) -> float:
        return self.limit_dps * self.margin

    def reset(self, trims: list[TrimPoint]) -> None:
        self.learner.reset(trims)
        self.expert.reset(trims)
        b = len(trims)
        if self.expert_flight is not None and self.expert_flight.batch_size != b:
            raise GateError(
                f"expert_flight has {self.expert_flight.batch_size} runs, the trim points {b}"
            )
        self._b = b
        self.flying = np.zeros(b, dtype=np.int8)
        self.error_dps = np.zeros(b)
        self.hand_overs = np.zeros(b, dtype=np.int32)
        self.hand_overs_envelope = np.zeros(b, dtype=np.int32)
        self._model = np.stack([tp.state[6:9] for tp in trims])
        # the ideal response now and over the last lag_tolerance_s (newest first)
        self._history = np.repeat(self._model[None], self._n_lag + 1, axis=0)
        self._label = np.full((b, 4), np.nan)
        self._i = 0

    def _flown(self) -> Array:
        """The expert's own rates from the same trim points over the last ``lag_tolerance_s``
        of its flight, newest last (``"nearest"`` takes the closest of them)."""
        ef = self.expert_flight
        i = min(self._i, ef.n_samples - 1)
        return np.moveaxis(ef.states[:, max(i - self._n_lag, 0) : i + 1, 6:9], 1, 0)

    def _error_dps(self, x: Array) -> Array:
        with np.errstate(invalid="ignore"):
            if self.reference == "same-time":
                ef = self.expert_flight
                ref = ef.states[:, min(self._i, ef.n_samples - 1), 6:9]
                return np.degrees(np.linalg.norm(x[:, 6:9] - ref, axis=1))
            # the nearest of the recent ideal responses (timing tolerance)
            err = np.degrees(np.linalg.norm(x[None, :, 6:9] - self._history, axis=2).min(axis=0))
            if self.reference == "nearest":
                flown = np.linalg.norm(x[None, :, 6:9] - self._flown(), axis=2).min(axis=0)
                err = np.fmin(err, np.degrees(flown))
        return err

    def act(self, t: float, x: Array, u: Array) -> Array:
        cmd_expert = self.expert.act(t, x, u)
        cmd_learner = self.learner.act(t, x, u)
        err = self._error_dps(x)
        err = np.where(np.isfinite(err), err, np.inf)
        self.error_dps = err
        learner = self.flying == LEARNER
        threshold = self.thresholds_dps
        take = learner & (err > threshold)
        back_ok = np.ones_like(take)
        if self.envelope is not None:
            # the load factor of the expert's own model at this state (its act() above)
            n = self.expert.controller.load_factor
            alpha = np.degrees(x[:, 1])
            by_envelope = learner & ~take & self.envelope.outside(n, alpha)
            self.hand_overs_envelope += by_envelope
            take = take | by_envelope
            back_ok = self.envelope.well_inside(n, alpha)
        give = np.zeros_like(take)
        if self.hand_back is not None:
            give = (self.flying == EXPERT) & (err < self.hand_back * threshold) & back_ok
        self.hand_overs += take
        self.flying = np.where(take, EXPERT, np.where(give, LEARNER, self.flying)).astype(np.int8)
        self._label = cmd_expert
        # the ideal response of the expert's rate loop to its current reference, for the next
        # step (exact discretisation of w' = K (w_ref - w) over one sample period)
        a = np.exp(-self._k * self.dt)
        self._model = a * self._model + (1.0 - a) * self.expert.reference_rates
        self._history = np.concatenate([self._model[None], self._history[:-1]], axis=0)
        self._i += 1
        return np.where((self.flying == EXPERT)[:, None], cmd_expert, cmd_learner)

    @property
    def expert_label(self) -> Array:
        return self._label

    @property
    def reference_rates(self) -> Array:
        return self.expert.reference_rates

    @property
    def maneuver_rates(self) -> Array:
        return self.expert.maneuver_rates

    @property
    def phase(self) -> np.ndarray:
        return self.expert.phase

    @property
    def finished(self) -> np.ndarray:
        return self.expert.finished
