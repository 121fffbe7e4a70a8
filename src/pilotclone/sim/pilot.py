"""The pilot protocol: a batch of observations in, a batch of commands out.

A pilot is called once per sample period with the time, the states (B, 13) and the controls
actually applied (B, 4); it returns commands (B, 4) in the aircraft's units (throttle 0..1,
surfaces deg). ``reference_rates`` and ``phase`` are what the pilot was tracking, for the
record (NaN / -1 where a pilot has none). The NDI expert, the learned policy and the
Limit-DAgger switch are all pilots.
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
    def phase(self) -> np.ndarray: ...

    @property
    def finished(self) -> np.ndarray: ...
