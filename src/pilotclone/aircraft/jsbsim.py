"""JSBSim, the other flight-dynamics engine (the only module that imports ``jsbsim``).

For now it provides the peer measurement the simulation benchmark compares against: the stock
``f16`` shipped with the ``jsbsim`` package, trimmed wings-level and stepped with ``run()``.
The adapter that flies JSBSim aircraft under the aircraft protocol comes with the transfer
stage.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass


@dataclass(frozen=True)
class JSBSimTiming:
    model: str
    dt_s: float
    steps: int
    seconds: float
    trimmed: bool

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds

    @property
    def realtime_factor(self) -> float:
        return self.steps * self.dt_s / self.seconds


def time_stock_run(
    model: str = "f16",
    *,
    steps: int = 20000,
    dt_s: float = 1.0 / 120.0,
    speed_fps: float = 750.0,
    altitude_ft: float = 15000.0,
) -> JSBSimTiming:
    """Wall time of ``steps`` calls of ``FGFDMExec.run()`` for a stock JSBSim aircraft.

    Set-up (load, initial conditions, trim) is not timed. The trim follows the procedure that
    works for the stock f16 (engine running, gear up, ``simulation/do_simple_trim``).
    """
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    if not fdm.load_model(model):
        raise ValueError(f"JSBSim could not load aircraft {model!r}")
    fdm.set_dt(dt_s)
    fdm["ic/h-sl-ft"] = altitude_ft
    fdm["ic/vt-fps"] = speed_fps
    fdm["ic/gamma-deg"] = 0.0
    fdm["ic/phi-deg"] = 0.0
    fdm["ic/beta-deg"] = 0.0
    fdm["ic/psi-true-deg"] = 0.0
    fdm["ic/lat-geod-deg"] = 37.0
    fdm["ic/long-gc-deg"] = -122.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm["gear/gear-cmd-norm"] = 0.0
    trimmed = True
    try:
        fdm["simulation/do_simple_trim"] = 1
    except jsbsim.TrimFailureError:
        trimmed = False
    t0 = time.perf_counter()
    for _ in range(steps):
        fdm.run()
    seconds = time.perf_counter() - t0
    return JSBSimTiming(model, dt_s, steps, seconds, trimmed)
