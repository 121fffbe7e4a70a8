"""Evaluation reports as dictionaries (what ``--json`` prints) and as the text summaries the
command line prints.

Pure functions of the report dictionaries: nothing here flies, trains or imports torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pilotclone.data.demos import DemoResult


def format_mse(mse: Mapping[str, float]) -> str:
    """Mean squared errors per actuator as ``"throttle 0.00012, elevator 0.00340, ..."``."""
    return ", ".join(f"{k} {v:.5f}" for k, v in mse.items())


def expert_report(result: DemoResult, *, pilot: str = "expert") -> dict[str, Any]:
    """The verdicts of an expert flight (:func:`pilotclone.evaluate.runs.fly_expert`) as a
    JSON-ready dictionary: what was flown, the success rate, the points that could not be
    trimmed and, per run, its trim point, success, failed criteria and every criterion."""
    spec = result.spec
    return {
        "pilot": pilot,
        "aircraft": spec.aircraft,
        "maneuver": spec.maneuver,
        "mode": spec.mode,
        "success_rate": result.success_rate,
        "skipped_points": result.skipped,
        "runs": [
            {
                "speed_fps": r["speed_fps"],
                "altitude_ft": r["altitude_ft"],
                "success": r["success"],
                "failed": r["failed"],
                "criteria": r["criteria"],
            }
            for r in result.runs
        ],
    }


def format_expert_summary(report: Mapping[str, Any]) -> str:
    """An :func:`expert_report` as text: a headline with the success rate, then one line per
    run (``ok`` or ``FAIL``, the trim point, and the criteria a failed run broke)."""
    runs = report["runs"]
    lines = [
        f"{report['pilot']} {report['maneuver']} ({report['mode']}): success rate "
        f"{report['success_rate']:.0%} over {len(runs)} runs"
    ]
    for r in runs:
        status = "ok  " if r["success"] else "FAIL"
        extra = "" if r["success"] else f"  failed: {', '.join(r['failed'])}"
        lines.append(f"  {status} {r['speed_fps']:6.0f} ft/s {r['altitude_ft']:7.0f} ft{extra}")
    return "\n".join(lines)


def _fmt(v: float | None, spec: str) -> str:
    """``v`` formatted with ``spec``, or ``-`` when there is no value."""
    return "-" if v is None else format(v, spec)


def format_policy_summary(report: Mapping[str, Any]) -> str:
    """A policy evaluation report (:func:`pilotclone.evaluate.runs.evaluate_policy_grids`) as
    text: the training run's open-loop test MSE if it recorded one, then a table with one row
    per grid (runs, policy and expert success rates, departures, and the medians over runs of
    the departure time and the distances to the expert; ``-`` where no run has a value)."""
    lines = []
    ol = report.get("open_loop_test_mse")
    if ol:
        lines.append("open-loop test-split MSE: " + format_mse(ol["mse"]))
    lines.append(
        f"{'grid':10s} {'runs':>4s} {'policy ok':>9s} {'expert ok':>9s} {'departed':>8s} "
        f"{'at (s)':>6s} {'pos RMSE ft':>11s} {'att RMSE deg':>12s} {'rate RMSE dps':>13s} "
        f"{'cmd RMSE':>8s}   (medians over runs)"
    )
    for name, r in report["grids"].items():
        lines.append(
            f"{name:10s} {r['n_runs']:4d} {r['success_rate']:9.0%} "
            f"{r['expert_success_rate']:9.0%} {r['departed_runs']:8d} "
            f"{_fmt(r['median_departure_time_s'], '6.1f'):>6s} "
            f"{_fmt(r['median_position_rmse_ft'], '11.0f'):>11s} "
            f"{_fmt(r['median_attitude_rmse_deg'], '12.1f'):>12s} "
            f"{_fmt(r['median_rate_rmse_dps'], '13.1f'):>13s} "
            f"{_fmt(r['median_command_rmse'], '8.3f'):>8s}"
        )
    return "\n".join(lines)
