"""Closed-loop evaluation of any pilot against the expert from the same trim points.

:func:`evaluate_pilot` takes a :class:`~pilotclone.sim.pilot.Pilot` (the expert, a learned
pilot, the Limit-DAgger gate, ...), never a checkpoint; results are typed
(:class:`Evaluation`, :class:`RunEvaluation`) and become JSON only at the edge (``to_dict``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pilotclone.aircraft import get_aircraft
from pilotclone.aircraft.base import Aircraft, TrimPoint
from pilotclone.maneuvers import assess_split_s
from pilotclone.maneuvers.split_s import TRACK_PHASES, ManeuverVerdict, track_split_s
from pilotclone.policy.checkpoint import PolicyCheckpoint
from pilotclone.policy.loading import learned_pilot
from pilotclone.sim.pilot import Pilot
from pilotclone.sim.rollout import rollout
from pilotclone.sim.smoothness import split_s_smoothness
from pilotclone.sim.trajectory import Trajectory

if TYPE_CHECKING:
    from pilotclone.policy.onnx import OnnxPolicy
    from pilotclone.sim.disturbances import Disturbances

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
        phase = None
        if first is not None:
            phase = TRACK_PHASES[int(track_split_s(expert.time_s, xe).phase[first])]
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
                # the expert's phase (by the tracker) when this run left it
                "departure_phase": phase,
                "diverged": bool(not ok.all()),
            }
        )
    return out


@dataclass(frozen=True)
class RunEvaluation:
    """One run of a pilot against the expert from the same trim point."""

    speed_fps: float
    altitude_ft: float
    verdict: ManeuverVerdict
    expert_verdict: ManeuverVerdict
    distances: dict[str, Any]
    smoothness: dict[str, float | None]

    @property
    def success(self) -> bool:
        return self.verdict.success

    def to_dict(self) -> dict[str, Any]:
        return {
            "speed_fps": self.speed_fps,
            "altitude_ft": self.altitude_ft,
            "success": self.verdict.success,
            "failed": self.verdict.failed(),
            "criteria": self.verdict.to_dict()["criteria"],
            "expert_success": self.expert_verdict.success,
            **self.distances,
            "smoothness": self.smoothness,
        }


@dataclass(frozen=True)
class Evaluation:
    """A pilot flown in closed loop from a batch of trim points, judged by the maneuver's
    verdict and compared with the guided expert from the same points."""

    pilot: str
    maneuver: str
    runs: tuple[RunEvaluation, ...]
    skipped: tuple[dict[str, Any], ...] = ()

    @property
    def success_rate(self) -> float:
        return float(np.mean([r.success for r in self.runs])) if self.runs else 0.0

    @property
    def n_success(self) -> int:
        return int(sum(r.success for r in self.runs))

    def failures_by_criterion(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.runs:
            for k in r.verdict.failed():
                out[k] = out.get(k, 0) + 1
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def to_dict(self) -> dict[str, Any]:
        runs = [r.to_dict() for r in self.runs]
        dep = [r["departure_phase"] for r in runs if r["departure_phase"] is not None]
        return {
            "pilot": self.pilot,
            "maneuver": self.maneuver,
            "success_rate": self.success_rate,
            "n_success": self.n_success,
            "expert_success_rate": (
                float(np.mean([r["expert_success"] for r in runs])) if runs else 0.0
            ),
            "n_runs": len(runs),
            "skipped_points": list(self.skipped),
            "median_position_rmse_ft": _median(runs, "position_rmse_ft"),
            "median_euler_rmse_deg": _median(runs, "euler_rmse_deg"),
            "median_attitude_rmse_deg": _median(runs, "attitude_rmse_deg"),
            "median_rate_rmse_dps": _median(runs, "rate_rmse_dps"),
            "median_command_rmse": _median(runs, "command_rmse"),
            "departed_runs": int(sum(r["departure_time_s"] is not None for r in runs)),
            "median_departure_time_s": _median(runs, "departure_time_s"),
            "departure_phases": {p: dep.count(p) for p in TRACK_PHASES if p in dep},
            "diverged_runs": int(sum(r["diverged"] for r in runs)),
            "failures_by_criterion": self.failures_by_criterion(),
            "worst_elevator_residual_deg": _max(
                [r["smoothness"]["elevator_residual_deg"] for r in runs]
            ),
            "runs": runs,
        }


def trim_points(
    aircraft: Aircraft, speeds_fps: list[float], altitudes_ft: list[float]
) -> tuple[list[TrimPoint], list[dict[str, Any]]]:
    """Trim every point that can be trimmed; the others are reported with their reason."""
    errors: list[tuple[int, str]] = []
    pts = aircraft.trim_batch(speeds_fps, altitudes_ft, strict=False, errors=errors)
    skipped = [
        {"speed_fps": speeds_fps[i], "altitude_ft": altitudes_ft[i], "error": msg}
        for i, msg in errors
    ]
    return [p for p in pts if p is not None], skipped


def default_expert(aircraft: Aircraft) -> str:
    """The aircraft's own expert: NDI where it offers its equations of motion, else INDI."""
    from pilotclone.aircraft.base import has_equations

    return "ndi" if has_equations(aircraft) else "indi"


def reference_expert(ckpt: PolicyCheckpoint | OnnxPolicy, aircraft: Aircraft) -> str:
    """The expert a policy is compared with on ``aircraft``: the one whose labels it was
    trained on (its flight context's ``expert``, load-factor limit included), where that
    expert can fly the aircraft; else the aircraft's own (:func:`default_expert`: an NDI
    expert needs the equations of motion; a checkpoint that records no expert gets the
    default)."""
    from pilotclone.errors import UnknownNameError
    from pilotclone.policy.context import context_of
    from pilotclone.sim.experts import parse_expert

    own = default_expert(aircraft)
    name = str(context_of(ckpt).get("expert") or "")
    try:
        who = parse_expert(name) if name else None
    except (UnknownNameError, ValueError):
        return own  # a context written by another version: compare with the aircraft's own
    if who is None or (who.kind == "ndi" and own != "ndi"):
        return own
    return who.name


def expert_reference(
    aircraft: Aircraft,
    trims: list[TrimPoint],
    *,
    disturbance: Disturbances | None = None,
    expert: str | None = None,
) -> Trajectory:
    """The guided expert's Split-S from ``trims``: the reference every pilot is compared with
    (flown in ``disturbance``, if given). ``expert`` names it
    (:func:`~pilotclone.sim.experts.parse_expert`, e.g. ``ndi:max-g=8``); by default
    the aircraft's own (:func:`default_expert`: NDI where the aircraft offers its equations of
    motion, else INDI, its identified table from the cache)."""
    from pilotclone.sim.experts import guided_expert

    return rollout(
        aircraft,
        guided_expert(aircraft, expert or default_expert(aircraft)),
        trims,
        maneuver="split-s",
        disturbance=disturbance,
    )


def evaluate_pilot(
    pilot: Pilot,
    aircraft: Aircraft,
    trims: list[TrimPoint],
    *,
    expert: Trajectory | None = None,
    skipped: list[dict[str, Any]] | None = None,
    disturbance: Disturbances | None = None,
    reference: str | None = None,
) -> tuple[Evaluation, Trajectory, Trajectory]:
    """Fly any ``pilot`` (the expert, a learned pilot, a gated pilot, ...) from ``trims`` on
    ``aircraft``; judge each run by the Split-S verdict (the tracker decides "finished" from
    the flown states, for every pilot alike) and compare it with the guided expert's flight
    from the same point (``expert``, flown here when not given: the expert ``reference``
    names, default the aircraft's own, :func:`expert_reference`). Returns the evaluation and
    both trajectories. With ``disturbance`` both fly in it (the same seed: the same
    turbulence, offsets and sensor errors); ``aircraft`` is then ``disturbance.plant(...)``, the
    pilot built for it and ``trims`` made on it."""
    if expert is None:
        expert = expert_reference(aircraft, trims, disturbance=disturbance, expert=reference)
    elif expert.batch_size != len(trims):
        raise ValueError(
            f"the expert reference has {expert.batch_size} runs, the trim points {len(trims)}"
        )
    flown = rollout(aircraft, pilot, trims, maneuver="split-s", disturbance=disturbance)
    # a departed run's samples can be huge or NaN; its figures are then NaN, quietly
    with np.errstate(invalid="ignore", over="ignore"):
        dist = compare_runs(flown, expert, aircraft.control_limits)
        smooth = split_s_smoothness(flown)
    runs = []
    for i, tp in enumerate(trims):
        runs.append(
            RunEvaluation(
                speed_fps=tp.speed_fps,
                altitude_ft=tp.altitude_ft,
                verdict=assess_split_s(flown.time_s, flown.states[i], flown.load_factor[i]),
                expert_verdict=assess_split_s(
                    expert.time_s, expert.states[i], expert.load_factor[i]
                ),
                distances=dist[i],
                smoothness=smooth.run(i),
            )
        )
    ev = Evaluation(pilot.name, "split-s", tuple(runs), tuple(skipped or ()))
    return ev, flown, expert


def evaluate_policy(
    ckpt: PolicyCheckpoint | OnnxPolicy,
    speeds_fps: list[float],
    altitudes_ft: list[float],
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
    disturbance: Disturbances | None = None,
) -> tuple[dict[str, Any], Trajectory, Trajectory]:
    """Fly a policy (a checkpoint on torch, an exported ONNX policy on onnxruntime: see
    :func:`~pilotclone.policy.runtime.learned_pilot`) and the guided expert whose labels it
    learned (:func:`reference_expert`) from the same trim points: the report (JSON-ready dict)
    and both trajectories. A thin wrapper of
    :func:`evaluate_pilot`; with ``disturbance`` both fly in it, on its plant."""
    ac = get_aircraft(aircraft, xcg=xcg)
    if disturbance is not None:
        ac = disturbance.plant(ac)
    trims, skipped = trim_points(ac, speeds_fps, altitudes_ft)
    ev, flown, expert = evaluate_pilot(
        learned_pilot(ckpt, ac),
        ac,
        trims,
        skipped=skipped,
        disturbance=disturbance,
        reference=reference_expert(ckpt, ac),
    )
    report = ev.to_dict()
    if disturbance is not None:
        report["disturbance"] = disturbance.describe()
    return report, flown, expert


def _max(v: list[float | None]) -> float | None:
    f = [x for x in v if x is not None and np.isfinite(x)]
    return float(max(f)) if f else None


def _median(runs: list[dict], key: str) -> float | None:
    v = [r[key] for r in runs if r[key] is not None and np.isfinite(r[key])]
    return float(np.median(v)) if v else None


def open_loop_test_mse(run_dir: Path) -> dict[str, Any] | None:
    """The test-split MSE per actuator a training run recorded, if any."""
    p = run_dir / "test_metrics.json"
    return json.loads(p.read_text()) if p.is_file() else None
