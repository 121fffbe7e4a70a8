"""How smoothly a pilot moves the surfaces: the measure that catches a limit cycle.

Per run and per surface (elevator, aileron, rudder), over a window of samples (for the
Split-S: the pull-through, from 1 s after it begins to 1 s before it ends):

* ``residual_deg``: the largest |command - its centred 1-s moving average|; a pilot pulling
  smoothly stays well under a degree, the expert's former ~1 Hz limit cycle reached 9 deg;
* ``hf_rms_deg``: the RMS of the command's content above 0.5 Hz (periodogram of the window
  after removing its mean and linear trend; Parseval), the power a pilot should not put in.

Both are NaN for a run whose window is shorter than 2 s or not finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pilotclone.aircraft.base import Array

SURFACES = ("elevator", "aileron", "rudder")
#: the moving-average length and the guard at each end of the window, s
AVERAGE_S = 1.0
#: frequency above which command content counts as oscillation, Hz
HF_CUTOFF_HZ = 0.5
#: the Split-S phase whose commands are judged (the pull-through)
PULL_THROUGH_PHASE = 4


@dataclass(frozen=True)
class Smoothness:
    """Per-run figures, arrays (B, 3) in :data:`SURFACES` order, deg."""

    residual_deg: Array
    hf_rms_deg: Array

    def run(self, i: int) -> dict[str, float | None]:
        out: dict[str, float | None] = {}
        for j, s in enumerate(SURFACES):
            for key, a in (("residual_deg", self.residual_deg), ("hf_rms_deg", self.hf_rms_deg)):
                v = float(a[i, j])
                out[f"{s}_{key}"] = v if math.isfinite(v) else None
        return out


def phase_window(phase: np.ndarray, which: int, dt_s: float, guard_s: float = AVERAGE_S):
    """(B, T) mask: the samples of phase ``which`` of each run, less ``guard_s`` at each end
    of its first contiguous stretch."""
    phase = np.asarray(phase)
    b, n = phase.shape
    g = int(round(guard_s / dt_s))
    mask = np.zeros((b, n), dtype=bool)
    for i in range(b):  # one slice per run, not a loop over samples
        idx = np.flatnonzero(phase[i] == which)
        if idx.size == 0:
            continue
        end = idx[0] + int(np.argmin(np.diff(np.r_[idx, idx[-1] + 2]) == 1))
        lo, hi = idx[0] + g, end - g
        if hi > lo:
            mask[i, lo : hi + 1] = True
    return mask


def command_smoothness(commands: Array, window: np.ndarray, dt_s: float) -> Smoothness:
    """Smoothness of the surface commands (B, T, 4) over ``window`` (B, T) sampled at ``dt_s``."""
    c = np.asarray(commands, dtype=np.float64)[:, :, 1:4]
    b, n, _ = c.shape
    k = max(1, int(round(AVERAGE_S / dt_s)) | 1)  # odd, centred
    half = k // 2
    res = np.full((b, 3), np.nan)
    hf = np.full((b, 3), np.nan)
    for i in range(b):
        idx = np.flatnonzero(window[i])
        if idx.size * dt_s < 2.0:
            continue
        lo, hi = idx[0], idx[-1] + 1
        if lo - half < 0 or hi + half > n:
            continue
        seg = c[i, lo - half : hi + half]
        if not np.isfinite(seg).all():
            continue
        csum = np.cumsum(np.vstack([np.zeros((1, 3)), seg]), axis=0)
        ma = (csum[k:] - csum[:-k]) / k  # centred average at each window sample
        res[i] = np.max(np.abs(seg[half:-half] - ma), axis=0)
        w = c[i, lo:hi]
        t = np.arange(w.shape[0]) * dt_s
        a = np.vstack([np.ones_like(t), t]).T
        coef, *_ = np.linalg.lstsq(a, w, rcond=None)
        d = w - a @ coef
        spec = np.fft.rfft(d, axis=0)
        f = np.fft.rfftfreq(w.shape[0], dt_s)
        p = np.abs(spec) ** 2 * 2.0 / w.shape[0] ** 2
        hf[i] = np.sqrt(np.sum(p[f > HF_CUTOFF_HZ], axis=0) / 2.0)
    return Smoothness(res, hf)
