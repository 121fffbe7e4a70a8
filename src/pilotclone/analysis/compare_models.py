"""How different the aircraft are: trim and the expert's Split-S of several aircraft at the
same trim points (issue 9, item 6).

Per aircraft and point: the trim angle of attack (deg), throttle (0..1) and elevator (in the
aircraft's units: deg for the native F-16 and JSBSim's surface mode, -1..1 in stick mode), and
the guided expert's Split-S from that trim (each aircraft's own expert: NDI where it has
equations of motion, INDI where not, :func:`pilotclone.learn.transfer.target_expert`): its
verdict, the altitude loss from the start to the lowest point (ft) and the maneuver's
duration, from the roll's start to pulled through (``track_split_s``; s). Points that do not
trim are listed with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np


def compare_models(
    aircraft: Sequence[str],
    speeds_fps: Sequence[float],
    altitudes_ft: Sequence[float],
    *,
    expert: str | None = None,
) -> dict[str, Any]:
    """The table (JSON-ready): ``{"points": [[speed, alt], ...], "aircraft": {name: {"expert",
    "control_units", "rows": [...], "skipped": [...]}}}``, one row per trimmed point."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.evaluate.closed_loop import trim_points
    from pilotclone.learn.transfer import expert_flights, target_expert
    from pilotclone.maneuvers import assess_split_s
    from pilotclone.maneuvers.split_s import track_split_s

    table: dict[str, Any] = {
        "points": [[float(s), float(a)] for s, a in zip(speeds_fps, altitudes_ft)],
        "aircraft": {},
    }
    for name in aircraft:
        ac = get_aircraft(name)
        who = target_expert(ac, expert)
        trims, skipped = trim_points(ac, list(speeds_fps), list(altitudes_ft))
        rows = []
        if trims:
            flown = expert_flights(ac, who, trims)
            for i, tp in enumerate(trims):
                x = flown.states[i]
                v = assess_split_s(flown.time_s, x, flown.load_factor[i])
                tr = track_split_s(flown.time_s, x)
                with np.errstate(invalid="ignore"):
                    loss = float(x[0, 11] - np.nanmin(x[:, 11]))
                dur = tr.pulled_through_s - tr.roll_start_s
                rows.append(
                    {
                        "speed_fps": tp.speed_fps,
                        "altitude_ft": tp.altitude_ft,
                        "trim_alpha_deg": float(np.degrees(tp.state[1])),
                        "trim_throttle": float(tp.controls[0]),
                        "trim_elevator": float(tp.controls[1]),
                        "split_s_success": bool(v.success),
                        "altitude_loss_ft": loss,
                        "duration_s": float(dur) if np.isfinite(dur) else None,
                    }
                )
        table["aircraft"][name] = {
            "expert": who,
            "control_units": list(ac.control_units),
            "rows": rows,
            "skipped": skipped,
        }
    return table


def format_table(table: dict[str, Any]) -> str:
    """The table as markdown: one line per point, the aircraft side by side."""
    names = list(table["aircraft"])
    cols = ("alpha deg", "throttle", "elevator", "alt. loss ft", "duration s")
    head = ["speed ft/s", "altitude ft"] + [f"{n} {c}" for n in names for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by = {
        n: {(r["speed_fps"], r["altitude_ft"]): r for r in table["aircraft"][n]["rows"]}
        for n in names
    }
    for s, a in table["points"]:
        cells = [f"{s:g}", f"{a:g}"]
        for n in names:
            r = by[n].get((s, a))
            if r is None:
                cells += ["no trim"] + [""] * (len(cols) - 1)
                continue
            dur = "-" if r["duration_s"] is None else f"{r['duration_s']:.1f}"
            ok = "" if r["split_s_success"] else " (failed)"
            cells += [
                f"{r['trim_alpha_deg']:.2f}",
                f"{r['trim_throttle']:.3f}",
                f"{r['trim_elevator']:.2f}",
                f"{r['altitude_loss_ft']:,.0f}{ok}",
                dur,
            ]
        lines.append("| " + " | ".join(cells) + " |")
    experts = ", ".join(
        f"{n}: {table['aircraft'][n]['expert']} ({table['aircraft'][n]['control_units'][1]})"
        for n in names
    )
    return "\n".join(lines) + f"\n\nexpert (elevator unit): {experts}\n"


__all__ = ["compare_models", "format_table"]
