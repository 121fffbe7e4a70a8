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


def grid_names() -> list[str]:
    """Names of the registered grids, in registration order."""
    return list(GRIDS)


def grid_axes(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Speeds and altitudes of a named grid."""
    if name not in GRIDS:
        raise UnknownNameError("grid", name, grid_names())
    s, a = GRIDS[name]
    return s.copy(), a.copy()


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
    """The trim points of a named ``grid``, or of the text lists ``speeds`` x ``altitudes``
    (each as :func:`parse_values` reads it); ``default`` when none of the three is given.

    Speeds and altitudes, when given, win over ``grid``; they must come together. An unknown
    grid raises :class:`~pilotclone.errors.UnknownNameError` naming the valid grids; a
    malformed list, or only one of speeds and altitudes, a :class:`GridSpecError` naming the
    option (``--speeds``, ``--altitudes``) and what it accepts.
    """
    if speeds is not None or altitudes is not None:
        if speeds is None or altitudes is None:
            raise GridSpecError("give both --speeds and --altitudes (or a --grid)")
        s_ax, a_ax = parse_values(speeds, "--speeds"), parse_values(altitudes, "--altitudes")
        name = "custom"
    else:
        name = grid or default
        s_ax, a_ax = grid_axes(name)
    s, a = grid_points(s_ax, a_ax)
    return TrimPoints(s.tolist(), a.tolist(), name)
