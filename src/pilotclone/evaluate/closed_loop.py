"""Closed-loop evaluation of a learned pilot against the expert from the same trim points."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.aircraft import get_aircraft
from pilotclone.control import NDIRateController
from pilotclone.maneuvers import SplitS, assess_split_s
from pilotclone.policy.checkpoint import PolicyCheckpoint
from pilotclone.policy.runtime import PolicyPilot
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.rollout import rollout
from pilotclone.sim.trajectory import Trajectory

#: A learned pilot has departed from the expert once its attitude differs by more than this...
DEPARTURE_ATTITUDE_DEG = 30.0
#: ...or its body rates by more than this, or its state stops being finite.
DEPARTURE_RATE_DPS = 60.0
#: Past these the model's numbers mean nothing (far outside its data); distances are taken
#: over the samples before a run first leaves them, and the run counts as diverged.
PHYSICAL_SPEED_FPS = (50.0, 3000.0)
PHYSICAL_ALPHA_RAD = math.radians(90.0)


def physical_samples(states: np.ndarray) -> np.ndarray:
    """(T,) mask: True up to (not including) the first sample that is non-finite or outside
    :data:`PHYSICAL_SPEED_FPS` / :data:`PHYSICAL_ALPHA_RAD`."""
    with np.errstate(invalid="ignore"):
        good = (
            np.isfinite(states).all(axis=1)
            & (states[:, 0] > PHYSICAL_SPEED_FPS[0])
            & (states[:, 0] < PHYSICAL_SPEED_FPS[1])
            & (np.abs(states[:, 1]) < PHYSICAL_ALPHA_RAD)
        )
    return np.cumprod(good).astype(bool)


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return np.degrees(np.angle(np.exp(1j * a)))


def attitude_error_deg(e1: np.ndarray, e2: np.ndarray) -> np.ndarray:
    """Rotation angle (deg) between two attitudes given as 3-2-1 Euler angles (..., 3): free of
    the Euler flips at theta = +-90 deg that make per-angle differences jump by 180 deg."""

    def quat(e: np.ndarray) -> np.ndarray:
        cf, sf = np.cos(e[..., 0] / 2), np.sin(e[..., 0] / 2)
        ct, st = np.cos(e[..., 1] / 2), np.sin(e[..., 1] / 2)
        cp, sp = np.cos(e[..., 2] / 2), np.sin(e[..., 2] / 2)
        return np.stack(
            [
                cf * ct * cp + sf * st * sp,
                sf * ct * cp - cf * st * sp,
                cf * st * cp + sf * ct * sp,
                cf * ct * sp - sf * st * cp,
            ],
            axis=-1,
        )

    dot = np.abs(np.sum(quat(e1) * quat(e2), axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def compare_runs(policy: Trajectory, expert: Trajectory, limits) -> list[dict[str, Any]]:
    """Distance of each policy run to the expert run from the same trim point."""
    out = []
    t = policy.time_s
    for i in range(policy.batch_size):
        xp, xe = policy.states[i], expert.states[i]
        ok = physical_samples(xp) & np.isfinite(xe).all(axis=1)
        n_ok = int(ok.sum())
        dpos = np.linalg.norm((xp[:, [9, 10, 11]] - xe[:, [9, 10, 11]])[ok], axis=1)
        datt = _wrap_deg(xp[:, 3:6] - xe[:, 3:6])[ok]
        with np.errstate(invalid="ignore"):
            att = attitude_error_deg(xp[:, 3:6], xe[:, 3:6])
        drate = np.degrees(xp[:, 6:9] - xe[:, 6:9])[ok]
        cp = limits.normalise(policy.commands[i])[ok]
        ce = limits.normalise(expert.commands[i])[ok]
        with np.errstate(invalid="ignore"):
            depart = (
                ~ok
                | (att > DEPARTURE_ATTITUDE_DEG)
                | (np.abs(np.degrees(xp[:, 6:9] - xe[:, 6:9])) > DEPARTURE_RATE_DPS).any(axis=1)
            )
        first = int(np.argmax(depart)) if depart.any() else None
        loss_p = float(xp[0, 11] - np.min(xp[ok, 11]))
        loss_e = float(xe[0, 11] - np.nanmin(xe[:, 11]))
        out.append(
            {
                "position_rmse_ft": float(np.sqrt(np.mean(dpos**2))) if n_ok else math.nan,
                "euler_rmse_deg": float(np.sqrt(np.mean(datt**2))) if n_ok else math.nan,
                "attitude_rmse_deg": float(np.sqrt(np.mean(att[ok] ** 2))) if n_ok else math.nan,
                "rate_rmse_dps": float(np.sqrt(np.mean(drate**2))) if n_ok else math.nan,
                "command_rmse": float(np.sqrt(np.mean((cp - ce) ** 2))) if n_ok else math.nan,
                "command_rmse_per_actuator": np.sqrt(np.mean((cp - ce) ** 2, axis=0)).tolist(),
                "altitude_loss_ft": loss_p,
                "expert_altitude_loss_ft": loss_e,
                "altitude_loss_difference_ft": loss_p - loss_e,
                "departure_time_s": None if first is None else float(t[first]),
                "diverged": bool(not ok.all()),
            }
        )
    return out


def evaluate_policy(
    ckpt: PolicyCheckpoint,
    speeds_fps: list[float],
    altitudes_ft: list[float],
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
) -> tuple[dict[str, Any], Trajectory, Trajectory]:
    """Fly the policy and the guided expert from the same trim points; the report and both
    trajectories."""
    ac = get_aircraft(aircraft, xcg=xcg)
    errors: list[tuple[int, str]] = []
    pts = ac.trim_batch(speeds_fps, altitudes_ft, strict=False, errors=errors)
    skipped = [
        {"speed_fps": speeds_fps[i], "altitude_ft": altitudes_ft[i], "error": msg}
        for i, msg in errors
    ]
    trims = [p for p in pts if p is not None]
    expert = rollout(ac, ExpertPilot(NDIRateController(ac), SplitS()), trims, maneuver="split-s")
    pilot = PolicyPilot.for_aircraft(ckpt, ac)
    flown = rollout(ac, pilot, trims, maneuver="split-s")
    dist = compare_runs(flown, expert, ac.control_limits)
    runs = []
    for i, tp in enumerate(trims):
        v = assess_split_s(flown.time_s, flown.states[i], flown.load_factor[i])
        ve = assess_split_s(expert.time_s, expert.states[i], expert.load_factor[i])
        runs.append(
            {
                "speed_fps": tp.speed_fps,
                "altitude_ft": tp.altitude_ft,
                "success": v.success,
                "failed": v.failed(),
                "criteria": v.criteria,
                "expert_success": ve.success,
                **dist[i],
            }
        )
    ok = [r["success"] for r in runs]
    report = {
        "success_rate": float(np.mean(ok)) if ok else 0.0,
        "expert_success_rate": float(np.mean([r["expert_success"] for r in runs])) if runs else 0.0,
        "n_runs": len(runs),
        "skipped_points": skipped,
        "median_position_rmse_ft": _median(runs, "position_rmse_ft"),
        "median_euler_rmse_deg": _median(runs, "euler_rmse_deg"),
        "median_attitude_rmse_deg": _median(runs, "attitude_rmse_deg"),
        "median_rate_rmse_dps": _median(runs, "rate_rmse_dps"),
        "median_command_rmse": _median(runs, "command_rmse"),
        "departed_runs": int(sum(r["departure_time_s"] is not None for r in runs)),
        "median_departure_time_s": _median(runs, "departure_time_s"),
        "diverged_runs": int(sum(r["diverged"] for r in runs)),
        "runs": runs,
    }
    return report, flown, expert


def _median(runs: list[dict], key: str) -> float | None:
    v = [r[key] for r in runs if r[key] is not None and np.isfinite(r[key])]
    return float(np.median(v)) if v else None


def open_loop_test_mse(run_dir: Path) -> dict[str, Any] | None:
    """The test-split MSE per actuator a training run recorded, if any."""
    p = run_dir / "test_metrics.json"
    return json.loads(p.read_text()) if p.is_file() else None
