"""How smoothly a pilot moves the surfaces: the measure that catches a limit cycle.

Per run and per surface (elevator, aileron, rudder), over a window of samples (for the
Split-S: the pull-through as the tracker sees it in the flown states, from the inversion to
pulled through, less 1 s at each end):

* ``residual_deg``: the largest |command - its centred 1-s moving average|; a pilot pulling
  smoothly stays well under a degree, the expert's former ~1 Hz limit cycle reached 9 deg;
* ``hf_rms_deg``: the RMS of the command's content above 0.5 Hz (Hann-windowed periodogram
  of the window after removing its mean and linear trend; Parseval), the power a pilot
  should not put in.

Both are NaN for a run whose window is shorter than 2 s or not finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pilotclone.aircraft.base import Array
from pilotclone.maneuvers.split_s import track_split_s
from pilotclone.sim.trajectory import Trajectory

SURFACES = ("elevator", "aileron", "rudder")
#: the moving-average length and the guard at each end of the window, s
AVERAGE_S = 1.0
#: frequency above which command content counts as oscillation, Hz
HF_CUTOFF_HZ = 0.5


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
        hann = np.hanning(w.shape[0])[:, None]  # against leakage of the slow manoeuvre
        spec = np.fft.rfft(d * hann, axis=0)
        f = np.fft.rfftfreq(w.shape[0], dt_s)
        p = np.abs(spec) ** 2 * 2.0 / (w.shape[0] ** 2 * np.mean(hann**2))
        hf[i] = np.sqrt(np.sum(p[f > HF_CUTOFF_HZ], axis=0))  # one-sided: sum = mean square
    return Smoothness(res, hf)


def split_s_pull_window(traj: Trajectory, guard_s: float = AVERAGE_S) -> np.ndarray:
    """(B, T) mask of each run's pull-through as the Split-S tracker sees it from the flown
    states (from the inversion to pulled through), less ``guard_s`` at each end. The same
    window for the expert and a learned pilot; empty for a run that never pulled through."""
    t = traj.time_s
    mask = np.zeros((traj.batch_size, traj.n_samples), dtype=bool)
    for i in range(traj.batch_size):
        tr = track_split_s(t, traj.states[i])
        lo, hi = tr.inverted_s + guard_s, tr.pulled_through_s - guard_s
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            mask[i] = (t >= lo) & (t <= hi)
    return mask


def split_s_smoothness(traj: Trajectory) -> Smoothness:
    """:func:`command_smoothness` of a Split-S batch over :func:`split_s_pull_window`."""
    dt = float(traj.time_s[1] - traj.time_s[0]) if traj.n_samples > 1 else 1.0
    return command_smoothness(traj.commands, split_s_pull_window(traj), dt)
