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
    pull_rate_rps: float = math.radians(25.0)
    k_attitude: float = 2.0
    k_gamma: float = 1.5
    recovery_s: float = 2.0
    k_heading: float = 1.0
    max_recovery_bank_rad: float = math.radians(30.0)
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
        ph[(ph == 3) & (np.cos(phi) < math.cos(math.radians(175.0)))] = 4
        self._dived |= (ph == 4) & (gamma < math.radians(-30.0))
        done_loop = (ph == 4) & self._dived & (np.cos(phi) > 0.0) & (gamma > math.radians(-5.0))
        self._t_recovery[done_loop] = t
        ph[done_loop] = 5
        ph[(ph == 5) & (t >= self._t_recovery + self.recovery_s)] = len(PHASES)

        # lift vector in the vertical plane, upright or inverted
        wings = -np.sin(phi) * np.sign(np.cos(phi) + 1e-12)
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
        ref[ph == 0] = 0.0
        return ref


@dataclass(frozen=True)
class SplitSCriteria:
    """Success criteria (defaults from issue 3)."""

    heading_change_deg: float = 180.0
    heading_tol_deg: float = 15.0
    final_phi_deg: float = 15.0
    final_theta_deg: float = 10.0
    final_gamma_deg: float = 10.0
    n_max_g: float = 9.0
    alpha_range_deg: tuple[float, float] = (-10.0, 45.0)
    min_altitude_ft: float = 1000.0


@dataclass(frozen=True)
class ManeuverVerdict:
    success: bool
    criteria: dict[str, dict[str, float | bool]]

    def failed(self) -> list[str]:
        return [k for k, v in self.criteria.items() if not v["ok"]]


def assess_split_s(
    time_s: Array,
    states: Array,
    load_factor: Array,
    finished: bool,
    criteria: SplitSCriteria | None = None,
) -> ManeuverVerdict:
    """Verdict of one run: ``states`` (T, 13), ``load_factor`` (T,)."""
    c = criteria or SplitSCriteria()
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
    out["finished"] = {"value": float(finished), "ok": bool(finished)}
    return ManeuverVerdict(all(bool(v["ok"]) for v in out.values()), out)
