"""Incremental nonlinear dynamic inversion (INDI) of the rotational dynamics, batched: the
expert for aircraft whose equations we do not have.

NDI (:mod:`pilotclone.control.ndi`) inverts the model's angular accelerations ``f(x, u)``.
INDI needs no model: the angular acceleration the aircraft has now is *measured*, and only
the change the surfaces make is inverted, through a control effectiveness ``G`` identified
from the aircraft's own responses (:mod:`pilotclone.control.identify`, scheduled over speed
and altitude). With the desired dynamics of the NDI expert, ``nu = K (w_ref - w)``
(``K = diag(NDIConfig.bandwidth_rps)``, 5, 4, 3 rad/s)::

    u_cmd = u_f + G^-1 (nu - w_dot_f)

where ``w_dot_f`` is the measured angular acceleration and ``u_f`` the surface positions
*synchronised* with it: both go through the same filter, so that ``w_dot_f`` is the
acceleration the surfaces ``u_f`` produced. With an exact ``G`` the rate response to ``nu`` is
then the actuator's alone, whatever the filter (the filter's lag shows only in how fast the
aircraft's own dynamics are cancelled; Sieberling, Chu & Mulder, J. Guid. Control Dyn.
33(6), 2010; Smeur, Chu & de Croon, J. Guid. Control Dyn. 39(3), 2016).

**Measurement and its lag.** The controller sees the states once per call (every
:attr:`NDIConfig.command_period_s` = T, 0.04 s, the sample period) and never the model's
derivative function. The angular acceleration is the finite difference of the last two
sampled rates, ``(w[k] - w[k-1]) / T``: the mean acceleration over the last period, i.e. the
acceleration at ``t - T/2`` (a lag of 20 ms, a phase lag of 7 deg at 1 Hz); the surface
positions get the same mean, ``(u[k] + u[k-1]) / 2`` (the trapezoid of the box-car average a
finite difference takes of the acceleration). Both then pass the same first-order low-pass
``y += c (raw - y)``, ``c = T / (T + tau)``, ``tau`` = :attr:`INDIConfig.filter_time_constant_s`
(default 0: none; its lag at low frequency is ``tau``): the total lag is ``T/2 + tau``. In
increment form the command is ``u + G^-1 (nu - w_dot_now)`` with ``w_dot_now = w_dot_f + G (u
- u_f)``, the acceleration extrapolated to the surfaces' current positions.

**Limits** are the NDI expert's: the admissible box is the position limits intersected with
what each surface travels at its rate limit in one period. A surface at its position limit
that the increment would push further is held and gives up its own axis, the other surfaces
solving the other axes (:func:`solve_unpinned`); a change that still leaves the box is
scaled down along its own direction (:func:`saturate_along_direction`). INDI needs no
anti-windup: the next increment starts from where the surfaces really are.

**Envelope protection** is the NDI expert's smooth limiter on the q reference
(:meth:`NDIRateController.protect`, the same function and parameters), fed with estimates
from the measured states instead of model terms:

* ``alpha_dot``: finite difference of alpha, extrapolated from half a period ago to now
  (second order, ``1.5 d[k] - 0.5 d[k-1]`` of the last two differences);
* the velocity vector's pitch rate ``w = q - alpha_dot`` and its rate ``w_dot`` (finite
  difference of ``w``; the limiter needs only ``w_alpha alpha_dot + w_drift``, the rate of
  ``w`` at fixed q, which this is);
* the normal load factor, complementary: ``n = n_alpha alpha + LP(n_kin - n_alpha alpha)``.
  ``n_kin`` is the kinematic load factor (:func:`kinematic_load_factor`), ``n_kin = (q u -
  p v - w_b_dot) / g + cos(theta) cos(phi)`` with the body velocities ``u, v, w_b`` of (V,
  alpha, beta) and ``w_b_dot`` their extrapolated finite difference (the aerodynamic force
  along the body z axis: the thrust of a fighter acts along x); exact, but a derivative of
  measured states. ``n_alpha alpha`` (the identified lift slope) carries the fast part
  without differentiating anything, and the low-pass ``LP`` (below) only the slow rest
  (the lift curve's curvature, speed, attitude). Over ``thesis56`` it follows the model's
  load factor within 0.26 g (0.03 g RMS; 0.11 g above 7.5 g);
* the load factor's slope in alpha from the identified table, at the trim alpha: beyond the
  lift curve's linear part the true slope is smaller, which only makes the load-factor limit
  act earlier;
* its drift at fixed alpha and q: ``n (2 V_dot / V + rho_dot / rho)``, lift at fixed
  coefficient scaling with the dynamic pressure, ``rho_dot / rho = -h_dot / H_rho`` with the
  troposphere's density scale height (:data:`DENSITY_SCALE_HEIGHT_FT`).

These estimates differentiate measured states, so sensor noise shows in them strongly (0.2
deg of alpha noise is 7 deg/s of alpha rate, about 5 g of kinematic load factor at 900
ft/s): the alpha rate, the rate of ``w``, the speed rate and ``LP`` are first-order
low-passes of time constant :attr:`INDIConfig.protection_filter_time_constant_s` (0.1 s;
docs/indi.md has what it trades).

The throttle holds the reference speed as the NDI expert's does. The controller keeps the last
samples of each aircraft: :meth:`INDIRateController.reset` starts a new flight (the first call
after it takes the aircraft as steady, which a trim point is), and a call with another batch
size starts one too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pilotclone.aircraft.base import Aircraft, Array, ControlLimits
from pilotclone.control.identify import EffectivenessSchedule, INDIError, require_steppable
from pilotclone.control.ndi import G_FPS2, NDIConfig, NDIRateController, ProtectionTerms

#: Density scale height of the troposphere, ft: -1 / (d ln rho / dh) of the 1976 U.S.
#: Standard Atmosphere (lapse rate 6.5 K/km, T0 288.15 K, g M / (R L) - 1 = 4.256) at
#: 15,000 ft (T = 258.4 K): 258.4 / (4.256 x 0.0019812 K/ft) = 30,640 ft (31,800 ft at
#: 10,000 ft, 29,500 ft at 20,000 ft). NOAA/NASA/USAF, U.S. Standard Atmosphere 1976.
DENSITY_SCALE_HEIGHT_FT = 30_640.0


@dataclass(frozen=True)
class INDIConfig:
    """The NDI expert's desired dynamics, limits and protection (``rates``) and the
    measurement filter of the INDI loop."""

    rates: NDIConfig = field(default_factory=NDIConfig)
    #: time constant (s) of the first-order low-pass on the measured accelerations and the
    #: synchronised surface positions (0: the finite difference alone)
    filter_time_constant_s: float = 0.0
    #: time constant (s) of the first-order low-pass on the envelope protection's estimates
    #: (alpha rate, rate of the flight path's pitch rate, speed rate, kinematic load factor)
    protection_filter_time_constant_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("filter_time_constant_s", "protection_filter_time_constant_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise INDIError(f"{name} must be >= 0 s, got {v!r}")


def saturate_along_direction(surf: Array, du: Array, lo: Array, hi: Array) -> Array:
    """``surf + s du`` with the largest ``s`` in [0, 1] that keeps every entry within
    ``lo..hi`` (B, n): the change keeps its direction, only its magnitude drops."""
    target = surf + du
    with np.errstate(divide="ignore", invalid="ignore"):
        s_hi = np.where(target > hi, (hi - surf) / du, 1.0)
        s_lo = np.where(target < lo, (lo - surf) / du, 1.0)
    s = np.clip(np.minimum(s_hi, s_lo).min(axis=1), 0.0, 1.0)
    return np.clip(surf + s[:, None] * du, lo, hi)


#: the axis each surface (elevator, aileron, rudder) chiefly moves: the row of ``G`` (p, q,
#: r dot) it is paired with when it is pinned at a limit
_SURFACE_AXIS = (1, 0, 2)


def solve_unpinned(g: Array, dv: Array, surf: Array, lo: Array, hi: Array) -> Array:
    """Surface increments (B, 3) for the wanted change of angular acceleration ``dv`` (B, 3)
    through the effectiveness ``g`` (B, 3, 3), with every surface that sits at its position
    limit (``lo``/``hi``) and would be pushed past it held where it is: its own axis
    (elevator: q, aileron: p, rudder: r) is given up, and the other surfaces solve the other
    axes with it held. Without a pinned surface this is ``solve(g, dv)``, exactly. (Scaling the
    whole increment back along its direction, as :func:`saturate_along_direction` does, would
    otherwise freeze every surface while one is pinned: a pitch-limited airframe at full
    nose-up elevator could no longer roll.)"""
    du = np.linalg.solve(g, dv[:, :, None])[:, :, 0]
    tol = 1e-9 * np.maximum(1.0, np.abs(hi - lo))
    pinned = ((surf >= hi - tol) & (du > 0)) | ((surf <= lo + tol) & (du < 0))
    rows = np.flatnonzero(pinned.any(axis=1))
    if rows.size == 0:
        return du
    gp, vp = g[rows].copy(), dv[rows].copy()
    for j, axis in enumerate(_SURFACE_AXIS):
        hit = pinned[rows, j]
        gp[hit, axis, :] = 0.0
        gp[hit, axis, j] = 1.0
        vp[hit, axis] = 0.0
        # the other axes see the pinned surface held: its column drops out of them
        gp[hit, :, j] = np.where(np.arange(3) == axis, gp[hit, :, j], 0.0)
    out = du.copy()
    out[rows] = np.linalg.solve(gp, vp[:, :, None])[:, :, 0]
    return out


def body_velocity(x: Array) -> tuple[Array, Array, Array]:
    """Body-axis velocity components (u, v, w) ft/s of states (B, 13)."""
    vt, al, be = x[:, 0], x[:, 1], x[:, 2]
    return vt * np.cos(al) * np.cos(be), vt * np.sin(be), vt * np.sin(al) * np.cos(be)


def kinematic_load_factor(x: Array, w_body_dot: Array) -> Array:
    """Normal load factor (B,) g from states (B, 13) and the rate of the body-axis vertical
    velocity ``w_body_dot`` (B,) ft/s^2: ``n = -a_z / g``, the specific force along body z,
    ``a_z = w_dot + p v - q u - g cos(theta) cos(phi)`` (Stevens & Lewis, Aircraft Control
    and Simulation, 2nd ed., eq. 2.4-2: the force equations in body axes)."""
    u, v, _ = body_velocity(x)
    p, q = x[:, 6], x[:, 7]
    return (q * u - p * v - w_body_dot) / G_FPS2 + np.cos(x[:, 4]) * np.cos(x[:, 3])


class INDIRateController:
    """Batched INDI rate controller (module docstring) over an identified table.

    ``aircraft`` gives the control limits (and is checked to be one the table was made for,
    and one that can be stepped); ``schedule`` is its :class:`EffectivenessSchedule`
    (:func:`pilotclone.control.identify.load_or_identify`). Called once per
    ``config.rates.command_period_s`` with the sampled states; :attr:`tracked_reference`,
    :attr:`load_factor` (the complementary estimate) and :attr:`angular_acceleration` (the
    filtered measurement) describe the last call.
    """

    def __init__(
        self,
        aircraft: Aircraft,
        schedule: EffectivenessSchedule,
        config: INDIConfig | None = None,
    ) -> None:
        require_steppable(aircraft, "the INDI expert")
        if not isinstance(schedule, EffectivenessSchedule):
            raise INDIError(
                f"schedule must be an EffectivenessSchedule (pilotclone.control.identify), "
                f"got {type(schedule).__name__}"
            )
        if schedule.aircraft != aircraft.name or tuple(schedule.control_units) != tuple(
            aircraft.control_units
        ):
            raise INDIError(
                f"the effectiveness table was identified on {schedule.aircraft!r} "
                f"(controls {', '.join(schedule.control_units)}), not on {aircraft.name!r} "
                f"(controls {', '.join(aircraft.control_units)}): identify this aircraft"
            )
        xcg = getattr(aircraft, "xcg", None)
        if schedule.xcg is not None and xcg is not None and abs(schedule.xcg - xcg) > 1e-12:
            raise INDIError(
                f"the effectiveness table was identified at xcg {schedule.xcg}, the aircraft "
                f"flies at xcg {xcg}: identify it there"
            )
        self.aircraft = aircraft
        self.schedule = schedule
        self.indi = config or INDIConfig()
        #: the NDI expert's configuration (bandwidths, limits, protection, period)
        self.config: NDIConfig = self.indi.rates
        self.limits: ControlLimits = aircraft.control_limits
        self.tracked_reference = np.zeros((0, 3))
        self.load_factor = np.zeros(0)
        self.angular_acceleration = np.zeros((0, 3))
        self.reset(0)

    @property
    def name(self) -> str:
        return "indi"

    def reset(self, batch: int) -> None:
        """Forget the previous samples: the next call starts ``batch`` new flights."""
        self._n = 0
        self._b = batch
        self._x1 = np.zeros((batch, 13))  # states one period ago
        self._u1 = np.zeros((batch, 3))  # surface positions one period ago
        self._w1 = np.zeros(batch)  # velocity vector's pitch rate, half a period ago
        self._d1 = np.zeros((batch, 3))  # alpha, vt, w_body rates, one and a half periods ago
        self._acc = np.zeros((batch, 3))  # filtered angular acceleration
        self._uf = np.zeros((batch, 3))  # filtered synchronised surfaces
        self._aux = np.zeros((batch, 3))  # filtered alpha_dot, w_dot, vt_dot
        self._ncorr = np.zeros(batch)  # filtered kinematic load factor less n_alpha alpha

    def protect(self, x: Array, rate_ref: Array, terms: ProtectionTerms) -> Array:
        """The NDI expert's limiter on the q reference (same function, same parameters)."""
        return NDIRateController.protect(self, x, rate_ref, terms)  # type: ignore[arg-type]

    def _measure(self, x: Array, u: Array, n_alpha: Array) -> tuple[Array, Array, Array, Array]:
        """Update the filtered measurements with the sample (x, surfaces u); return the
        acceleration, the synchronised surfaces, (alpha_dot, w_dot, vt_dot) and the load
        factor (complementary: ``n_alpha alpha`` now plus the low-passed rest of the
        kinematic load factor)."""
        t = self.config.command_period_s
        b = x.shape[0]
        lift = n_alpha * x[:, 1]
        if self._n == 0 or b != self._b:
            if b != self._b:
                self.reset(b)
            self._acc = np.zeros((b, 3))
            self._uf = u.copy()
            self._aux = np.zeros((b, 3))
            self._w1 = x[:, 7].copy()
            self._ncorr = kinematic_load_factor(x, np.zeros(b)) - lift  # steady at the start
        else:
            c = t / (t + self.indi.filter_time_constant_s)
            x1 = self._x1
            acc = (x[:, 6:9] - x1[:, 6:9]) / t
            us = 0.5 * (u + self._u1)
            # rates of alpha, vt and the body vertical velocity half a period ago...
            d = (
                np.stack(
                    [
                        x[:, 1] - x1[:, 1],
                        x[:, 0] - x1[:, 0],
                        body_velocity(x)[2] - body_velocity(x1)[2],
                    ],
                    axis=1,
                )
                / t
            )
            w = 0.5 * (x[:, 7] + x1[:, 7]) - d[:, 0]
            w_dot = (w - self._w1) / t if self._n >= 2 else np.zeros(b)
            # ...extrapolated to now (second order) once two are known: the protection acts on
            # the present state, and at a pull's onset half a period is 0.5 g of load factor
            now = 1.5 * d - 0.5 * self._d1 if self._n >= 2 else d
            aux = np.stack([now[:, 0], w_dot, now[:, 1]], axis=1)
            self._acc += c * (acc - self._acc)
            self._uf += c * (us - self._uf)
            cp = t / (t + self.indi.protection_filter_time_constant_s)
            self._aux += cp * (aux - self._aux)
            rest = kinematic_load_factor(x, now[:, 2]) - lift
            self._ncorr += cp * (rest - self._ncorr)
            self._w1 = w
            self._d1 = d
        self._x1 = x.copy()
        self._u1 = u.copy()
        self._n += 1
        return self._acc, self._uf, self._aux, lift + self._ncorr

    def command(
        self, x: Array, u: Array, rate_ref: Array, speed_ref: Array, throttle_trim: Array
    ) -> Array:
        """Commands (B, 4) for the sampled states ``x`` (B, 13), applied controls ``u``
        (B, 4), reference body rates ``rate_ref`` (B, 3) rad/s, reference speeds ``speed_ref``
        (B,) ft/s and the trim throttle (B,); as :meth:`NDIRateController.command`. Call it
        once per ``command_period_s``."""
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            return self._command(
                np.asarray(x, dtype=np.float64),
                np.asarray(u, dtype=np.float64),
                rate_ref,
                speed_ref,
                throttle_trim,
            )

    def _command(
        self, x: Array, u: Array, rate_ref: Array, speed_ref: Array, throttle_trim: Array
    ) -> Array:
        cfg = self.config
        b = x.shape[0]
        surf = u[:, 1:4]
        n_alpha = self.schedule.n_alpha(x[:, 0], x[:, 11])
        acc, uf, aux, n = self._measure(x, surf, n_alpha)
        self.angular_acceleration = acc.copy()
        alpha_dot, w_dot, vt_dot = aux.T
        g = self.schedule.at(x[:, 0], x[:, 11])
        self.load_factor = n
        rho_rate = -_climb_rate(x) / DENSITY_SCALE_HEIGHT_FT  # d ln(rho) / dt
        terms = ProtectionTerms(
            alpha_dot=alpha_dot,
            w_alpha=np.zeros(b),  # the whole rate of w is measured: w_drift carries it
            w_drift=w_dot,
            n=n,
            n_alpha=n_alpha,
            n_drift=n * (2.0 * vt_dot / x[:, 0] + rho_rate),
        )
        ref = self.protect(x, rate_ref, terms)
        self.tracked_reference = ref
        nu = np.asarray(cfg.bandwidth_rps) * (ref - x[:, 6:9])
        now = acc + np.einsum("bij,bj->bi", g, surf - uf)  # acceleration at today's surfaces
        du = solve_unpinned(g, nu - now, surf, self.limits.low[1:4], self.limits.high[1:4])
        reach = self.limits.rate[1:4] * cfg.command_period_s
        lo = np.maximum(self.limits.low[1:4], surf - reach)
        hi = np.minimum(self.limits.high[1:4], surf + reach)
        cmd = np.empty((b, 4))
        cmd[:, 1:4] = saturate_along_direction(surf, du, lo, hi)
        thr = np.asarray(throttle_trim) + cfg.throttle_gain_per_fps * (
            np.asarray(speed_ref) - x[:, 0]
        )
        cmd[:, 0] = np.clip(thr, self.limits.low[0], self.limits.high[0])
        return np.where(np.isfinite(cmd), cmd, u)


def _climb_rate(x: Array) -> Array:
    """h_dot (B,) ft/s of states (B, 13)."""
    u, v, w = body_velocity(x)
    ph, th = x[:, 3], x[:, 4]
    return u * np.sin(th) - v * np.sin(ph) * np.cos(th) - w * np.cos(ph) * np.cos(th)
