"""The pilot protocol: a batch of observations in, a batch of commands out.

A pilot is called once per sample period with the time, the states (B, 13) and the controls
actually applied (B, 4); it returns commands (B, 4) in the aircraft's units (throttle 0..1,
surfaces deg). After each ``act`` it says, for the record:

* ``reference_rates`` (B, 3): the (p, q, r) reference its rate controller actually tracked
  (after envelope protection), rad/s; NaN where it has none (a learned pilot);
* ``maneuver_rates`` (B, 3): the maneuver's own reference before protection (NaN where none);
* ``phase`` (B,): the maneuver phase it believes it is in (-1 where it has none);
* ``finished`` (B,): whether its own phase machine has finished the maneuver.

Optional members (a pilot without them is one pilot that is not an expert):

* ``pilot_names`` (tuple of str) and ``flying`` (B,) int: who flew this step, as an index into
  ``pilot_names`` (the Limit-DAgger gate switches between a learned pilot and the expert);
* ``expert_label`` (B, 4): the expert's command at the state of this step, NaN where the
  expert was not asked. An expert labels every step with its own command.

The NDI expert, the learned policy and the Limit-DAgger switch are all pilots.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from pilotclone.aircraft.base import Array, TrimPoint


@runtime_checkable
class Pilot(Protocol):
    name: str

    def reset(self, trims: list[TrimPoint]) -> None: ...

    def act(self, t: float, x: Array, u: Array) -> Array: ...

    @property
    def reference_rates(self) -> Array: ...

    @property
    def maneuver_rates(self) -> Array: ...

    @property
    def phase(self) -> np.ndarray: ...

    @property
    def finished(self) -> np.ndarray: ...


def pilot_names(pilot: Pilot) -> tuple[str, ...]:
    """Names of whoever may fly for ``pilot`` (its own name when it is a single pilot)."""
    return tuple(getattr(pilot, "pilot_names", (pilot.name,)))


def flying(pilot: Pilot, batch: int) -> np.ndarray:
    """(B,) index into :func:`pilot_names` of who flew the last step."""
    f = getattr(pilot, "flying", None)
    return np.zeros(batch, dtype=np.int8) if f is None else np.asarray(f, dtype=np.int8)


def expert_label(pilot: Pilot, batch: int) -> Array:
    """(B, 4) the expert's command at the last step's state; NaN where none was asked."""
    lab = getattr(pilot, "expert_label", None)
    return np.full((batch, 4), np.nan) if lab is None else np.asarray(lab, dtype=np.float64)
