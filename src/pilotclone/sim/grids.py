"""Envelope grids of trim points (speed ft/s x altitude ft)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pilotclone.errors import PilotcloneError, UnknownNameError

DEFAULT_GRID = "thesis56"
"""The grid flown when neither a grid name nor speeds and altitudes are given."""


class GridSpecError(PilotcloneError, ValueError):
    """Trim points asked for in a form that cannot be read: a malformed list or range of
    values, or speeds without altitudes (or the reverse). An unknown grid name is an
    :class:`~pilotclone.errors.UnknownNameError` instead."""


class TrimPoints(NamedTuple):
    """Every (speed, altitude) pair of a request, speed-major, and the grid's name
    (``"custom"`` for explicit speeds and altitudes)."""

    speeds_fps: list[float]
    altitudes_ft: list[float]
    name: str


_SPEEDS = np.arange(600.0, 900.0 + 1e-9, 50.0)  # thesis: 600..900 ft/s by 50
GRIDS: dict[str, tuple[np.ndarray, np.ndarray]] = {
    # 7 speeds x 8 altitudes evenly from 10,000 to 20,000 ft = 56 runs (the thesis' dataset)
    "thesis56": (_SPEEDS, np.linspace(10000.0, 20000.0, 8)),
    # altitude step 500 ft: 7 x 21 = 147 runs
    "thesis147": (_SPEEDS, np.arange(10000.0, 20000.0 + 1e-9, 500.0)),
    # points the thesis56 training never saw: speed and altitude midpoints of thesis56, and a
    # ring slightly outside it (575 / 925 ft/s, 9,500 / 20,500 ft): 8 x 9 = 72 runs
    "heldout72": (
        np.r_[575.0, np.arange(625.0, 875.0 + 1e-9, 50.0), 925.0],
        np.r_[9500.0, np.linspace(10000.0, 20000.0, 8)[:-1] + 10000.0 / 14.0, 20500.0],
    ),
}


RANDOM_BOX: tuple[tuple[float, float], tuple[float, float]] = (
    (float(GRIDS["heldout72"][0].min()), float(GRIDS["heldout72"][0].max())),
    (float(GRIDS["heldout72"][1].min()), float(GRIDS["heldout72"][1].max())),
)
"""Speed (ft/s) and altitude (ft) bounds of ``random:N[:SEED]`` grids: the box of
``heldout72`` (575-925 ft/s x 9,500-20,500 ft), the training envelope and a ring outside it."""

RANDOM_SPEC = "random:N[:SEED]"
"""How a random grid is named: N points (1..10,000), drawn with SEED (default 0)."""

_RANDOM_MAX = 10_000


def grid_names() -> list[str]:
    """Names of the registered grids, in registration order."""
    return list(GRIDS)


def grid_axes(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Speeds and altitudes of a named grid."""
    if name not in GRIDS:
        if name.startswith("random:"):
            raise GridSpecError(
                f"grid {name!r}: random points have no axes; give a named grid "
                f"({', '.join(grid_names())}) here"
            )
        raise UnknownNameError("grid", name, [*grid_names(), RANDOM_SPEC])
    s, a = GRIDS[name]
    return s.copy(), a.copy()


def random_points(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` trim points drawn uniformly in :data:`RANDOM_BOX` with ``seed`` (numpy's PCG64),
    rounded to 0.1 ft/s and 1 ft so that they read back exactly from a table; the same points
    on every machine. They fall between the named grids' points (a draw landing exactly on
    one is possible but unlikely; ``random:44:0`` and ``random:44:1`` hold none)."""
    rng = np.random.default_rng(seed)
    (s0, s1), (a0, a1) = RANDOM_BOX
    s = np.round(rng.uniform(s0, s1, n), 1)
    a = np.round(rng.uniform(a0, a1, n), 0)
    return s, a


def _parse_random(name: str) -> tuple[int, int]:
    parts = name.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        n = int(parts[1])
        seed = int(parts[2]) if len(parts) == 3 else 0
        if not 1 <= n <= _RANDOM_MAX or seed < 0:
            raise ValueError
    except ValueError:
        raise GridSpecError(
            f"grid {name!r}: expected {RANDOM_SPEC} with 1 <= N <= {_RANDOM_MAX:,} and "
            "SEED >= 0 (random:44:0)"
        ) from None
    return n, seed


def named_points(name: str) -> TrimPoints:
    """The trim points of a grid given by name: a registered grid (speed-major), or
    ``random:N[:SEED]`` (:func:`random_points`), reported as ``randomN-seedSEED`` (a name
    that is also a file name: evaluations write ``<grid>_policy.parquet``)."""
    if name.startswith("random:"):
        n, seed = _parse_random(name)
        s, a = random_points(n, seed)
        return TrimPoints(s.tolist(), a.tolist(), f"random{n}-seed{seed}")
    s, a = grid_points(*grid_axes(name))
    return TrimPoints(s.tolist(), a.tolist(), name)


def spec_points(spec: str) -> TrimPoints:
    """The trim points of a one-string grid: a name (:func:`named_points`) or
    ``SPEEDS@ALTITUDES`` (each as :func:`parse_values` reads it, every pair, named
    ``"custom"``) — the form configuration files and ``--grid``-like lists use."""
    if "@" in spec:
        sp, al = spec.split("@", 1)
        s, a = grid_points(parse_values(sp, "speeds"), parse_values(al, "altitudes"))
        return TrimPoints(s.tolist(), a.tolist(), "custom")
    return named_points(spec)


def parse_values(text: str, what: str) -> np.ndarray:
    """``"600,650"`` or ``"600:900:50"`` (stop inclusive) as floats; a :class:`GridSpecError`
    (a ``ValueError``) naming ``what`` and the accepted forms otherwise."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            out = start + step * np.arange(n)
        else:
            out = np.array([float(p) for p in text.split(",") if p.strip()])
        if out.size == 0 or not np.isfinite(out).all():
            raise ValueError
        return out
    except ValueError:
        raise GridSpecError(
            f"{what}: expected a comma list (600,650) or start:stop:step with step > 0 "
            f"(600:900:50), got {text!r}"
        ) from None


def grid_points(speeds: np.ndarray, altitudes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (speed, altitude) pair, speed-major, as two flat arrays."""
    s, a = np.meshgrid(speeds, altitudes, indexing="ij")
    return s.ravel(), a.ravel()


def resolve_points(
    grid: str | None = None,
    speeds: str | None = None,
    altitudes: str | None = None,
    *,
    default: str = DEFAULT_GRID,
) -> TrimPoints:
    """The trim points of a ``grid`` (a registered name or ``random:N[:SEED]``,
    :func:`named_points`), or of the text lists ``speeds`` x ``altitudes`` (each as
    :func:`parse_values` reads it); ``default`` when none of the three is given.

    Speeds and altitudes come together, and never with ``grid``. An unknown grid raises
    :class:`~pilotclone.errors.UnknownNameError` naming the valid grids; a malformed list,
    only one of speeds and altitudes, or a grid given with them a :class:`GridSpecError`
    naming the options (``--grid``, ``--speeds``, ``--altitudes``) and what they accept.
    """
    if grid is not None and (speeds is not None or altitudes is not None):
        raise GridSpecError(
            f"--grid {grid} and --speeds/--altitudes name two sets of trim points; give one"
        )
    if speeds is not None or altitudes is not None:
        if speeds is None or altitudes is None:
            raise GridSpecError("give both --speeds and --altitudes (or a --grid)")
        s_ax, a_ax = parse_values(speeds, "--speeds"), parse_values(altitudes, "--altitudes")
        s, a = grid_points(s_ax, a_ax)
        return TrimPoints(s.tolist(), a.tolist(), "custom")
    return named_points(grid or default)
