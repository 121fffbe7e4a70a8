"""The thesis' transfer figures (Figs. 4.2-4.7) on the target aircraft: the transferred
pilot against the target's own expert, flown from the same trim points.

* Fig. 4.2 commands (throttle, elevator, aileron, rudder), policy vs target expert;
* Fig. 4.3 Euler angles; Fig. 4.4 body rates; Fig. 4.5 airspeed, alpha and beta;
* Figs. 4.6 / 4.7 3-D trajectories of the expert and of the policy (one figure overlaying
  both, :func:`pilotclone.evaluate.plots.plot_policy_vs_expert`, whose axes span the
  expert's flights).

The time histories are of the first point; written to ``OUT/figures/``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pilotclone.evaluate.plots import _save, plot_policy_vs_expert, plt
from pilotclone.sim.trajectory import Trajectory

#: where the figures fly by default: the envelope's centre (no demonstration there with the
#: default 4) and two held-out corners of thesis56's interior
DEFAULT_POINTS: tuple[tuple[float, float], ...] = (
    (750.0, 15_000.0),
    (625.0, 11_000.0),
    (875.0, 19_000.0),
)

_DEG = float(np.degrees(1.0))
_FIGURES = {
    "fig4_2_commands": (
        "commands",
        [(0, 1.0, "throttle"), (1, 1.0, "elevator"), (2, 1.0, "aileron"), (3, 1.0, "rudder")],
    ),
    "fig4_3_euler": ("state", [("phi", _DEG, "phi (deg)"), ("theta", _DEG, "theta (deg)"),
                               ("psi", _DEG, "psi (deg)")]),
    "fig4_4_rates": ("state", [("p", _DEG, "P (deg/s)"), ("q", _DEG, "Q (deg/s)"),
                               ("r", _DEG, "R (deg/s)")]),
    "fig4_5_air_data": ("state", [("vt", 1.0, "Vt (ft/s)"), ("alpha", _DEG, "alpha (deg)"),
                                  ("beta", _DEG, "beta (deg)")]),
}  # fmt: skip


def plot_time_histories(
    policy: Trajectory,
    expert: Trajectory,
    out_dir: str | Path,
    *,
    run: int = 0,
    units: Sequence[str] = ("0..1", "deg", "deg", "deg"),
    title: str = "",
) -> list[Path]:
    """Figs. 4.2-4.5 for run ``run``: the target expert (solid) and the policy (dashed)."""
    out_dir = Path(out_dir)
    t = policy.time_s
    paths = []
    tp = policy.meta["trim_points"][run]
    where = f"{tp['speed_fps']:.0f} ft/s, {tp['altitude_ft']:.0f} ft"
    for name, (kind, panels) in _FIGURES.items():
        fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.4 * len(panels)), sharex=True)
        for ax, (key, scale, label) in zip(np.atleast_1d(axes), panels):
            if kind == "commands":
                e, p = expert.commands[run, :, key], policy.commands[run, :, key]
                label = f"{label} ({units[key]})"
            else:
                e, p = expert.state(key)[run] * scale, policy.state(key)[run] * scale
            ax.plot(t, e, label="target expert")
            ax.plot(t, p, "--", label="transferred pilot")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        np.atleast_1d(axes)[0].legend()
        np.atleast_1d(axes)[-1].set_xlabel("time (s)")
        number = ".".join(name.split("_")[:2])[3:]  # "fig4_2_commands" -> "4.2"
        fig.suptitle(f"{title}, thesis Fig. {number}: from {where}")
        fig.tight_layout()
        paths.append(_save(fig, out_dir / f"{name}.png"))
    return paths


def plot_transfer(
    out: str | Path,
    *,
    variant: str = "a",
    points: Sequence[tuple[float, float]] = DEFAULT_POINTS,
) -> list[Path]:
    """Fly ``OUT/variant-X``'s policy and the target expert (both named in
    ``OUT/transfer.json``) from ``points`` on the target and write Figs. 4.2-4.7 to
    ``OUT/figures/``."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.evaluate.closed_loop import trim_points
    from pilotclone.learn.transfer import expert_flights
    from pilotclone.policy.checkpoint import load_checkpoint
    from pilotclone.policy.runtime import PolicyPilot
    from pilotclone.sim.rollout import rollout

    out = Path(out)
    req = json.loads((out / "transfer.json").read_text())
    ctx = req["target_context"]
    ck = load_checkpoint(out / f"variant-{variant}" / "checkpoints" / "best.pt")
    ac = get_aircraft(ctx["aircraft"], xcg=req["config"]["xcg"])
    trims, _ = trim_points(ac, [p[0] for p in points], [p[1] for p in points])
    expert = expert_flights(ac, ctx["expert"], trims)
    policy = rollout(ac, PolicyPilot.for_aircraft(ck, ac), trims, maneuver="split-s")
    title = f"{ctx['aircraft']}, variant {variant}"
    figs = out / "figures"
    paths = plot_time_histories(policy, expert, figs, units=ctx["control_units"], title=title)
    paths += plot_policy_vs_expert(policy, expert, figs, prefix="fig4_6_7", max_runs=len(trims))
    return paths


__all__ = ["DEFAULT_POINTS", "plot_time_histories", "plot_transfer"]
