"""Figures of flown trajectories (matplotlib, written to files; no display needed)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator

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
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def _runs(df: dict[str, np.ndarray], n_samples: int) -> dict[str, np.ndarray]:
    """Columns reshaped to (runs, samples)."""
    return {k: v.reshape(-1, n_samples) for k, v in df.items()}


def plot_demos(demos_parquet: str | Path, out_dir: str | Path) -> list[Path]:
    """The thesis' dataset figures from a demonstrations file: actuator commands over all trim
    points (Fig. 3.2), angular rates over all trim points (Fig. 3.3), the Split-S commands at
    15,000 ft / 750 ft/s or the nearest run (Fig. 3.4), and 3-D trajectories."""
    import pyarrow.parquet as pq

    out_dir = Path(out_dir)
    cols = [
        "run_id",
        "time_s",
        "p_rps",
        "q_rps",
        "r_rps",
        "pn_ft",
        "pe_ft",
        "h_ft",
        "cmd_throttle",
        "cmd_elevator_deg",
        "cmd_aileron_deg",
        "cmd_rudder_deg",
        "trim_speed_fps",
        "trim_altitude_ft",
        "success",
    ]
    t = pq.read_table(demos_parquet, columns=cols)
    raw = {c: t.column(c).to_numpy() for c in cols}
    n = int(np.sum(raw["run_id"] == raw["run_id"][0]))
    r = _runs(raw, n)
    time = r["time_s"][0]
    labels = ("throttle", "elevator (deg)", "aileron (deg)", "rudder (deg)")
    keys = ("cmd_throttle", "cmd_elevator_deg", "cmd_aileron_deg", "cmd_rudder_deg")
    paths = []

    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    for ax, k, lab in zip(axes, keys, labels):
        ax.plot(time, r[k].T, lw=0.7)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Actuator commands over {r['run_id'].shape[0]} trim points (thesis Fig. 3.2)")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "fig3_2_actuator_commands.png"))

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for ax, k, lab in zip(axes, ("p_rps", "q_rps", "r_rps"), ("P", "Q", "R")):
        ax.plot(time, np.degrees(r[k]).T, lw=0.7)
        ax.set_ylabel(f"{lab} (deg/s)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Angular rates over {r['run_id'].shape[0]} trim points (thesis Fig. 3.3)")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "fig3_3_angular_rates.png"))

    sp, al = r["trim_speed_fps"][:, 0], r["trim_altitude_ft"][:, 0]
    i = int(np.argmin(((sp - 750.0) / 300.0) ** 2 + ((al - 15000.0) / 10000.0) ** 2))
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    for ax, k, lab in zip(axes, keys, labels):
        ax.plot(time, r[k][i], lw=1.2)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"Split-S commands at {al[i]:.0f} ft, {sp[i]:.0f} ft/s (thesis Fig. 3.4)")
    fig.tight_layout()
    paths.append(_save(fig, out_dir / "fig3_4_split_s_commands.png"))

    fig = plt.figure(figsize=(10, 8))
    ax3 = fig.add_subplot(projection="3d")
    for j in range(sp.size):
        style = "-" if bool(r["success"][j, 0]) else ":"
        ax3.plot(r["pe_ft"][j], r["pn_ft"][j], r["h_ft"][j], style, lw=0.7)
    ax3.set_xlabel("east (ft)")
    ax3.set_ylabel("north (ft)")
    ax3.set_zlabel("altitude (ft)")
    ax3.set_title("Split-S trajectories (dotted: expert failed)")
    paths.append(_save(fig, out_dir / "trajectories_3d.png"))
    return paths


def plot_training_curves(metrics: list[dict], path: str | Path, *, title: str = "") -> Path:
    """Per-actuator train/validation MSE over epochs (thesis Fig. 3.7; Figs. 3.10, 3.12, 3.14
    for the Limit-DAgger iterations)."""
    path = Path(path)
    ep = [m["epoch"] for m in metrics]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for ax, name in zip(axes.ravel(), ("throttle", "elevator", "aileron", "rudder")):
        ax.semilogy(ep, [m["train_mse"][name] for m in metrics], label="train")
        ax.semilogy(ep, [m["val_mse"][name] for m in metrics], label="validation")
        ax.set_title(f"{name} MSE (normalised command)")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    for ax in axes[-1]:
        ax.set_xlabel("epoch")
    fig.suptitle(title or "Behaviour cloning: per-actuator MSE (thesis Fig. 3.7)")
    fig.tight_layout()
    return _save(fig, path)


def plot_policy_vs_expert(
    policy: Trajectory, expert: Trajectory, out_dir: str | Path, *, prefix: str, max_runs: int = 8
) -> list[Path]:
    """3-D trajectories policy vs expert (thesis Fig. 3.8) and states/commands over time for
    the first run."""
    out_dir = Path(out_dir)
    n = min(max_runs, policy.batch_size)
    pick = np.linspace(0, policy.batch_size - 1, n).round().astype(int)
    fig = plt.figure(figsize=(10, 8))
    ax = fig.add_subplot(projection="3d")
    for k, i in enumerate(pick):
        c = f"C{k % 10}"
        ax.plot(
            expert.states[i, :, 10],
            expert.states[i, :, 9],
            expert.states[i, :, 11],
            "-",
            color=c,
            lw=1.0,
        )
        ax.plot(
            policy.states[i, :, 10],
            policy.states[i, :, 9],
            policy.states[i, :, 11],
            "--",
            color=c,
            lw=1.0,
        )
    # the axes span the expert's flights (plus a margin): a departed learned pilot's runaway
    # numbers (1e13 ft once a run blows up) would otherwise squash every flight to a point
    ex = expert.states[pick][..., [10, 9, 11]].reshape(-1, 3)
    ex = ex[np.isfinite(ex).all(axis=1)]
    if len(ex):
        lo, hi = ex.min(axis=0), ex.max(axis=0)
        pad = 0.25 * np.maximum(hi - lo, 1000.0)
        ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
        ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
        ax.set_zlim(lo[2] - pad[2], hi[2] + pad[2])
    ax.set_xlabel("east (ft)")
    ax.set_ylabel("north (ft)")
    ax.set_zlabel("altitude (ft)")
    ax.set_title("Split-S: expert (solid) vs learned pilot (dashed) (thesis Fig. 3.8)")
    paths = [_save(fig, out_dir / f"{prefix}_trajectories_3d.png")]

    i = int(pick[0])
    t = policy.time_s
    fig, axes = plt.subplots(4, 3, figsize=(13, 11), sharex=True)
    panels = [
        ("vt", 1.0, "Vt (ft/s)"),
        ("alpha", 57.2958, "alpha (deg)"),
        ("phi", 57.2958, "phi (deg)"),
        ("theta", 57.2958, "theta (deg)"),
        ("p", 57.2958, "P (deg/s)"),
        ("q", 57.2958, "Q (deg/s)"),
        ("r", 57.2958, "R (deg/s)"),
        ("h", 1.0, "altitude (ft)"),
    ]
    flat = axes.ravel()
    for ax, (name, sc, lab) in zip(flat, panels):
        ax.plot(t, expert.state(name)[i] * sc, label="expert")
        ax.plot(t, policy.state(name)[i] * sc, "--", label="learned")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    for j, lab in enumerate(("throttle", "elevator (deg)", "aileron (deg)", "rudder (deg)")):
        ax = flat[8 + j]
        ax.plot(t, expert.commands[i, :, j], label="expert")
        ax.plot(t, policy.commands[i, :, j], "--", label="learned")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    flat[0].legend()
    tp = policy.meta["trim_points"][i]
    fig.suptitle(
        f"Expert vs learned pilot from {tp['speed_fps']:.0f} ft/s, {tp['altitude_ft']:.0f} ft"
    )
    fig.tight_layout()
    paths.append(_save(fig, out_dir / f"{prefix}_states_commands.png"))
    return paths


def plot_expert_rates_and_commands(
    traj: Trajectory, runs: list[int], path: str | Path, *, labels: list[str] | None = None
) -> Path:
    """Thesis Figs. 3.3 and 3.4 for selected runs: body rates with the reference the controller
    tracked (after envelope protection) and the maneuver's own reference, and the commanded
    surfaces with alpha and the load factor, one column per run."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(6, len(runs), figsize=(6.5 * len(runs), 15), sharex=True)
    axes = np.asarray(axes).reshape(6, len(runs))
    t = traj.time_s
    d = np.degrees(1.0)
    for c, i in enumerate(runs):
        for r, axis in enumerate("PQR"):
            ax = axes[r, c]
            ax.plot(t, traj.states[i, :, 6 + r] * d, lw=1.2, label=f"{axis} flown")
            ax.plot(t, traj.reference_rates[i, :, r] * d, "--", lw=1, label="tracked reference")
            ax.plot(t, traj.maneuver_rates[i, :, r] * d, ":", lw=1, label="maneuver reference")
            ax.set_ylabel(f"{axis} (deg/s)")
            ax.grid(alpha=0.3)
        ax = axes[3, c]
        for j, name in ((1, "elevator"), (2, "aileron"), (3, "rudder")):
            ax.plot(t, traj.commands[i, :, j], lw=1, label=name)
        ax.set_ylabel("command (deg)")
        ax.grid(alpha=0.3)
        axes[4, c].plot(t, traj.states[i, :, 1] * d, lw=1)
        axes[4, c].set_ylabel("alpha (deg)")
        axes[4, c].grid(alpha=0.3)
        axes[5, c].plot(t, traj.load_factor[i], lw=1)
        axes[5, c].set_ylabel("load factor (g)")
        axes[5, c].set_xlabel("time (s)")
        axes[5, c].grid(alpha=0.3)
        tp = traj.meta.get("trim_points", [{}] * (i + 1))[i]
        head = labels[c] if labels else ""
        axes[0, c].set_title(
            f"{head} {tp.get('speed_fps', '?'):.0f} ft/s, {tp.get('altitude_ft', '?'):.0f} ft"
        )
    axes[0, 0].legend(fontsize=8)
    axes[3, 0].legend(fontsize=8)
    return _save(fig, path)


def plot_split_s_small_multiples(
    flown: Trajectory,
    expert: Trajectory,
    success: list[bool],
    path: str | Path,
    *,
    title: str = "",
) -> Path:
    """One small panel per trim point: the vertical profile of the Split-S (distance along
    the initial heading vs altitude) flown by the pilot (green: verdict passed, red: failed;
    it ends where the run diverged) over the expert's from the same point (grey)."""
    path = Path(path)
    n = flown.batch_size
    cols = int(np.ceil(np.sqrt(n * 1.5)))
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.9 * cols, 1.6 * rows), squeeze=False)
    trims = flown.meta.get("trim_points") or [{}] * n
    for i, ax in enumerate(axes.ravel()):
        if i >= n:
            ax.axis("off")
            continue
        for traj, style in ((expert, {"color": "0.6", "lw": 2.0}), (flown, None)):
            x = traj.states[i]
            with np.errstate(invalid="ignore"):  # up to where the run left the physical range
                ok = np.cumprod(
                    np.isfinite(x).all(axis=1) & (x[:, 0] > 50.0) & (x[:, 0] < 3000.0)
                ).astype(bool)
            x = x[ok]
            if x.shape[0] == 0:
                continue
            psi0 = x[0, 5]
            fwd = np.cos(psi0) * (x[:, 9] - x[0, 9]) + np.sin(psi0) * (x[:, 10] - x[0, 10])
            if style is None:
                style = {"color": "tab:green" if success[i] else "tab:red", "lw": 1.0}
            ax.plot(fwd / 1000.0, x[:, 11] / 1000.0, **style)
        tp = trims[i]
        ax.set_title(f"{tp.get('speed_fps', 0):.0f}/{tp.get('altitude_ft', 0) / 1000:.1f}k",
                     fontsize=7)  # fmt: skip
        ax.tick_params(labelsize=5, pad=1.5)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.yaxis.set_major_locator(MaxNLocator(4))
    fig.suptitle(
        (title + " — " if title else "")
        + "distance along the initial heading (kft) vs altitude (kft); grey: expert",
        fontsize=9,
    )
    # fixed margins in inches: tight_layout measures every tick label of every panel, which
    # took longer than drawing the figure
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.3 / w, right=1 - 0.08 / w, bottom=0.22 / h, top=1 - 0.7 / h,
                        wspace=0.3, hspace=0.45)  # fmt: skip
    return _save(fig, path)


#: Markers of the grids on a success map, in the order the grids come.
_GRID_MARKERS = ("o", "^", "s", "D", "v", "P", "X", "*")


def plot_success_maps(
    panels: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
    path: str | Path,
    *,
    title: str = "",
) -> Path:
    """A success map over the envelope for each pilot: one panel per pilot (``panels``: its
    name -> grid name -> the grid's runs, each with ``speed_fps``, ``altitude_ft`` and
    ``success``, as ``evaluation.json`` and the demonstrations' manifest hold them), trim
    speed against altitude, green where the Split-S verdict passed, red where it failed, one
    marker per grid; a run the expert failed too (``expert_success`` false) is ringed in
    black."""
    path = Path(path)
    names = list(panels)
    n = max(1, len(names))
    cols = min(4, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(4.3 * cols, 3.6 * rows), squeeze=False, sharex=True, sharey=True
    )
    grids = list(dict.fromkeys(g for p in panels.values() for g in p))
    marker = {g: _GRID_MARKERS[i % len(_GRID_MARKERS)] for i, g in enumerate(grids)}
    for k, ax in enumerate(axes.ravel()):
        if k >= len(names):
            ax.axis("off")
            continue
        counts = []
        for g, runs in panels[names[k]].items():
            if not runs:
                continue
            sp = np.array([float(r["speed_fps"]) for r in runs])
            al = np.array([float(r["altitude_ft"]) for r in runs])
            ok = np.array([bool(r["success"]) for r in runs])
            bad_ref = np.array([r.get("expert_success") is False for r in runs])
            ax.scatter(
                sp,
                al,
                c=np.where(ok, "tab:green", "tab:red"),
                marker=marker[g],
                s=34,
                edgecolors=np.where(bad_ref, "black", "none"),
                linewidths=1.2,
            )
            counts.append(f"{g} {int(ok.sum())}/{ok.size}")
        ax.set_title(f"{names[k]}\n{', '.join(counts)}", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("trim speed (ft/s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("trim altitude (ft)")
    handles = [
        plt.Line2D([], [], ls="", marker="o", color="tab:green", label="verdict passed"),
        plt.Line2D([], [], ls="", marker="o", color="tab:red", label="verdict failed"),
    ] + [plt.Line2D([], [], ls="", marker=marker[g], color="0.5", label=g) for g in grids]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=8)
    fig.suptitle(title or "Split-S verdict over the envelope, per pilot")
    fig.tight_layout(rect=(0, 0.07 if rows == 1 else 0.04, 1, 1))
    return _save(fig, path)


def plot_dagger_progress(
    iterations: Sequence[int],
    success: Mapping[str, Sequence[float | None]],
    path: str | Path,
    *,
    labels: Sequence[int] | None = None,
    title: str = "",
) -> Path:
    """A DAgger loop's progress: the pure learned pilot's success rate on each grid
    (``success``: grid name -> fraction per iteration, None where not evaluated) after each
    iteration (0: the starting policy) and, when given, the expert labels aggregated so far
    (cumulative, on a second axis)."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(8, 4.2))
    x = np.asarray(iterations, dtype=float)
    for g, v in success.items():
        y = np.array([np.nan if s is None else 100.0 * s for s in v], dtype=float)
        ax.plot(x, y, "o-", label=f"success, {g}")
    ax.set_xlabel("iteration (0: starting policy)")
    ax.set_ylabel("Split-S success (%)")
    ax.set_ylim(-3, 103)
    ax.set_xticks(x)
    ax.grid(alpha=0.3)
    lines, names = ax.get_legend_handles_labels()
    if labels is not None:
        ax2 = ax.twinx()
        ax2.plot(x, np.asarray(labels, dtype=float), "s--", color="0.4", label="expert labels")
        ax2.set_ylabel("expert labels aggregated (cumulative)")
        l2, n2 = ax2.get_legend_handles_labels()
        lines, names = lines + l2, names + n2
    ax.legend(lines, names, fontsize=8, loc="upper left")
    ax.set_title(title or "DAgger: success after each iteration")
    fig.tight_layout()
    return _save(fig, path)
