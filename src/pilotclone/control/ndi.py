"""Nonlinear dynamic inversion (NDI) of the rotational dynamics, batched over aircraft.

The expert pilot of the thesis (Sec. 2.1.2, 3.1.1): body rates ``w = (p, q, r)`` follow a
reference with first-order dynamics ``w_dot_des = K (w_ref - w)``, ``K = diag(bandwidths)``.
With the model's angular accelerations ``f(x, u)`` and the control effectiveness
``G = d f / d (elevator, aileron, rudder)`` at the current state and surface positions
(forward finite differences on the model: one batched call of ``4 B`` evaluations), the surface
change is ``du = G^-1 (w_dot_des - f(x, u))``.

Limits: the admissible surface box is the position limits intersected with what each surface
can travel at its rate limit in one controller period; when ``u + du`` leaves it, ``du`` is
scaled down along its own direction until every surface fits (the three axes share saturation
in proportion, so the commanded rotation keeps its axis and only its magnitude drops).
Protection: the pitch-rate reference is capped so that the steady pull-up load factor
``n = cos(theta) cos(phi) + V q / g`` stays in ``n_min..n_max`` and pulled back when alpha
leaves ``alpha_min..alpha_max`` (inside the aerodynamic data, -10..45 deg). Throttle holds a
reference speed proportionally.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pilotclone.aircraft.base import Array, ControlLimits

G_FPS2 = 32.17


class InvertibleAircraft(Protocol):
    control_limits: ControlLimits

    def derivatives_and_load_factor(self, x: Array, u: Array) -> tuple[Array, Array]: ...


@dataclass(frozen=True)
class NDIConfig:
    """Bandwidths (rad/s) of the desired (p, q, r) dynamics, protection limits, throttle gain."""

    bandwidth_rps: tuple[float, float, float] = (5.0, 4.0, 3.0)
    n_max_g: float = 8.5
    n_min_g: float = -2.5
    alpha_max_rad: float = math.radians(30.0)
    alpha_min_rad: float = math.radians(-8.0)
    alpha_gain: float = 4.0
    throttle_gain_per_fps: float = 0.01
    fd_step_deg: float = 0.5
    #: period (s) at which the controller is called; the surface command moves at most
    #: rate limit x period per call, so commands stay within what the actuators can follow
    command_period_s: float = 0.04

    def __post_init__(self) -> None:
        if len(self.bandwidth_rps) != 3 or min(self.bandwidth_rps) <= 0:
            raise ValueError(
                f"bandwidth_rps must be three positive numbers, got {self.bandwidth_rps}"
            )
        if not self.n_min_g < 1.0 < self.n_max_g:
            raise ValueError(f"need n_min_g < 1 < n_max_g, got {self.n_min_g}, {self.n_max_g}")
        if not -math.radians(10) <= self.alpha_min_rad < self.alpha_max_rad <= math.radians(45):
            raise ValueError("alpha limits must lie inside the data range -10..45 deg")


class NDIRateController:
    """Batched NDI rate controller for an aircraft exposing ``derivatives_and_load_factor``."""

    def __init__(self, aircraft: InvertibleAircraft, config: NDIConfig | None = None) -> None:
        self.aircraft = aircraft
        self.config = config or NDIConfig()
        self.limits = aircraft.control_limits

    def protect(self, x: Array, rate_ref: Array) -> Array:
        """Rate references (B, 3) with q capped by the load-factor and alpha protections."""
        cfg = self.config
        ref = np.array(rate_ref, dtype=np.float64, copy=True)
        vt, alpha, phi, theta, q = x[:, 0], x[:, 1], x[:, 3], x[:, 4], x[:, 7]
        n1 = np.cos(theta) * np.cos(phi)
        q_hi = (cfg.n_max_g - n1) * G_FPS2 / vt
        q_lo = (cfg.n_min_g - n1) * G_FPS2 / vt
        q_hi = np.where(
            alpha > cfg.alpha_max_rad, q - cfg.alpha_gain * (alpha - cfg.alpha_max_rad), q_hi
        )
        q_lo = np.where(
            alpha < cfg.alpha_min_rad, q - cfg.alpha_gain * (alpha - cfg.alpha_min_rad), q_lo
        )
        ref[:, 1] = np.clip(ref[:, 1], q_lo, np.maximum(q_hi, q_lo))
        return ref

    def command(
        self, x: Array, u: Array, rate_ref: Array, speed_ref: Array, throttle_trim: Array
    ) -> Array:
        """Commands (B, 4) for states ``x`` (B, 13), applied controls ``u`` (B, 4), reference
        body rates ``rate_ref`` (B, 3) rad/s, reference speeds ``speed_ref`` (B,) ft/s and the
        trim throttle (B,) the speed loop works around."""
        cfg = self.config
        b = x.shape[0]
        ref = self.protect(x, rate_ref)
        h = cfg.fd_step_deg
        xs = np.tile(x, (4, 1))
        us = np.tile(u, (4, 1))
        for j in range(3):
            us[(j + 1) * b : (j + 2) * b, 1 + j] += h
        xd, _ = self.aircraft.derivatives_and_load_factor(xs, us)
        f = xd[:b, 6:9]
        g = np.stack([(xd[(j + 1) * b : (j + 2) * b, 6:9] - f) / h for j in range(3)], axis=2)
        w_dot_des = np.asarray(cfg.bandwidth_rps) * (ref - x[:, 6:9])
        du = np.linalg.solve(g, (w_dot_des - f)[:, :, None])[:, :, 0]
        surf = u[:, 1:4]
        reach = self.limits.rate[1:4] * cfg.command_period_s
        lo = np.maximum(self.limits.low[1:4], surf - reach)
        hi = np.minimum(self.limits.high[1:4], surf + reach)
        target = surf + du
        # largest s in [0, 1] with lo <= surf + s du <= hi (direction-preserving saturation)
        with np.errstate(divide="ignore", invalid="ignore"):
            s_hi = np.where(target > hi, (hi - surf) / du, 1.0)
            s_lo = np.where(target < lo, (lo - surf) / du, 1.0)
        s = np.clip(np.minimum(s_hi, s_lo).min(axis=1), 0.0, 1.0)
        cmd = np.empty((b, 4))
        cmd[:, 1:4] = np.clip(surf + s[:, None] * du, lo, hi)
        thr = np.asarray(throttle_trim) + cfg.throttle_gain_per_fps * (
            np.asarray(speed_ref) - x[:, 0]
        )
        cmd[:, 0] = np.clip(thr, self.limits.low[0], self.limits.high[0])
        return cmd
