"""The Split-S (thesis Sec. 3.1.1): trim, level flight, pitch-yaw transition, 180 deg roll,
longitudinal half-loop to level flight on the reciprocal heading.

*Guided* mode computes the reference body rates from attitude feedback, so the expert has a
correct command at any state it finds itself in (what DAgger queries). The phase of each
aircraft of the batch advances on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pilotclone.aircraft.attitude import euler_to_dcm
from pilotclone.aircraft.base import Array

G_FPS2 = 32.17
PHASES = ("trim", "level", "pitch-yaw transition", "roll", "loop", "recovery")


def flight_path_angle(x: Array) -> Array:
    """Flight-path angle (rad) of states (..., 13): asin(h_dot / vt)."""
    vt, al, be, ph, th = x[..., 0], x[..., 1], x[..., 2], x[..., 3], x[..., 4]
    u = vt * np.cos(al) * np.cos(be)
    v = vt * np.sin(be)
    w = vt * np.sin(al) * np.cos(be)
    hdot = u * np.sin(th) - v * np.sin(ph) * np.cos(th) - w * np.cos(ph) * np.cos(th)
    return np.arcsin(np.clip(hdot / vt, -1.0, 1.0))


@dataclass
class SplitS:
    """Guided Split-S for a batch. Call ``reset(x0)``, then ``advance(t, x)`` each step; it
    returns the reference rates (B, 3) rad/s and updates ``phase`` (B,) and ``finished``."""

    trim_s: float = 1.0
    level_s: float = 1.0
    transition_s: float = 1.0
    transition_theta_rad: float = math.radians(5.0)
    roll_rate_rps: float = math.radians(150.0)
    #: time (s) before inverted at which the roll rate is taken off (the roll-out lead)
    roll_lead_s: float = 0.2
    pull_rate_rps: float = math.radians(25.0)
    k_attitude: float = 2.0
    k_gamma: float = 1.5
    recovery_s: float = 2.0
    k_heading: float = 1.0
    max_recovery_bank_rad: float = math.radians(30.0)
    #: yaw-rate gain on sideslip, rad/s per rad (beta decays at about this rate)
    k_beta: float = 1.0
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))
    _t_recovery: Array = field(default_factory=lambda: np.zeros(0))
    _dived: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    _psi0: Array = field(default_factory=lambda: np.zeros(0))

    name = "split-s"

    def reset(self, x0: Array) -> None:
        b = x0.shape[0]
        self.phase = np.zeros(b, dtype=np.int8)
        self._t_recovery = np.full(b, np.inf)
        self._dived = np.zeros(b, dtype=bool)
        self._psi0 = x0[:, 5].copy()

    @property
    def finished(self) -> np.ndarray:
        return self.phase == len(PHASES)

    def advance(self, t: float, x: Array) -> Array:
        ph = self.phase
        phi, theta = x[:, 3], x[:, 4]
        gamma = flight_path_angle(x)
        # phase transitions
        ph[(ph == 0) & (t >= self.trim_s)] = 1
        ph[(ph == 1) & (t >= self.trim_s + self.level_s)] = 2
        ph[(ph == 2) & (t >= self.trim_s + self.level_s + self.transition_s)] = 3
        # roll out with a lead: the rate loop takes about roll_lead_s to stop the roll, so the
        # pull begins that much roll angle before inverted (at least 5 deg before)
        lead = np.clip(np.abs(x[:, 6]) * self.roll_lead_s, math.radians(5.0), math.radians(60.0))
        ph[(ph == 3) & (math.pi - np.abs(phi) <= lead)] = 4
        self._dived |= (ph == 4) & (gamma < math.radians(-30.0))
        done_loop = (ph == 4) & self._dived & (np.cos(phi) > 0.0) & (gamma > math.radians(-5.0))
        self._t_recovery[done_loop] = t
        ph[done_loop] = 5
        ph[(ph == 5) & (t >= self._t_recovery + self.recovery_s)] = len(PHASES)

        wings = self._plane_roll_error(x)
        ref = np.zeros((x.shape[0], 3))
        level = (ph == 1) | (ph == 0)
        ref[level, 0] = self.k_attitude * wings[level]
        ref[ph == 1, 1] = self.k_gamma * (-gamma[ph == 1])
        m = ph == 2
        ref[m, 0] = self.k_attitude * wings[m]
        ref[m, 1] = self.k_attitude * (self.transition_theta_rad - theta[m])
        m = ph == 3
        ref[m, 0] = self.roll_rate_rps
        m = ph == 4
        ref[m, 0] = self.k_attitude * wings[m]
        ref[m, 1] = self.pull_rate_rps
        # recovery: level out and bank toward the reciprocal heading (coordinated turn)
        m = ph >= 5
        e_psi = np.angle(np.exp(1j * (self._psi0[m] + math.pi - x[m, 5])))
        bank = np.clip(
            self.k_heading * e_psi, -self.max_recovery_bank_rad, self.max_recovery_bank_rad
        )
        ref[m, 0] = self.k_attitude * np.angle(np.exp(1j * (bank - phi[m])))
        turn = G_FPS2 * np.tan(phi[m]) / x[m, 0]  # heading rate of a level coordinated turn
        ref[m, 1] = self.k_gamma * (-gamma[m]) + turn * np.sin(phi[m]) * np.cos(theta[m])
        ref[m, 2] = turn * np.cos(phi[m]) * np.cos(theta[m])
        # yaw into the sideslip (weathercock): the rate loop alone would hold r and let beta
        # from the roll linger through the pull-through
        ref[:, 2] += self.k_beta * x[:, 2]
        ref[ph == 0] = 0.0
        return ref

    def _plane_roll_error(self, x: Array) -> Array:
        """Roll angle (rad, -90..90 deg) that puts the lift vector back into the vertical plane
        of the initial heading, upright or inverted, whichever is nearer.

        With ``n`` the horizontal normal of that plane and ``y_b``, ``z_b`` the body axes in
        the local frame, rolling at ``p`` changes ``z_b . n`` at ``-p (y_b . n)``; the error is
        ``atan((z_b . n) / (y_b . n))``. In level flight it is ``-phi``; unlike ``phi`` it is
        continuous through the vertical, where the Euler angles flip by 180 deg.
        """
        c = euler_to_dcm(x[:, 3], x[:, 4], x[:, 5])
        n = np.stack([-np.sin(self._psi0), np.cos(self._psi0), np.zeros_like(self._psi0)], 1)
        y_n = np.einsum("bi,bi->b", c[:, :, 1], n)
        z_n = np.einsum("bi,bi->b", c[:, :, 2], n)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.arctan(np.where(y_n == 0.0, np.sign(z_n) * np.inf, z_n / y_n))


@dataclass(frozen=True)
class SplitSCriteria:
    """Thresholds of the Split-S verdict and of the phase tracker (:func:`track_split_s`).

    End state (issue 3): heading change ``heading_change_deg`` +- ``heading_tol_deg``
    (180 +- 15 deg); final |phi| <= 15 deg, |theta| <= 10 deg, |flight-path angle| <= 10 deg;
    throughout: load factor <= 9 g, alpha within -10..45 deg (the aerodynamic data's range),
    altitude >= 1,000 ft, every state finite.

    Shape (what makes it a Split-S rather than any path that ends level on the reciprocal
    heading; a level 180 deg turn passes every end-state criterion):

    * ``inverted_before_dive``: at the first sample the flight-path angle is below
      ``dive_gamma_deg`` (-30 deg) the bank is within ``inverted_tol_deg`` (30 deg) of
      inverted, i.e. the aircraft rolled inverted before it dived. Euler phi is regular there
      (|theta| is near 30 deg, far from the +-90 deg singularity).
    * ``min_flight_path_angle_deg`` <= -60 deg: it dives steeply (the half-loop passes the
      vertical; the guided expert reaches -84..-89 deg).
    * ``pulled_through``: after the dive it is upright again (body z-axis pointing down,
      cos(phi) cos(theta) > 0) with the flight-path angle back above
      ``pulled_through_gamma_deg`` (-5 deg), the expert phase machine's own end-of-loop test.
    * ``altitude_loss_ft``: the loss from the start to the lowest point lies in
      [max(``min_altitude_loss_ft``, lo D), hi D] with (lo, hi) = ``altitude_loss_band``
      (0.3, 3.0) and D = 2 V0^2 / (g ``n_max_g``), the diameter of a half-loop flown at the
      g limit from the trim speed V0 (2,490 ft at 600 ft/s, 5,600 ft at 900 ft/s). A
      half-loop within 9 g loses about D or more; only the speed bled at high alpha
      tightens it (the guided expert loses 0.77..1.55 D over ``thesis147`` and
      ``heldout72``), so 0.3 D leaves room for a harder-pulling pilot while a level turn
      (~0 ft) or a shallow dive fails. D scales as 1/n, so more than 3 D means a pull-out
      averaging roughly 3 g or less: a lazy recovery that gives away height. The floor
      ``min_altitude_loss_ft`` (300 ft) matters only for slow starts, where D is small.
    * ``final_body_rate_dps``: max |p|, |q|, |r| over the last ``settle_window_s`` (1 s) of
      the run <= 10 deg/s: it ends in steady flight, not mid-manoeuvre. A finished run's last
      second starts at least ``recovery_s - settle_window_s`` after the pull-through, so the
      window never overlaps it.
    * ``inverted_episodes`` == 1: it goes inverted (bank within 30 deg of inverted while
      |theta| <= ``inverted_max_pitch_deg``, 60 deg) exactly once; an episode ends only when
      it is upright again (cos(phi) cos(theta) >= 0.5), so the pull-through's pass through
      the vertical is one episode. A second roll, a barrel roll or a tumble counts 2 or more.
    * ``total_rotation_deg`` <= 900 deg: the body's rotation angle integrated over the run,
      int |omega| dt. A Split-S is a 180 deg roll plus a ~180 deg half-loop plus small
      corrections (the guided expert: 440..630 deg); a tumble or a spin rotates far more.
    * ``finished``: the tracker reached the end of the manoeuvre within the run: pulled
      through and then held in the level band (cos(phi) cos(theta) >= cos(``level_tilt_deg``
      = 45 deg) and |flight-path angle| <= ``level_gamma_deg`` = 15 deg) for ``recovery_s``
      (2 s) without a break.
    """

    heading_change_deg: float = 180.0
    heading_tol_deg: float = 15.0
    final_phi_deg: float = 15.0
    final_theta_deg: float = 10.0
    final_gamma_deg: float = 10.0
    n_max_g: float = 9.0
    alpha_range_deg: tuple[float, float] = (-10.0, 45.0)
    min_altitude_ft: float = 1000.0
    # shape
    dive_gamma_deg: float = -30.0
    inverted_tol_deg: float = 30.0
    inverted_max_pitch_deg: float = 60.0
    max_min_gamma_deg: float = -60.0
    pulled_through_gamma_deg: float = -5.0
    altitude_loss_band: tuple[float, float] = (0.3, 3.0)
    min_altitude_loss_ft: float = 300.0
    settle_window_s: float = 1.0
    max_final_rate_dps: float = 10.0
    max_total_rotation_deg: float = 900.0
    # tracker: wings level before the roll, the level band after the pull-through
    wings_level_deg: float = 15.0
    level_tilt_deg: float = 60.0
    level_gamma_deg: float = 25.0
    recovery_s: float = 2.0

    def altitude_loss_bounds_ft(self, speed_fps: float) -> tuple[float, float]:
        """(min, max) altitude loss of a Split-S started at ``speed_fps`` (see the class)."""
        d = 2.0 * speed_fps**2 / (G_FPS2 * self.n_max_g)
        lo, hi = self.altitude_loss_band
        return max(self.min_altitude_loss_ft, lo * d), hi * d


#: Phases of :func:`track_split_s`; phase k starts at the k-th event of :class:`SplitSTrack`.
TRACK_PHASES = ("level", "roll", "inverted", "dive", "pull-out", "recovery", "settled")
_EVENTS = ("roll_start_s", "inverted_s", "dive_s", "lowest_s", "pulled_through_s", "settled_s")


def body_z_down(x: Array) -> Array:
    """cos(phi) cos(theta) of states (..., 13): the downward component of the body z-axis
    (DCM element C33). +1 upright and level, -1 inverted and level, 0 with the nose or the
    wings vertical. Unlike phi alone it is continuous through theta = +-90 deg, where the Euler
    angles phi and psi jump by 180 deg."""
    return np.cos(x[..., 3]) * np.cos(x[..., 4])


@dataclass(frozen=True)
class SplitSTrack:
    """Where a flown Split-S got to, from its states alone (:func:`track_split_s`).

    ``phase`` (T,) indexes :data:`TRACK_PHASES`. The event times (s, NaN when not reached)
    are the first sample of the phases roll .. settled: ``roll_start_s`` the bank leaves
    +-15 deg for the last time before the inversion; ``inverted_s`` bank within 30 deg of
    inverted; ``dive_s`` flight-path angle below -30 deg (after the inversion);
    ``lowest_s`` the lowest flight-path angle of the dive (``min_gamma_deg``, -90 deg is
    vertical); ``pulled_through_s`` upright again with the flight-path angle above -5 deg;
    ``settled_s`` the level band held for ``recovery_s`` since. ``finished`` is
    ``settled_s`` reached within the run.
    """

    phase: np.ndarray
    roll_start_s: float
    inverted_s: float
    dive_s: float
    lowest_s: float
    min_gamma_deg: float
    pulled_through_s: float
    settled_s: float
    inverted_episodes: int

    @property
    def finished(self) -> bool:
        return bool(np.isfinite(self.settled_s))

    def events(self) -> dict[str, float]:
        return {k: getattr(self, k) for k in _EVENTS}


def _first(mask: np.ndarray, start: int) -> int:
    """First index >= ``start`` where ``mask`` holds; -1 if none or ``start`` < 0."""
    if start < 0 or not mask[start:].any():
        return -1
    return start + int(np.argmax(mask[start:]))


def _episodes(enter: np.ndarray, leave: np.ndarray) -> int:
    """Number of episodes of a hysteresis state set by ``enter`` and cleared by ``leave``."""
    idx = np.arange(enter.size)
    last_in = np.maximum.accumulate(np.where(enter, idx, -1))
    last_out = np.maximum.accumulate(np.where(leave & ~enter, idx, -1))
    inside = last_in > last_out
    return int(np.count_nonzero(inside[1:] & ~inside[:-1]) + int(inside[:1].sum()))


def track_split_s(
    time_s: Array, states: Array, criteria: SplitSCriteria | None = None
) -> SplitSTrack:
    """Phase of a flown Split-S at every sample, from ``time_s`` (T,) and ``states`` (T, 13)
    only: the same judge for the expert and for a learned pilot (it never looks at the
    pilot's phase machine). Thresholds from ``criteria`` (see :class:`SplitSCriteria`);
    events are searched in order, each after the previous one. Non-finite samples match
    nothing."""
    c = criteria or SplitSCriteria()
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(states, dtype=np.float64)
    n = t.size
    with np.errstate(invalid="ignore"):
        cphi, cth = np.cos(x[:, 3]), np.cos(x[:, 4])
        up = body_z_down(x)
        gamma = np.degrees(flight_path_angle(x))
        inverted = (cphi <= -math.cos(math.radians(c.inverted_tol_deg))) & (
            cth >= math.cos(math.radians(c.inverted_max_pitch_deg))
        )
        wings_level = cphi >= math.cos(math.radians(c.wings_level_deg))
        dive = gamma < c.dive_gamma_deg
        pulled = (up > 0.0) & (gamma > c.pulled_through_gamma_deg)
        band = (up >= math.cos(math.radians(c.level_tilt_deg))) & (
            np.abs(gamma) <= c.level_gamma_deg
        )
        upright = up >= 0.5
    i_inv = _first(inverted, 0)
    i_roll = -1
    if i_inv >= 0:
        lv = np.flatnonzero(wings_level[:i_inv])
        i_roll = int(lv[-1]) + 1 if lv.size else 0
    i_dive = _first(dive, i_inv)
    i_pull = _first(pulled, i_dive)
    i_low = -1
    if i_dive >= 0:
        seg = gamma[i_dive : i_pull if i_pull >= 0 else n]
        i_low = i_dive + int(np.nanargmin(seg))
    i_set = -1
    if i_pull >= 0:
        b = band.copy()
        b[:i_pull] = False
        idx = np.arange(n)
        streak = np.maximum.accumulate(np.where(b, -1, idx)) + 1  # first sample of the streak
        held = b & (t - t[np.minimum(streak, n - 1)] >= c.recovery_s - 1e-6)
        i_set = _first(held, i_pull)
    events = [i_roll, i_inv, i_dive, i_low, i_pull, i_set]
    phase = np.zeros(n, dtype=np.int8)
    for i in events:
        if i >= 0:
            phase[i:] += 1

    def at(i: int) -> float:
        return float(t[i]) if i >= 0 else math.nan

    return SplitSTrack(
        phase=phase,
        roll_start_s=at(i_roll),
        inverted_s=at(i_inv),
        dive_s=at(i_dive),
        lowest_s=at(i_low),
        min_gamma_deg=float(gamma[i_low]) if i_low >= 0 else math.nan,
        pulled_through_s=at(i_pull),
        settled_s=at(i_set),
        inverted_episodes=_episodes(inverted, upright),
    )


def _json_value(v: object) -> object:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


@dataclass(frozen=True)
class ManeuverVerdict:
    """``criteria``: name -> {"value": float, "ok": bool, ...}; ``success`` when all are ok."""

    success: bool
    criteria: dict[str, dict[str, float | bool]]

    def failed(self) -> list[str]:
        return [k for k, v in self.criteria.items() if not v["ok"]]

    def to_dict(self) -> dict[str, object]:
        """Plain JSON types: Python bools and floats, NaN and infinities as None."""
        return {
            "success": bool(self.success),
            "failed": self.failed(),
            "criteria": {
                k: {f: _json_value(v) for f, v in d.items()} for k, d in self.criteria.items()
            },
        }


def assess_split_s(
    time_s: Array,
    states: Array,
    load_factor: Array,
    criteria: SplitSCriteria | None = None,
) -> ManeuverVerdict:
    """Verdict of one run, ``states`` (T, 13) and ``load_factor`` (T,): the end-state and the
    shape criteria of :class:`SplitSCriteria`, ``finished`` from :func:`track_split_s`. A run
    with a non-finite sample gets the ``finite`` criterion only."""
    if isinstance(criteria, bool | np.bool_):
        raise TypeError(
            "assess_split_s no longer takes `finished`: the phase tracker decides it "
            "(track_split_s); pass criteria=SplitSCriteria(...) or nothing"
        )
    c = criteria or SplitSCriteria()
    t = np.asarray(time_s, dtype=np.float64)
    states = np.asarray(states, dtype=np.float64)
    load_factor = np.asarray(load_factor, dtype=np.float64)
    out: dict[str, dict[str, float | bool]] = {}
    finite = bool(np.isfinite(states).all() and np.isfinite(load_factor).all())
    out["finite"] = {"value": float(finite), "ok": finite}
    if not finite:
        return ManeuverVerdict(False, out)
    psi = np.unwrap(states[:, 5])
    dpsi = abs(math.degrees(psi[-1] - psi[0]))
    out["heading_change_deg"] = {
        "value": dpsi,
        "ok": abs(dpsi - c.heading_change_deg) <= c.heading_tol_deg,
    }
    fin = states[-1]
    phi_f = math.degrees(math.atan2(math.sin(fin[3]), math.cos(fin[3])))
    out["final_phi_deg"] = {"value": phi_f, "ok": abs(phi_f) <= c.final_phi_deg}
    th_f = math.degrees(fin[4])
    out["final_theta_deg"] = {"value": th_f, "ok": abs(th_f) <= c.final_theta_deg}
    g_f = math.degrees(float(flight_path_angle(fin)))
    out["final_gamma_deg"] = {"value": g_f, "ok": abs(g_f) <= c.final_gamma_deg}
    n_max = float(load_factor.max())
    out["max_load_factor_g"] = {"value": n_max, "ok": n_max <= c.n_max_g}
    a = np.degrees(states[:, 1])
    lo, hi = c.alpha_range_deg
    out["alpha_max_deg"] = {"value": float(a.max()), "ok": float(a.max()) <= hi}
    out["alpha_min_deg"] = {"value": float(a.min()), "ok": float(a.min()) >= lo}
    h_min = float(states[:, 11].min())
    out["min_altitude_ft"] = {"value": h_min, "ok": h_min >= c.min_altitude_ft}

    # shape
    tr = track_split_s(t, states, c)
    gamma = np.degrees(flight_path_angle(states))
    dived = gamma < c.dive_gamma_deg
    bank = math.nan  # bank at the first sample below the dive angle
    if dived.any():
        phi_d = states[int(np.argmax(dived)), 3]
        bank = abs(math.degrees(math.atan2(math.sin(phi_d), math.cos(phi_d))))
    out["inverted_before_dive"] = {
        "value": bank,
        "ok": bool(bank >= 180.0 - c.inverted_tol_deg),
    }
    g_min = float(gamma.min())
    out["min_flight_path_angle_deg"] = {"value": g_min, "ok": g_min <= c.max_min_gamma_deg}
    out["pulled_through"] = {
        "value": tr.pulled_through_s,
        "ok": bool(np.isfinite(tr.pulled_through_s)),
    }
    loss = float(states[0, 11] - h_min)
    lo_ft, hi_ft = c.altitude_loss_bounds_ft(float(states[0, 0]))
    out["altitude_loss_ft"] = {
        "value": loss,
        "ok": lo_ft <= loss <= hi_ft,
        "min": lo_ft,
        "max": hi_ft,
    }
    last = t >= t[-1] - c.settle_window_s - 1e-9
    rate = float(np.degrees(np.abs(states[last, 6:9])).max())
    out["final_body_rate_dps"] = {"value": rate, "ok": rate <= c.max_final_rate_dps}
    out["inverted_episodes"] = {
        "value": float(tr.inverted_episodes),
        "ok": tr.inverted_episodes == 1,
    }
    w = np.linalg.norm(states[:, 6:9], axis=1)
    rot = math.degrees(float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t))))
    out["total_rotation_deg"] = {"value": rot, "ok": rot <= c.max_total_rotation_deg}
    out["finished"] = {"value": float(tr.finished), "ok": tr.finished}
    return ManeuverVerdict(all(bool(v["ok"]) for v in out.values()), out)
