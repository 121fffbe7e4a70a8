"""The native batched F-16 (Stevens & Lewis low-fidelity model, NASA TP-1538 data)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pilotclone.aircraft.base import (
    CONTROL_NAMES,
    CONTROL_UNITS,
    N_CONTROLS,
    N_STATES,
    STATE_NAMES,
    STATE_UNITS,
    Array,
    ControlLimits,
    StateRange,
    TrimPoint,
    as_batch,
)
from pilotclone.aircraft.f16 import data as d
from pilotclone.aircraft.f16 import kernel as k
from pilotclone.aircraft.trim import TrimBounds, solve_trim
from pilotclone.errors import SimulationDivergedError, TrimError

#: Batches at least this large are stepped with one thread per core.
PARALLEL_MIN_BATCH = 64

#: Width of a wind input: the air's body-axis velocity (u_g, v_g, w_g ft/s) and angular
#: velocity (p_g, q_g, r_g rad/s); see :func:`pilotclone.aircraft.f16.kernel.air_relative`.
N_WIND = 6

#: Range of the model's data (tables are extrapolated linearly outside it; trim refuses it).
ALTITUDE_RANGE_FT = (float(d.ENGINE_ALT_FT[0]), float(d.ENGINE_ALT_FT[-1]))
MACH_RANGE = (float(d.ENGINE_MACH[0]), float(d.ENGINE_MACH[-1]))
ALPHA_RANGE_RAD = (math.radians(d.ALPHA_DEG[0]), math.radians(d.ALPHA_DEG[-1]))
BETA_RANGE_RAD = (math.radians(d.BETA_DEG[0]), math.radians(d.BETA_DEG[-1]))


#: :attr:`F16.state_range` (altitude first: the Mach check reads it)
_STATE_RANGE = StateRange(
    bounds={11: ALTITUDE_RANGE_FT, 1: (-math.pi, math.pi), 2: (-math.pi / 2, math.pi / 2)},
    max_mach=MACH_RANGE[1],
)


def _wind(gust: Array, b: int) -> Array:
    """``gust`` checked as a (B, 6) C-contiguous float64 array of finite values."""
    g = as_batch("gust", gust, N_WIND)
    if g.shape[0] != b:
        raise ValueError(f"gust must have shape ({b}, {N_WIND}), got {g.shape}")
    return g


def air_data(speed_fps: Array, altitude_ft: Array) -> tuple[Array, Array]:
    """Mach number and dynamic pressure (lbf/ft^2) of Stevens & Lewis' subroutine ADC
    (:func:`pilotclone.aircraft.f16.kernel.atmosphere`), arrays of the broadcast shape (two
    floats for two Python floats: a per-frame check calls it so)."""
    if type(speed_fps) is float and type(altitude_ft) is float:
        return k.atmosphere(speed_fps, altitude_ft)
    vt, h = np.broadcast_arrays(np.asarray(speed_fps, float), np.asarray(altitude_ft, float))
    mach, qbar = np.empty(vt.size), np.empty(vt.size)
    k.atmosphere_batch(
        np.ascontiguousarray(vt.ravel()), np.ascontiguousarray(h.ravel()), mach, qbar
    )
    return mach.reshape(vt.shape), qbar.reshape(vt.shape)


class F16:
    """Batched F-16: ``derivatives`` for the model-based controller, ``step`` for simulation.

    Parameters
    ----------
    xcg:
        Centre-of-gravity position as a fraction of the mean chord (reference 0.35).
    actuator_time_constant_s:
        First-order servo lag of the three surfaces (default 1/20.2 s).
    """

    name = "f16"
    state_names = STATE_NAMES
    state_units = STATE_UNITS
    control_names = CONTROL_NAMES
    control_units = CONTROL_UNITS

    def __init__(
        self,
        *,
        xcg: float = d.XCG_REF,
        actuator_time_constant_s: float = d.ACTUATOR_TIME_CONSTANT_S,
    ) -> None:
        if not (isinstance(xcg, int | float) and 0.0 < xcg < 1.0):
            raise ValueError(f"xcg must be a fraction of the chord in (0, 1), got {xcg!r}")
        if not actuator_time_constant_s > 0.0:
            raise ValueError(
                f"actuator_time_constant_s must be > 0, got {actuator_time_constant_s}"
            )
        self.xcg = float(xcg)
        self.actuator_time_constant_s = float(actuator_time_constant_s)
        self.control_limits = ControlLimits(
            low=np.array([0.0, -d.ELEVATOR_LIMIT_DEG, -d.AILERON_LIMIT_DEG, -d.RUDDER_LIMIT_DEG]),
            high=np.array([1.0, d.ELEVATOR_LIMIT_DEG, d.AILERON_LIMIT_DEG, d.RUDDER_LIMIT_DEG]),
            rate=np.array([np.inf, d.ELEVATOR_RATE_DPS, d.AILERON_RATE_DPS, d.RUDDER_RATE_DPS]),
        )
        self._lo = np.ascontiguousarray(self.control_limits.low)
        self._hi = np.ascontiguousarray(self.control_limits.high)
        self._rate = np.ascontiguousarray(self.control_limits.rate)
        self._x: Array | None = None
        self._act: Array | None = None
        self._nz: Array | None = None

    def __repr__(self) -> str:
        return f"F16(xcg={self.xcg})"

    # --- model ------------------------------------------------------------------------------
    def derivatives(self, x: Array, u: Array, gust: Array | None = None) -> Array:
        """State derivative ``xdot`` (B, 13) of states ``x`` (B, 13) under controls ``u`` (B, 4).

        Controls are taken as the surface positions (no actuator dynamics, no clipping), as in
        the textbook's subroutine F. ``gust`` (B, 6), if given, is the air's body-axis velocity
        and angular velocity (:data:`N_WIND`): the states stay inertial, the aerodynamics see
        the air-relative velocity and rates; ``None`` or zeros is still air.
        """
        xd, _ = self.derivatives_and_load_factor(x, u, gust)
        return xd

    def derivatives_and_load_factor(
        self, x: Array, u: Array, gust: Array | None = None
    ) -> tuple[Array, Array]:
        """:meth:`derivatives` plus the normal load factor (B,) in g (+1 in level flight)."""
        x = as_batch("x", x, N_STATES)
        u = as_batch("u", u, N_CONTROLS)
        if x.shape[0] != u.shape[0]:
            raise ValueError(f"x and u must have the same batch size, got {x.shape} and {u.shape}")
        out = np.empty_like(x)
        nz = np.empty(x.shape[0])
        if gust is None:
            k.xdot_batch(x, u, self.xcg, out, nz)
        else:
            k.xdot_batch_wind(x, u, self.xcg, out, nz, _wind(gust, x.shape[0]))
        return out, nz

    # --- simulation -------------------------------------------------------------------------
    def reset(self, x0: Array, u0: Array | None = None) -> Array:
        """Set the batch to states ``x0`` (B, 13) with the controls (throttle and actuator
        positions) at ``u0`` (B, 4; default all zero, clipped to the limits). Returns a copy of
        the states."""
        x0 = as_batch("x0", x0, N_STATES)
        if u0 is None:
            u0 = np.zeros((x0.shape[0], N_CONTROLS))
        u0 = as_batch("u0", u0, N_CONTROLS)
        if u0.shape[0] != x0.shape[0]:
            raise ValueError(f"u0 must have shape ({x0.shape[0]}, 4), got {u0.shape}")
        self._x = x0.copy()
        self._act = self.control_limits.clip(u0)
        self._nz = self.derivatives_and_load_factor(self._x, self._act)[1]
        return self._x.copy()

    @property
    def batch_size(self) -> int:
        return 0 if self._x is None else self._x.shape[0]

    @property
    def state(self) -> Array:
        """Current states (B, 13); a read-only view."""
        x = self._require()
        v = x.view()
        v.setflags(write=False)
        return v

    @property
    def controls(self) -> Array:
        """Applied controls (B, 4): throttle and the actuator positions, deg."""
        self._require()
        v = self._act.view()
        v.setflags(write=False)
        return v

    @property
    def load_factor(self) -> Array:
        """Normal load factor (B,) in g at the current state."""
        self._require()
        return self._nz.copy()

    def step(self, commands: Array, dt: float, gust: Array | None = None) -> Array:
        """Advance the batch by ``dt`` s with fixed-step RK4 through the actuators.

        ``commands`` (B, 4): throttle 0..1 and surface commands in deg; commands beyond the
        position limits are clipped, surface motion is rate limited. ``gust`` (B, 6), if given,
        is the wind over the step (see :meth:`derivatives`). Returns the new states
        (a read-only view, valid until the next step). Raises
        :class:`~pilotclone.errors.SimulationDivergedError` naming the batch rows whose state
        became non-finite.
        """
        x = self._require()
        cmd = np.asarray(commands, dtype=np.float64)
        if cmd.shape != (x.shape[0], N_CONTROLS):
            cmd = as_batch("commands", cmd, N_CONTROLS, finite=False)
            if cmd.shape[0] != x.shape[0]:
                raise ValueError(f"commands must have shape ({x.shape[0]}, 4), got {cmd.shape}")
        if not cmd.flags.c_contiguous:
            cmd = np.ascontiguousarray(cmd)
        if not dt > 0.0:
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        x_new = np.empty_like(x)
        act_new = np.empty_like(self._act)
        args = (
            x,
            self._act,
            cmd,
            float(dt),
            self.xcg,
            self._lo,
            self._hi,
            self._rate,
            1.0 / self.actuator_time_constant_s,
            x_new,
            act_new,
            self._nz,
        )
        parallel = x.shape[0] >= PARALLEL_MIN_BATCH
        if gust is None:
            (k.rk4_batch_parallel if parallel else k.rk4_batch_serial)(*args)
        else:
            kern = k.rk4_batch_parallel_wind if parallel else k.rk4_batch_serial_wind
            kern(*args, _wind(gust, x.shape[0]))
        # the cheap whole-batch test first (not a sum: a departed row's inf - inf would warn)
        if not np.isfinite(x_new).all():
            bad = np.flatnonzero(~np.isfinite(x_new).all(axis=1))
            raise SimulationDivergedError(
                f"F-16 simulation diverged: non-finite state in batch rows "
                f"{bad[:10].tolist()} (last finite states kept; check commands and dt={dt})",
                rows=bad.tolist(),
            )
        self._x, self._act = x_new, act_new
        v = x_new.view()
        v.setflags(write=False)
        return v

    def _require(self) -> Array:
        if self._x is None:
            raise RuntimeError("F16: call reset(x0) before stepping or reading the state")
        return self._x

    # --- trim -------------------------------------------------------------------------------
    def engine_power(self, throttle: Array) -> Array:
        """Equilibrium engine power (percent) for throttle settings (TGEAR)."""
        t = np.asarray(throttle, dtype=np.float64)
        return np.where(
            t <= d.TGEAR_BREAK, d.TGEAR_LOW_SLOPE * t, d.TGEAR_HIGH_SLOPE * t - d.TGEAR_HIGH_OFFSET
        )

    def air_data(self, speed_fps: Array, altitude_ft: Array) -> tuple[Array, Array]:
        """Mach number and dynamic pressure (lbf/ft^2), arrays of the broadcast shape."""
        return air_data(speed_fps, altitude_ft)

    @property
    def state_range(self) -> StateRange:
        """The states the model is defined for: the altitude and Mach number of its engine
        and atmosphere data (Stevens & Lewis, Appendix A: 0..50,000 ft, Mach 0..1), alpha
        and beta within their definitions (-180..180 deg, -90..90 deg). The aerodynamic
        tables (alpha -10..45 deg, beta -30..30 deg) are extrapolated beyond their range,
        as :meth:`step` does (docs/wire-format.md says why the server follows it)."""
        return _STATE_RANGE

    def check_trim_request(self, speed_fps: float, altitude_ft: float) -> None:
        """Raise :class:`TrimError` naming the valid range if the point is outside the data."""
        lo, hi = ALTITUDE_RANGE_FT
        if not (math.isfinite(altitude_ft) and lo <= altitude_ft <= hi):
            raise TrimError(
                f"cannot trim {self.name} at altitude {altitude_ft:g} ft: outside the engine data "
                f"range {lo:g}..{hi:g} ft"
            )
        if not (math.isfinite(speed_fps) and speed_fps > 0.0):
            raise TrimError(f"cannot trim {self.name} at speed {speed_fps:g} ft/s: must be > 0")
        m = k.atmosphere(speed_fps, altitude_ft)[0]
        if m > MACH_RANGE[1]:
            raise TrimError(
                f"cannot trim {self.name} at {speed_fps:g} ft/s, {altitude_ft:g} ft: Mach {m:.3f} "
                f"is outside the data range {MACH_RANGE[0]:g}..{MACH_RANGE[1]:g}"
            )

    def trim(
        self,
        speed_fps: float,
        altitude_ft: float,
        *,
        gamma_rad: float = 0.0,
        turn_rate_rps: float = 0.0,
        pullup_rate_rps: float = 0.0,
        tol: float = 1e-12,
    ) -> TrimPoint:
        """Steady flight at ``speed_fps`` and ``altitude_ft``: wings level by default, or with a
        flight-path angle, a coordinated turn rate (psi_dot) or a pull-up rate (q).

        Raises :class:`TrimError` outside the data range or when the cost stays above ``tol``.
        """
        return self.trim_batch(
            [speed_fps],
            [altitude_ft],
            gamma_rad=gamma_rad,
            turn_rate_rps=turn_rate_rps,
            pullup_rate_rps=pullup_rate_rps,
            tol=tol,
        )[0]

    def trim_grid(
        self, speeds_fps: Sequence[float], altitudes_ft: Sequence[float], **kwargs: float
    ) -> list[TrimPoint]:
        """Trim every (speed, altitude) pair of the grid, speed-major order, in one batch."""
        s, a = np.meshgrid(
            np.asarray(speeds_fps, float), np.asarray(altitudes_ft, float), indexing="ij"
        )
        return self.trim_batch(s.ravel(), a.ravel(), **kwargs)

    def trim_batch(
        self,
        speeds_fps: Sequence[float],
        altitudes_ft: Sequence[float],
        *,
        gamma_rad: float = 0.0,
        turn_rate_rps: float = 0.0,
        pullup_rate_rps: float = 0.0,
        tol: float = 1e-12,
        strict: bool = True,
        errors: list[tuple[int, str]] | None = None,
    ) -> list[TrimPoint | None]:
        """Trim N points together. With ``strict`` (default) the first point that cannot be
        trimmed (outside the data range, or not converging) raises :class:`TrimError`;
        otherwise such points are returned as ``None`` and ``(index, reason)`` is appended to
        ``errors`` when a list is given."""
        vt_all = np.asarray(speeds_fps, dtype=np.float64).ravel()
        h_all = np.asarray(altitudes_ft, dtype=np.float64).ravel()
        if vt_all.shape != h_all.shape or vt_all.size == 0:
            raise ValueError(
                f"speeds and altitudes must be equal-length, got {vt_all.shape}, {h_all.shape}"
            )
        result: list[TrimPoint | None] = [None] * vt_all.size

        def fail(i: int, msg: str) -> None:
            if strict:
                raise TrimError(msg)
            if errors is not None:
                errors.append((i, msg))

        valid = []
        for i, (a, b) in enumerate(zip(vt_all, h_all)):
            try:
                self.check_trim_request(float(a), float(b))
                valid.append(i)
            except TrimError as e:
                fail(i, str(e))
        if not valid:
            return result
        idx = np.array(valid)
        vt, h = vt_all[idx], h_all[idx]
        n = vt.size
        full = np.full(n, 1.0)
        # initial guess: lift balance for alpha with CL_alpha ~ 0.063/deg, mid throttle
        _, qbar = self.air_data(vt, h)
        alpha0 = np.clip((d.WEIGHT_LB / (qbar * d.S_FT2) - 0.1) / (0.063 * 57.3), -0.1, 0.6)
        z0 = np.stack([0.3 * full, 0 * full, alpha0, 0 * full, 0 * full, 0 * full], axis=1)
        lim = self.control_limits
        a_lo, a_hi = ALPHA_RANGE_RAD
        b_lo, b_hi = BETA_RANGE_RAD
        bounds = TrimBounds(
            low=np.array([0.0, lim.low[1], a_lo, lim.low[2], lim.low[3], b_lo]),
            high=np.array([1.0, lim.high[1], a_hi, lim.high[2], lim.high[3], b_hi]),
        )
        sol = solve_trim(
            self.derivatives,
            self.engine_power,
            vt=vt,
            h=h,
            gamma=gamma_rad * full,
            turn_rate=turn_rate_rps * full,
            pullup_rate=pullup_rate_rps * full,
            z0=z0,
            bounds=bounds,
            tol=tol,
        )
        names = ("throttle", "elevator", "alpha", "aileron", "rudder", "beta")
        for i in range(n):
            if not sol.cost[i] < tol:
                pinned = [names[j] for j in np.flatnonzero(sol.at_bound[i])]
                why = f"; at its limit: {', '.join(pinned)}" if pinned else ""
                msg = (
                    f"trim of {self.name} at {vt[i]:g} ft/s, {h[i]:g} ft (gamma {gamma_rad:g} "
                    f"rad, turn rate {turn_rate_rps:g} rad/s, pull-up {pullup_rate_rps:g} rad/s) "
                    f"did not converge: residual {sol.cost[i]:.3e} > tolerance {tol:.1e}{why}"
                )
                fail(int(idx[i]), msg)
                continue
            result[int(idx[i])] = TrimPoint(
                aircraft=self.name,
                speed_fps=float(vt[i]),
                altitude_ft=float(h[i]),
                state=sol.states[i],
                controls=sol.controls[i],
                residual=float(sol.cost[i]),
                gamma_rad=gamma_rad,
                turn_rate_rps=turn_rate_rps,
                pullup_rate_rps=pullup_rate_rps,
                xcg=self.xcg,
                iterations=sol.iterations,
            )
        return result
