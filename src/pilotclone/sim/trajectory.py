"""The result of a rollout: a frozen, validated :class:`Trajectory`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pilotclone.aircraft.base import N_CONTROLS, N_STATES, STATE_NAMES, Array


def _frozen(a: Array) -> Array:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Trajectory:
    """Flown states and controls of a batch of ``B`` aircraft over ``T`` samples.

    Shapes (validated on construction):

    * ``time_s`` (T,): sample times from the start, s;
    * ``states`` (B, T, 13): in :data:`~pilotclone.aircraft.base.STATE_NAMES` order and units;
    * ``commands`` (B, T, 4): what the pilot commanded at each sample (throttle 0..1, deg);
    * ``controls`` (B, T, 4): what was applied (actuator positions) at each sample;
    * ``load_factor`` (B, T): normal load factor, g (+1 in level flight);
    * ``reference_rates`` (B, T, 3): (p, q, r) reference the rate controller tracked, after its
      envelope protection, rad/s (NaN where there is none, e.g. open-loop input);
    * ``maneuver_rates`` (B, T, 3): the maneuver's own reference before protection (NaN where
      there is none; NaN throughout when not given);
    * ``pilot`` (B, T) int: index into ``pilot_names`` of who flew each step;
    * ``expert_label`` (B, T, 4): the expert's command where it was asked (NaN elsewhere).

    ``meta`` holds the aircraft name, the maneuver, the trim points (one dict per run), the seed
    and anything else a reader needs to interpret the run.
    """

    time_s: Array
    states: Array
    commands: Array
    controls: Array
    load_factor: Array
    reference_rates: Array
    pilot: np.ndarray
    expert_label: Array
    pilot_names: tuple[str, ...] = ("expert",)
    meta: dict[str, Any] = field(default_factory=dict)
    maneuver_rates: Array | None = None

    def __post_init__(self) -> None:
        t = _frozen(self.time_s)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"Trajectory.time_s must have shape (T,), got {t.shape}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("Trajectory.time_s must be strictly increasing")
        object.__setattr__(self, "time_s", t)
        n_t = t.size
        states = _frozen(self.states)
        if states.ndim != 3 or states.shape[1:] != (n_t, N_STATES):
            raise ValueError(
                f"Trajectory.states must have shape (B, {n_t}, 13), got {states.shape}"
            )
        b = states.shape[0]
        object.__setattr__(self, "states", states)
        if self.maneuver_rates is None:
            object.__setattr__(self, "maneuver_rates", np.full((b, n_t, 3), np.nan))
        expect = {
            "commands": (b, n_t, N_CONTROLS),
            "controls": (b, n_t, N_CONTROLS),
            "load_factor": (b, n_t),
            "reference_rates": (b, n_t, 3),
            "maneuver_rates": (b, n_t, 3),
            "expert_label": (b, n_t, N_CONTROLS),
        }
        for name, shape in expect.items():
            a = _frozen(getattr(self, name))
            if a.shape != shape:
                raise ValueError(f"Trajectory.{name} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        pilot = np.array(self.pilot, dtype=np.int8)
        if pilot.shape != (b, n_t):
            raise ValueError(f"Trajectory.pilot must have shape {(b, n_t)}, got {pilot.shape}")
        if pilot.size and (pilot.min() < 0 or pilot.max() >= len(self.pilot_names)):
            raise ValueError(f"Trajectory.pilot indices must index pilot_names {self.pilot_names}")
        pilot.setflags(write=False)
        object.__setattr__(self, "pilot", pilot)
        object.__setattr__(self, "pilot_names", tuple(self.pilot_names))

    @property
    def batch_size(self) -> int:
        return self.states.shape[0]

    @property
    def n_samples(self) -> int:
        return self.time_s.size

    def state(self, name: str) -> Array:
        """One state over the batch and time, (B, T), by name (e.g. ``"h"``)."""
        return self.states[:, :, STATE_NAMES.index(name)]
