"""The Limit-DAgger gate: a pilot that lets a learned pilot fly and hands over to the expert
when the learned pilot's angular-rate tracking error passes a critical limit.

Every step both pilots are asked: the learned pilot (so its window of observations stays
current) and the expert (so every visited state is labelled with the expert's command). The
error is ``||(p, q, r) - (p, q, r)_ref||`` in deg/s against one of two references:

* ``"guided"`` (default): the rates the expert's own rate loop would be flying now — the
  guided expert's tracked reference at the current state (its phase machine advances on the
  flown states) passed through the NDI's desired first-order dynamics ``w' = K (w_ref - w)``
  (bandwidths of the expert's controller). A reference step (the roll's start) then does not
  read as an error of the learned pilot, while a learned pilot that rolls early, late or the
  wrong way does.
* ``"same-time"`` (the thesis' choice): the expert's body rates at the same time of its own
  flight from the same trim point. A learned pilot that is a little late in a fast roll reads
  as far off, so this hands over earlier and more often.

The learned pilot flies while the error is at most ``limit_dps x margin``; above it the expert
takes over. Control goes back when the error falls below ``hand_back x limit_dps x margin``
(hysteresis; the Limit-DAgger loop's default is 0.3) or never (``hand_back=None`` or 0: once
the expert has the aircraft it finishes the run). The switch acts on the state of the step
it is decided at: the command of that step is already the new pilot's.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.base import Array, TrimPoint
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.pilot import Pilot
from pilotclone.sim.trajectory import Trajectory

REFERENCES = ("guided", "same-time")
LEARNER, EXPERT = 0, 1


class GateError(PilotcloneError, ValueError):
    """A gate that cannot be built as asked."""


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
        if reference == "same-time" and expert_flight is None:
            raise GateError("the same-time reference needs the expert's flight (expert_flight)")
        self.learner, self.expert = learner, expert
        self.limit_dps, self.margin, self.hand_back = float(limit_dps), float(margin), hand_back
        self.reference = reference
        self.expert_flight = expert_flight
        self.dt = sample_dt_s
        self.pilot_names = (learner.name, expert.name)
        self._k = np.asarray(expert.controller.config.bandwidth_rps, dtype=np.float64)
        self._b = 0
        self.flying = np.zeros(0, dtype=np.int8)
        self.error_dps = np.zeros(0)
        self.hand_overs = np.zeros(0, dtype=np.int32)
        self._model = np.zeros((0, 3))
        self._label = np.zeros((0, 4))
        self._i = 0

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
        self._model = np.stack([tp.state[6:9] for tp in trims])
        self._label = np.full((b, 4), np.nan)
        self._i = 0

    def _reference(self, x: Array) -> Array:
        if self.reference == "same-time":
            ef = self.expert_flight
            i = min(self._i, ef.n_samples - 1)
            return ef.states[:, i, 6:9]
        return self._model

    def act(self, t: float, x: Array, u: Array) -> Array:
        cmd_expert = self.expert.act(t, x, u)
        cmd_learner = self.learner.act(t, x, u)
        with np.errstate(invalid="ignore"):
            err = np.degrees(np.linalg.norm(x[:, 6:9] - self._reference(x), axis=1))
        err = np.where(np.isfinite(err), err, np.inf)
        self.error_dps = err
        take = (self.flying == LEARNER) & (err > self.threshold_dps)
        give = np.zeros_like(take)
        if self.hand_back is not None:
            give = (self.flying == EXPERT) & (err < self.hand_back * self.threshold_dps)
        self.hand_overs += take
        self.flying = np.where(take, EXPERT, np.where(give, LEARNER, self.flying)).astype(np.int8)
        self._label = cmd_expert
        # the ideal response of the expert's rate loop to its current reference, for the next
        # step (exact discretisation of w' = K (w_ref - w) over one sample period)
        a = np.exp(-self._k * self.dt)
        self._model = a * self._model + (1.0 - a) * self.expert.reference_rates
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
