"""Open-loop inputs (hold, doublet, a CSV of commands) flown from trim points."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pilotclone.aircraft.base import CONTROL_NAMES, Aircraft, Array, TrimPoint
from pilotclone.csvtable import read_numeric_csv
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.sim.trajectory import Trajectory

INPUT_KINDS = ("hold", "doublet", "csv")
CSV_COLUMNS = ("time_s", "throttle", "elevator_deg", "aileron_deg", "rudder_deg")


class InputFileError(PilotcloneError, ValueError):
    """A malformed command file: names the line and column."""


@dataclass(frozen=True)
class OpenLoopInput:
    """Commands as a function of time, relative to the trim controls or absolute.

    ``kind``: ``hold`` (trim controls throughout); ``doublet`` (``surface`` deflected by
    ``+amplitude`` for ``width_s`` from ``start_s``, then ``-amplitude`` for ``width_s``,
    added to trim); ``csv`` (absolute commands from ``table`` (N, 5), linearly interpolated,
    held after the last row).
    """

    kind: str = "hold"
    surface: str = "elevator"
    amplitude: float = 2.0
    start_s: float = 1.0
    width_s: float = 1.0
    table: Array | None = None

    def __post_init__(self) -> None:
        if self.kind not in INPUT_KINDS:
            raise UnknownNameError("input", self.kind, INPUT_KINDS)
        if self.surface not in CONTROL_NAMES:
            raise UnknownNameError("surface", self.surface, CONTROL_NAMES)
        if self.kind == "csv" and self.table is None:
            raise ValueError("a csv input needs a table; use OpenLoopInput.from_csv(path)")
        if self.width_s <= 0:
            raise ValueError(f"doublet width_s must be > 0, got {self.width_s}")

    @classmethod
    def from_csv(cls, path: str | Path) -> OpenLoopInput:
        """Read ``time_s,throttle,elevator_deg,aileron_deg,rudder_deg`` (header required)."""
        _, table = read_numeric_csv(path, CSV_COLUMNS, InputFileError)
        return cls(kind="csv", table=table)

    def commands(self, t: Array, trim_controls: Array) -> Array:
        """Commands (B, T, 4) at times ``t`` (T,) for trim controls (B, 4)."""
        t = np.asarray(t, dtype=np.float64)
        base = np.repeat(np.asarray(trim_controls, float)[:, None, :], t.size, axis=1)
        if self.kind == "hold":
            return base
        if self.kind == "doublet":
            j = CONTROL_NAMES.index(self.surface)
            s = np.where((t >= self.start_s) & (t < self.start_s + self.width_s), 1.0, 0.0)
            s -= np.where(
                (t >= self.start_s + self.width_s) & (t < self.start_s + 2 * self.width_s), 1.0, 0.0
            )
            base[:, :, j] += self.amplitude * s[None, :]
            return base
        tab = self.table
        assert tab is not None
        cols = [np.interp(t, tab[:, 0], tab[:, 1 + j]) for j in range(4)]
        return np.repeat(np.stack(cols, axis=1)[None], base.shape[0], axis=0)


def fly_open_loop(
    aircraft: Aircraft,
    trims: list[TrimPoint],
    inp: OpenLoopInput,
    *,
    duration_s: float,
    dt_s: float = 0.01,
    sample_every: int = 1,
) -> Trajectory:
    """Fly ``inp`` from every trim point together; sample every ``sample_every`` steps."""
    if duration_s <= 0 or dt_s <= 0:
        raise ValueError(f"duration_s and dt_s must be > 0, got {duration_s}, {dt_s}")
    n_steps = int(round(duration_s / dt_s))
    x0 = np.stack([tp.state for tp in trims])
    u0 = np.stack([tp.controls for tp in trims])
    t_all = np.arange(n_steps + 1) * dt_s
    cmds = inp.commands(t_all, u0)
    aircraft.reset(x0, u0)
    keep = np.arange(0, n_steps + 1, sample_every)
    b, n = x0.shape[0], keep.size
    states = np.empty((b, n, x0.shape[1]))
    applied = np.empty((b, n, 4))
    nz = np.empty((b, n))
    states[:, 0], applied[:, 0], nz[:, 0] = aircraft.state, aircraft.controls, aircraft.load_factor
    j = 1
    for i in range(n_steps):
        x = aircraft.step(cmds[:, i], dt_s)
        if j < n and keep[j] == i + 1:
            states[:, j], applied[:, j], nz[:, j] = x, aircraft.controls, aircraft.load_factor
            j += 1
    nan3 = np.full((b, n, 3), np.nan)
    return Trajectory(
        time_s=t_all[keep],
        states=states,
        commands=cmds[:, keep],
        controls=applied,
        load_factor=nz,
        reference_rates=nan3,
        pilot=np.zeros((b, n), dtype=np.int8),
        expert_label=np.full((b, n, 4), np.nan),
        pilot_names=("open-loop",),
        meta={
            "aircraft": aircraft.name,
            "maneuver": f"open-loop {inp.kind}",
            "trim_points": [tp.as_dict() for tp in trims],
            "dt_s": dt_s,
        },
    )
