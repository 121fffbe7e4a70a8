"""One Split-S flown as a simulator would fly it: paced to the wall clock, streamed out.

:func:`fly_split_s` trims the aircraft, flies the expert or a learned pilot with the
project's own :func:`~pilotclone.sim.rollout.rollout` (its per-sample hook ``on_sample``
paces and streams; nothing else is integrated here) and returns a :class:`FlightReport`.

Pacing (:class:`FramePacer`): sample ``i`` is due on the wall clock at ``t0 + i * dt``
(``t0``: when sample 0 is ready, after the trim and the pilot's first command; ``dt`` the
sample period, 0.04 s). Sample ``i`` is computed in the frame before it (the aircraft
advanced over ``dt``, the pilot asked for its command); when it is ready before its due time
the flight waits until then, when it is ready after, that is a **deadline miss**: it goes out
at once and the schedule stays where it was (no drift: later samples keep their due times, so
a stall shows as a run of misses until the flight has caught up). Without ``realtime`` the
flight runs as fast as it can and no deadline is counted; the time each frame took is
reported either way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.errors import PilotcloneError
from pilotclone.interop.acmi import tracks_from_trajectory, write_acmi
from pilotclone.interop.flightgear import FlightGearOutput
from pilotclone.interop.geodetic import GeoOrigin
from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S


class FlightRequestError(PilotcloneError, ValueError):
    """Options of a flight that cannot be flown (a duration that is not positive, a
    recording path that is a folder)."""


@dataclass
class FramePacer:
    """Holds each sample to its due time on the wall clock (see the module doc) and times
    the frames. ``clock``/``sleep`` are the wall clock and the wait (injectable for tests)."""

    period_s: float
    realtime: bool = True
    clock: Callable[[], float] = time.perf_counter
    sleep: Callable[[float], None] = time.sleep
    misses: int = field(default=0, init=False)
    max_lateness_s: float = field(default=0.0, init=False)
    frame_s: list[float] = field(default_factory=list, init=False)
    _t0: float | None = field(default=None, init=False)
    _last: float = field(default=0.0, init=False)

    def tick(self, i: int) -> None:
        """Sample ``i`` is ready: count a miss if it is late, else wait until it is due."""
        now = self.clock()
        if self._t0 is None:
            self._t0 = self._last = now
            return
        self.frame_s.append(now - self._last)
        if self.realtime:
            due = self._t0 + i * self.period_s
            if now > due:
                self.misses += 1
                self.max_lateness_s = max(self.max_lateness_s, now - due)
            else:
                self.sleep(due - now)
                now = self.clock()
        self._last = now

    @property
    def elapsed_s(self) -> float:
        """Wall time from sample 0 to the last sample."""
        return 0.0 if self._t0 is None else self._last - self._t0

    def stats(self) -> dict[str, Any]:
        f = np.asarray(self.frame_s) * 1e3
        pct = (lambda q: float(np.percentile(f, q))) if f.size else (lambda q: None)
        return {
            "frames": len(self.frame_s) + (self._t0 is not None),
            "deadline_misses": self.misses if self.realtime else None,
            "max_lateness_ms": self.max_lateness_s * 1e3 if self.realtime else None,
            # the time each frame took to compute (the waits of real-time pacing left out)
            "frame_ms_p50": pct(50),
            "frame_ms_p99": pct(99),
            "frame_ms_max": float(f.max()) if f.size else None,
        }


@dataclass(frozen=True)
class FlightReport:
    """What :func:`fly_split_s` flew and how it kept time."""

    pilot: str
    aircraft: str
    speed_fps: float
    altitude_ft: float
    n_samples: int
    sample_dt_s: float
    realtime: bool
    wall_s: float
    timing: dict[str, Any]
    success: bool
    failed: list[str]
    flightgear: dict[str, Any] | None
    tacview: str | None
    trajectory: Any = field(repr=False, compare=False)

    @property
    def duration_s(self) -> float:
        return (self.n_samples - 1) * self.sample_dt_s

    def to_dict(self) -> dict[str, Any]:
        flown = self.duration_s
        return {
            "pilot": self.pilot,
            "aircraft": self.aircraft,
            "speed_fps": self.speed_fps,
            "altitude_ft": self.altitude_ft,
            "duration_s": flown,
            "n_samples": self.n_samples,
            "sample_dt_s": self.sample_dt_s,
            "realtime": self.realtime,
            "wall_s": self.wall_s,
            "realtime_factor": flown / self.wall_s if self.wall_s > 0 else None,
            **self.timing,
            "success": self.success,
            "failed": self.failed,
            "flightgear": self.flightgear,
            "tacview": self.tacview,
        }


def samples_for(duration_s: float | None, sample_dt_s: float = SAMPLE_DT_S) -> int:
    """Samples of a flight of ``duration_s`` (the demonstrations' 705 when None)."""
    if duration_s is None:
        return N_SAMPLES
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise FlightRequestError(f"--duration {duration_s:g} s: must be a positive number")
    return int(round(duration_s / sample_dt_s)) + 1


def fly_split_s(
    *,
    policy: str | Path | None = None,
    aircraft: str = "f16",
    speed_fps: float = 750.0,
    altitude_ft: float = 15000.0,
    xcg: float = 0.35,
    duration_s: float | None = None,
    realtime: bool = False,
    flightgear: str | None = None,
    tacview: str | Path | None = None,
    origin: GeoOrigin | None = None,
    pacer: FramePacer | None = None,
    expert: str = "ndi",
) -> FlightReport:
    """Fly one Split-S from the trim point (``speed_fps``, ``altitude_ft``): the guided
    expert ``expert`` (a name :func:`~pilotclone.sim.experts.parse_expert` reads:
    ``ndi``, ``indi``, ``ndi:max-g=8``), or the learned pilot of ``policy`` (a checkpoint, a
    training run folder or an exported ``.onnx`` model). With ``realtime`` paced to the wall
    clock (deadline misses counted; a given ``pacer`` sets the pacing instead); with
    ``flightgear`` (``HOST:PORT``) a native-FDM packet per sample; with ``tacview`` the flight
    written as an ACMI recording. Everything that can be wrong with the request (aircraft,
    trim point, policy file, address, paths) fails before the flight.
    """
    from pilotclone.aircraft import get_aircraft
    from pilotclone.maneuvers import assess_split_s
    from pilotclone.sim.experts import check_expert, expert_label
    from pilotclone.sim.rollout import rollout

    expert = check_expert(expert)
    if policy is not None and expert != "ndi":
        raise FlightRequestError(
            f"expert {expert!r} is for flying the expert; a policy flies on its own (leave "
            "--expert out with --policy)"
        )
    n = samples_for(duration_s)
    tv = None if tacview is None else Path(tacview)
    if tv is not None and tv.is_dir():
        raise FlightRequestError(
            f"--tacview {tv} is a folder; give a file name such as {tv}/flight.acmi"
        )
    origin = origin or GeoOrigin()
    ac = get_aircraft(aircraft, xcg=xcg)
    trim = ac.trim(speed_fps, altitude_ft)
    pilot = _pilot(policy, ac, expert)
    label = expert_label(expert) if policy is None else pilot.name
    pacer = pacer or FramePacer(SAMPLE_DT_S, realtime=realtime)
    fg = None if flightgear is None else FlightGearOutput(flightgear, aircraft=ac, origin=origin)
    start = datetime.now(UTC)

    def on_sample(i: int, x: np.ndarray, u: np.ndarray, cmd: np.ndarray) -> None:
        pacer.tick(i)
        if fg is not None:
            fg.send(x, u)

    try:
        traj = rollout(ac, pilot, [trim], n_samples=n, maneuver="split-s", on_sample=on_sample)
    finally:
        if fg is not None:
            fg.close()
    v = assess_split_s(traj.time_s, traj.states[0], traj.load_factor[0])
    if tv is not None:
        what = label if policy is None else f"policy {policy}"
        write_acmi(
            tv,
            tracks_from_trajectory(traj, pilot=label),
            origin=origin,
            reference_time=start,
            title=f"pilotclone fly: Split-S, {what}, {trim.speed_fps:g} ft/s, "
            f"{trim.altitude_ft:g} ft",
        )
    return FlightReport(
        pilot=label,
        aircraft=ac.name,
        speed_fps=trim.speed_fps,
        altitude_ft=trim.altitude_ft,
        n_samples=n,
        sample_dt_s=SAMPLE_DT_S,
        realtime=pacer.realtime,
        wall_s=pacer.elapsed_s,
        timing=pacer.stats(),
        success=v.success,
        failed=v.failed(),
        flightgear=None
        if fg is None
        else {"address": fg.address, "summary": fg.summary(), **fg.counts.to_dict()},
        tacview=None if tv is None else str(tv),
        trajectory=traj,
    )


def _pilot(policy: str | Path | None, aircraft: Any, expert: str = "ndi") -> Any:
    """The guided expert ``expert`` (``policy`` None) or the learned pilot of a policy file."""
    if policy is None:
        from pilotclone.sim.experts import guided_expert

        return guided_expert(aircraft, expert)
    from pilotclone.policy.loading import learned_pilot, load_policy

    return learned_pilot(load_policy(policy), aircraft)
