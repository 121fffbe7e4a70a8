"""Figures of flown trajectories (matplotlib, written to files; no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pilotclone.sim.trajectory import Trajectory

_PANELS = (
    ("vt", "Vt (ft/s)", 1.0),
    ("alpha", "alpha (deg)", np.degrees(1.0)),
    ("beta", "beta (deg)", np.degrees(1.0)),
    ("phi", "phi (deg)", np.degrees(1.0)),
    ("theta", "theta (deg)", np.degrees(1.0)),
    ("psi", "psi (deg)", np.degrees(1.0)),
    ("p", "P (deg/s)", np.degrees(1.0)),
    ("q", "Q (deg/s)", np.degrees(1.0)),
    ("r", "R (deg/s)", np.degrees(1.0)),
    ("h", "altitude (ft)", 1.0),
)
_CONTROLS = ("throttle", "elevator (deg)", "aileron (deg)", "rudder (deg)")


def plot_states_and_controls(traj: Trajectory, path: str | Path, *, title: str = "") -> Path:
    """One figure: ten state panels, the load factor, and the four controls (commanded dashed,
    applied solid), every run of the batch overlaid."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(5, 3, figsize=(13, 13), sharex=True)
    t = traj.time_s
    flat = axes.ravel()
    for ax, (name, label, scale) in zip(flat, _PANELS):
        ax.plot(t, (traj.state(name) * scale).T, lw=1)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    flat[10].plot(t, traj.load_factor.T, lw=1)
    flat[10].set_ylabel("normal load factor (g)")
    flat[10].grid(alpha=0.3)
    for j, label in enumerate(_CONTROLS):
        ax = flat[11 + j]
        lines = ax.plot(t, traj.controls[:, :, j].T, lw=1)
        for line, run in zip(lines, range(traj.batch_size)):
            ax.plot(t, traj.commands[run, :, j], ls="--", lw=0.8, color=line.get_color())
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title or f"{traj.meta.get('aircraft', '')} {traj.meta.get('maneuver', '')}")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
