"""Table lookup on uniform grids, compiled for use inside model kernels.

Behaviour outside a table's range is defined, not an error: the value is extrapolated linearly
from the edge interval, as the Stevens & Lewis table routines do (their index is clamped to the
first/last interval while the fraction runs past 0 or 1). A NaN argument gives NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always", error_model="numpy")
def cell(x: float, x0: float, dx: float, n: int) -> tuple[int, float]:
    """Interval index ``k`` in ``[0, n-2]`` and fraction ``f`` (unbounded) of ``x``."""
    s = (x - x0) / dx
    if s >= n - 2:
        k = n - 2
    elif s > 0.0:
        k = int(math.floor(s))
    else:
        k = 0
    return k, s - k


@njit(cache=True, error_model="numpy")
def lerp1(table: np.ndarray, x: float, x0: float, dx: float) -> float:
    """Linear interpolation of ``table[i]`` tabulated at ``x0 + i*dx``."""
    if x != x:
        return math.nan
    k, f = cell(x, x0, dx, table.shape[0])
    return table[k] + f * (table[k + 1] - table[k])


@njit(cache=True, error_model="numpy")
def lerp2(
    table: np.ndarray, r: float, r0: float, dr: float, c: float, c0: float, dc: float
) -> float:
    """Bilinear interpolation of ``table[i, j]`` tabulated at ``(r0 + i*dr, c0 + j*dc)``."""
    if r != r or c != c:
        return math.nan
    i, fr = cell(r, r0, dr, table.shape[0])
    j, fc = cell(c, c0, dc, table.shape[1])
    v0 = table[i, j] + fc * (table[i, j + 1] - table[i, j])
    v1 = table[i + 1, j] + fc * (table[i + 1, j + 1] - table[i + 1, j])
    return v0 + fr * (v1 - v0)


@njit(cache=True, inline="always", error_model="numpy")
def lerp1_at(table: np.ndarray, k: int, f: float) -> float:
    """:func:`lerp1` with the interval ``(k, f)`` already found by :func:`cell`."""
    return table[k] + f * (table[k + 1] - table[k])


@njit(cache=True, inline="always", error_model="numpy")
def lerp2_at(table: np.ndarray, i: int, fr: float, j: int, fc: float) -> float:
    """:func:`lerp2` with both intervals already found by :func:`cell` (many tables share an
    argument, so the model finds each argument's interval once)."""
    v0 = table[i, j] + fc * (table[i, j + 1] - table[i, j])
    v1 = table[i + 1, j] + fc * (table[i + 1, j + 1] - table[i + 1, j])
    return v0 + fr * (v1 - v0)
