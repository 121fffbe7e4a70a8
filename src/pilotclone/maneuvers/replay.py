"""Replay of a recorded (t, P, Q, R) rate profile from any trim point (the thesis' method)."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from pilotclone.aircraft.base import Array
from pilotclone.csvtable import read_numeric_csv
from pilotclone.errors import PilotcloneError

PROFILE_COLUMNS = ("time_s", "p_dps", "q_dps", "r_dps")


class RateProfileError(PilotcloneError, ValueError):
    """A malformed rate-profile CSV: names the line and column."""


@dataclass(frozen=True)
class RateProfile:
    """Body-rate reference over time: ``time_s`` (N,), ``rates_rps`` (N, 3); optional ``phase``."""

    time_s: Array
    rates_rps: Array
    phase: np.ndarray | None = None
    source: str = ""

    @classmethod
    def from_csv(cls, path: str | Path) -> RateProfile:
        """Read ``time_s,p_dps,q_dps,r_dps`` (header required; an optional ``phase`` column)."""
        header, a = read_numeric_csv(
            path, PROFILE_COLUMNS, RateProfileError, optional=("phase",), min_rows=2
        )
        phase = a[:, 4].astype(np.int8) if len(header) == 5 else None
        return cls(a[:, 0], np.radians(a[:, 1:4]), phase, str(path))

    @classmethod
    def default_split_s(cls) -> RateProfile:
        """The shipped Split-S profile, recorded from the guided expert at 15,000 ft, 750 ft/s."""
        ref = resources.files("pilotclone.maneuvers").joinpath("data/split_s_rates.csv")
        with resources.as_file(ref) as p:
            return cls.from_csv(p)

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        d = np.degrees(self.rates_rps)
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([*PROFILE_COLUMNS, *(["phase"] if self.phase is not None else [])])
            for i, t in enumerate(self.time_s):
                row = [f"{t:.4f}", *(f"{v:.6f}" for v in d[i])]
                if self.phase is not None:
                    row.append(str(int(self.phase[i])))
                w.writerow(row)
        return path


@dataclass
class Replay:
    """Maneuver that tracks a :class:`RateProfile` by time; finished at its end."""

    profile: RateProfile
    name: str = "split-s"
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    _t: float = 0.0

    def reset(self, x0: Array) -> None:
        self.phase = np.zeros(x0.shape[0], dtype=np.int8)
        self._t = 0.0

    @property
    def finished(self) -> np.ndarray:
        return np.full(self.phase.shape, self._t >= self.profile.time_s[-1] - 1e-9)

    def advance(self, t: float, x: Array) -> Array:
        self._t = t
        p = self.profile
        rates = np.array([np.interp(t, p.time_s, p.rates_rps[:, j]) for j in range(3)])
        if p.phase is not None:
            k = int(np.clip(np.searchsorted(p.time_s, t, side="right") - 1, 0, p.time_s.size - 1))
            self.phase[:] = p.phase[k]
        return np.tile(rates, (x.shape[0], 1))
