"""Critical-error search (Limit-DAgger's first component): the largest body-rate error from
which the expert still completes the maneuver.

From the guided expert's own flight at each grid point, a body-rate error of magnitude ``e``
(deg/s) is added to the state at one instant — in one of several directions (±p, ±q, ±r and,
optionally, more), at the middle of each phase of the maneuver as the tracker sees it — and
the expert flies on. The run passes when the Split-S verdict holds. For every (point, phase,
direction) the largest passing ``e`` is bisected (all of them in one batched rollout per
bisection step). The limit of a phase is the 10th percentile of its cases' largest passing
errors, and the overall limit the smallest over the phases: a learned pilot whose error
stays under it leaves the expert a state it recovers from in nine cases out of ten. Not the
minimum: in the dive and the pull-out at the fast points the expert pulls at its 8.5-g limit,
and any nose-up kick there crosses the verdict's 9 g at once, so the minimum is ~0 deg/s
whatever the pilot does and says nothing about recoverability (measured on ``thesis56``:
minimum 0, 10th percentile 26-52 deg/s by phase, median 86-143 deg/s).

Stored as ``critical_error.json`` in the output folder: aircraft, maneuver, grid, the limit
per phase and overall (min, 5th and 10th percentile and median of the per-case limits) and
every case.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pilotclone.aircraft.base import Aircraft, TrimPoint
from pilotclone.atomic import write_text_atomic
from pilotclone.errors import PilotcloneError
from pilotclone.maneuvers import assess_split_s
from pilotclone.maneuvers.split_s import TRACK_PHASES, track_split_s
from pilotclone.sim.experts import check_expert, guided_expert
from pilotclone.sim.rollout import rollout

if TYPE_CHECKING:
    from pilotclone.executors import Executor

#: the tracker phases errors are injected in (the middle of each)
INJECTION_PHASES = ("level", "roll", "inverted", "dive", "pull-out")
DIRECTIONS = {
    "+p": (1.0, 0.0, 0.0),
    "-p": (-1.0, 0.0, 0.0),
    "+q": (0.0, 1.0, 0.0),
    "-q": (0.0, -1.0, 0.0),
    "+r": (0.0, 0.0, 1.0),
    "-r": (0.0, 0.0, -1.0),
}
FILE_NAME = "critical_error.json"
#: the per-case percentile that sets a phase's limit (see the module docstring)
LIMIT_PERCENTILE = 10


class CriticalErrorFileError(PilotcloneError, ValueError):
    """A critical-error file that is missing, damaged or of another aircraft / maneuver."""


@dataclass(frozen=True)
class CriticalError:
    """The result: the limit per phase and overall (deg/s), and every case."""

    aircraft: str
    maneuver: str
    limit_dps: float
    per_phase: dict[str, dict[str, float]]
    cases: list[dict[str, Any]]
    grid: dict[str, Any]
    #: the expert that recovers (its canonical name, pilotclone.sim.experts.parse_expert)
    expert: str = "ndi"

    def to_dict(self) -> dict[str, Any]:
        return {
            "aircraft": self.aircraft,
            "maneuver": self.maneuver,
            "expert": self.expert,
            "limit_dps": self.limit_dps,
            "per_phase": self.per_phase,
            "grid": self.grid,
            "cases": self.cases,
        }

    def write(self, out: str | Path) -> Path:
        return write_text_atomic(Path(out) / FILE_NAME, json.dumps(self.to_dict(), indent=1))


def read_critical_error(
    path: str | Path, *, aircraft: str, maneuver: str, expert: str | None = None
) -> CriticalError:
    """Read a critical-error file (or the folder holding one) and check it was found for
    ``aircraft`` and ``maneuver`` (and, if given, by ``expert``; a file written before the
    expert was recorded was found by the default NDI expert)."""
    p = Path(path)
    if p.is_dir():
        p = p / FILE_NAME
    try:
        d = json.loads(p.read_text())
        ce = CriticalError(
            d["aircraft"], d["maneuver"], float(d["limit_dps"]), d["per_phase"], d["cases"],
            d["grid"], str(d.get("expert", "ndi")),
        )  # fmt: skip
    except FileNotFoundError:
        raise CriticalErrorFileError(
            f"{p}: no critical-error file (run `pilotclone critical-error --out DIR`)"
        ) from None
    except (ValueError, KeyError, TypeError) as e:
        raise CriticalErrorFileError(f"{p}: not a valid critical-error file ({e})") from None
    if ce.aircraft != aircraft or ce.maneuver != maneuver:
        raise CriticalErrorFileError(
            f"{p}: found for aircraft {ce.aircraft!r} / maneuver {ce.maneuver!r}, "
            f"this run flies {aircraft!r} / {maneuver!r}"
        )
    if expert is not None and check_expert(expert) != ce.expert:
        raise CriticalErrorFileError(
            f"{p}: found with the expert {ce.expert!r}, this run's expert is "
            f"{check_expert(expert)!r}: search it again with --expert {check_expert(expert)}"
        )
    if not (math.isfinite(ce.limit_dps) and ce.limit_dps > 0):
        raise CriticalErrorFileError(f"{p}: limit_dps must be positive, got {ce.limit_dps}")
    return ce


def search_critical_error(
    aircraft: Aircraft,
    trims: list[TrimPoint],
    *,
    phases: tuple[str, ...] = INJECTION_PHASES,
    directions: tuple[str, ...] = tuple(DIRECTIONS),
    max_error_dps: float = 240.0,
    iterations: int = 6,
    grid_name: str = "custom",
    executor: Executor | None = None,
    expert: str = "ndi",
) -> CriticalError:
    """Bisect the largest recoverable body-rate error per (trim point, phase, direction).

    With ``executor`` (:mod:`pilotclone.executors`) the trim points are cut into one chunk
    per worker, each bisected on its own, and the cases merged in the order of the points:
    every case's bisection depends only on its own flights, so the result is the same.
    ``expert`` is the expert that flies and recovers (a name
    :func:`~pilotclone.sim.experts.parse_expert` reads, e.g. ``ndi:max-g=8``)."""
    from pilotclone.executors import LocalExecutor, split_chunks

    for ph in phases:
        if ph not in TRACK_PHASES:
            raise ValueError(f"unknown phase {ph!r}; valid: {', '.join(TRACK_PHASES)}")
    for d in directions:
        if d not in DIRECTIONS:
            raise ValueError(f"unknown direction {d!r}; valid: {', '.join(DIRECTIONS)}")
    expert = check_expert(expert)
    ex = executor if executor is not None else LocalExecutor(1)
    shared = (aircraft, trims, phases, directions, max_error_dps, iterations, expert)
    parts = ex.map_chunks(_bisect_chunk, split_chunks(len(trims), ex.parallelism), shared=shared)
    cases = [c for p in parts for c in p[0]]
    if not cases:
        raise PilotcloneError("the expert's flights show none of the requested phases")
    lo = np.concatenate([p[1] for p in parts])
    hi = np.concatenate([p[2] for p in parts])
    dt = parts[0][3]
    per_phase: dict[str, dict[str, float]] = {}
    for ph in phases:
        v = lo[[c[1] == ph for c in cases]]
        if v.size:
            per_phase[ph] = {
                "min_dps": float(v.min()),
                "p5_dps": float(np.percentile(v, 5)),
                f"p{LIMIT_PERCENTILE}_dps": float(np.percentile(v, LIMIT_PERCENTILE)),
                "median_dps": float(np.median(v)),
                "n_cases": int(v.size),
            }
    out_cases = [
        {
            "speed_fps": trims[c[0]].speed_fps,
            "altitude_ft": trims[c[0]].altitude_ft,
            "phase": c[1],
            "direction": c[2],
            "time_s": round(c[3] * dt, 6),
            "limit_dps": float(lo[j]),
            "bracket_dps": [float(lo[j]), float(hi[j])],
        }
        for j, c in enumerate(cases)
    ]
    limit = min(p[f"p{LIMIT_PERCENTILE}_dps"] for p in per_phase.values())
    return CriticalError(
        aircraft.name,
        "split-s",
        float(limit),
        per_phase,
        out_cases,
        {
            "name": grid_name,
            "points": [[tp.speed_fps, tp.altitude_ft] for tp in trims],
            "max_error_dps": max_error_dps,
            "iterations": iterations,
        },
        expert,
    )


def _bisect_chunk(
    aircraft: Aircraft,
    trims: list[TrimPoint],
    phases: tuple[str, ...],
    directions: tuple[str, ...],
    max_error_dps: float,
    iterations: int,
    expert: str,
    points: list[int],
) -> tuple[list[tuple[int, str, str, int]], np.ndarray, np.ndarray, float]:
    """The bisection of the trim points ``points`` (indices into ``trims``; an executor's
    chunk): the cases (point index, phase, direction, injection sample), their passing and
    failing ends (deg/s) and the sample period."""
    ref = rollout(
        aircraft,
        guided_expert(aircraft, expert),
        [trims[i] for i in points],
    )
    dt = float(ref.time_s[1] - ref.time_s[0])
    # injection sample: the middle of each phase of each run, as the tracker sees it
    cases = []
    for j, i in enumerate(points):
        tr = track_split_s(ref.time_s, ref.states[j])
        for ph in phases:
            idx = np.flatnonzero(tr.phase == TRACK_PHASES.index(ph))
            if idx.size == 0:
                continue
            k = int(idx[idx.size // 2])
            for d in directions:
                cases.append((i, ph, d, k))
    if not cases:
        return cases, np.zeros(0), np.zeros(0), dt
    run = np.array([c[0] for c in cases])
    sample = np.array([c[3] for c in cases])
    dirs = np.array([DIRECTIONS[c[2]] for c in cases])
    batch = [trims[i] for i in run]
    lo = np.zeros(len(cases))
    hi = np.full(len(cases), float(max_error_dps))

    def passes(e_dps: np.ndarray) -> np.ndarray:
        kick = np.radians(e_dps)[:, None] * dirs

        def perturb(i: int, x: np.ndarray) -> np.ndarray | None:
            hit = sample == i
            if not hit.any():
                return None
            x[hit, 6:9] += kick[hit]
            return x

        pilot = guided_expert(aircraft, expert)
        traj = rollout(aircraft, pilot, batch, perturb=perturb)
        return np.array(
            [
                assess_split_s(traj.time_s, traj.states[j], traj.load_factor[j]).success
                for j in range(traj.batch_size)
            ]
        )

    ok_max = passes(hi)
    lo[ok_max] = hi[ok_max]  # recovers even from the largest error tried
    for _ in range(iterations):
        todo = lo < hi
        if not todo.any():
            break
        mid = 0.5 * (lo + hi)
        ok = passes(np.where(todo, mid, lo))
        lo = np.where(todo & ok, mid, lo)
        hi = np.where(todo & ~ok, mid, hi)
    return cases, lo, hi, dt
