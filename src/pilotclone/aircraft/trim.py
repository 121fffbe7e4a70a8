"""Batched steady-flight trim (Stevens & Lewis Sec. 3.6).

Unknowns per point: throttle, elevator, alpha, aileron, rudder, beta. The remaining states
follow from the flight condition through the textbook's constraint equations:

* rate-of-climb constraint (eq. 3.6-3): theta from alpha, beta, phi and the flight-path angle;
* coordinated-turn constraint (eq. 3.6-5): phi from the turn rate, alpha, beta and gamma; body
  rates ``(p, q, r) = psi_dot (-sin theta, sin phi cos theta, cos phi cos theta)``;
* pull-up: ``q`` equals the pull-up rate, wings level.

The residual is the six derivatives ``(vt, alpha, beta, p, q, r)_dot``; the reported cost is
the textbook's ``vt_dot^2 + 100 (alpha_dot^2 + beta_dot^2) + 10 (p_dot^2 + q_dot^2 + r_dot^2)``.
All points are solved together by a damped Gauss-Newton (Levenberg-Marquardt) iteration with a
finite-difference Jacobian: one derivative call per iteration evaluates every point and every
perturbation at once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pilotclone.aircraft.base import N_STATES, Array
from pilotclone.errors import TrimError

G_FPS2 = 32.17  # Stevens & Lewis' gravity constant, as in the F-16 model data

_WEIGHTS = np.sqrt(np.array([1.0, 100.0, 100.0, 10.0, 10.0, 10.0]))
_RESID_IDX = np.array([0, 1, 2, 6, 7, 8])
_FD_STEP = np.array([1e-7, 1e-5, 1e-8, 1e-5, 1e-5, 1e-8])


@dataclass(frozen=True)
class TrimBounds:
    """Box on the six unknowns: throttle, elevator deg, alpha rad, aileron deg, rudder deg,
    beta rad."""

    low: Array
    high: Array


@dataclass(frozen=True)
class TrimSolution:
    """Raw batched result: states (N, 13), controls (N, 4), cost (N,), iterations run."""

    states: Array
    controls: Array
    cost: Array
    iterations: int
    at_bound: np.ndarray  # (N, 6) bool: unknown pinned to its bound at the end


def constrained_state(
    z: Array,
    vt: Array,
    h: Array,
    gamma: Array,
    turn_rate: Array,
    pullup_rate: Array,
    power: Array,
) -> Array:
    """States (N, 13) from unknowns ``z`` (N, 6) and the flight condition (each (N,))."""
    alpha, beta = z[:, 2], z[:, 5]
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    sg = np.sin(gamma)
    # coordinated turn (Stevens & Lewis eq. 3.6-5); G = 0 gives phi = 0
    gg = turn_rate * vt / G_FPS2
    a = 1.0 - gg * np.tan(alpha) * sb
    b = sg / cb
    c = 1.0 + gg**2 * cb**2
    num = (a - b**2) + b * np.tan(alpha) * np.sqrt(np.maximum(c * (1.0 - b**2) + gg**2 * sb**2, 0))
    den = a**2 - b**2 * (1.0 + c * np.tan(alpha) ** 2)
    phi = np.arctan(gg * (cb / ca) * num / den)
    # rate-of-climb constraint (eq. 3.6-3)
    a2 = ca * cb
    b2 = np.sin(phi) * sb + np.cos(phi) * sa * cb
    theta = np.arctan2(
        a2 * b2 + sg * np.sqrt(np.maximum(a2**2 - sg**2 + b2**2, 0.0)), a2**2 - sg**2
    )
    x = np.zeros((z.shape[0], N_STATES))
    x[:, 0] = vt
    x[:, 1] = alpha
    x[:, 2] = beta
    x[:, 3] = phi
    x[:, 4] = theta
    x[:, 6] = -turn_rate * np.sin(theta)
    x[:, 7] = turn_rate * np.sin(phi) * np.cos(theta) + pullup_rate
    x[:, 8] = turn_rate * np.cos(phi) * np.cos(theta)
    x[:, 11] = h
    x[:, 12] = power
    return x


#: The largest turn or pull-up rate a trim request may ask for (rad/s, 180 deg/s): a bound on
#: the request, not an aircraft's limit (a point asking near it simply does not trim); beyond
#: it the solver's residuals overflow instead of reporting that the point does not trim.
MAX_TRIM_RATE_RPS = math.pi


def check_flight_condition(gamma: Array, turn_rate: Array, pullup_rate: Array) -> None:
    """:class:`~pilotclone.errors.TrimError` unless every flight-path angle (rad) lies strictly
    within -90..90 deg and every turn and pull-up rate (rad/s) within
    +-:data:`MAX_TRIM_RATE_RPS`."""
    for name, v in (("turn rate", turn_rate), ("pull-up rate", pullup_rate)):
        v = np.asarray(v, dtype=np.float64)
        bad = ~(np.abs(v) <= MAX_TRIM_RATE_RPS)
        if bad.any():
            raise TrimError(
                f"cannot trim at a {name} of {np.degrees(v[bad].ravel()[0]):g} deg/s: valid "
                f"-{np.degrees(MAX_TRIM_RATE_RPS):g}..{np.degrees(MAX_TRIM_RATE_RPS):g} deg/s"
            )
    g = np.asarray(gamma, dtype=np.float64)
    bad = ~(np.abs(g) < np.pi / 2)
    if bad.any():
        raise TrimError(
            f"cannot trim at a flight-path angle of {np.degrees(g[bad].ravel()[0]):g} deg: it "
            "must lie strictly between -90 and 90 deg"
        )


def solve_trim(
    derivatives: Callable[[Array, Array], Array],
    engine_power: Callable[[Array], Array],
    *,
    vt: Array,
    h: Array,
    gamma: Array,
    turn_rate: Array,
    pullup_rate: Array,
    z0: Array,
    bounds: TrimBounds,
    tol: float,
    max_iter: int = 100,
) -> TrimSolution:
    """Solve all N trim problems together. ``derivatives`` takes (M, 13), (M, 4) -> (M, 13);
    ``engine_power`` maps throttle (M,) to the equilibrium engine state. A flight condition
    that no steady flight has (a flight-path angle outside -90..90 deg, a non-finite turn or
    pull-up rate) is a :class:`~pilotclone.errors.TrimError` naming it."""
    check_flight_condition(gamma, turn_rate, pullup_rate)
    n = vt.shape[0]
    z = np.clip(np.array(z0, dtype=np.float64), bounds.low, bounds.high)
    lam = np.full(n, 1e-3)

    def residual(zz: Array, rep: int) -> Array:
        cond = [np.repeat(v, rep) for v in (vt, h, gamma, turn_rate, pullup_rate)]
        x = constrained_state(zz, *cond, engine_power(zz[:, 0]))
        u = np.stack([zz[:, 0], zz[:, 1], zz[:, 3], zz[:, 4]], axis=1)
        return derivatives(x, u)[:, _RESID_IDX] * _WEIGHTS

    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        # points and their 6 forward perturbations in one call: rows [i*7 + k]
        zz = np.repeat(z, 7, axis=0).reshape(n, 7, 6)
        for k in range(6):
            zz[:, k + 1, k] += _FD_STEP[k]
        rr = residual(zz.reshape(n * 7, 6), 7).reshape(n, 7, 6)
        r = rr[:, 0]
        cost = np.sum(r**2, axis=1)
        if np.all(cost < tol):
            break
        jac = np.transpose((rr[:, 1:] - r[:, None, :]) / _FD_STEP[None, :, None], (0, 2, 1))
        jtj = np.einsum("nij,nik->njk", jac, jac)
        jtr = np.einsum("nij,ni->nj", jac, r)
        diag = np.einsum("nii->ni", jtj)
        # Levenberg-Marquardt: try the step, shrink lambda where it lowered the cost
        a = jtj + (lam[:, None] * np.maximum(diag, 1e-12))[:, :, None] * np.eye(6)[None]
        step = -np.linalg.solve(a, jtr[:, :, None])[:, :, 0]
        z_new = np.clip(z + step, bounds.low, bounds.high)
        cost_new = np.sum(residual(z_new, 1) ** 2, axis=1)
        ok = (cost_new < cost) & np.isfinite(cost_new)
        z = np.where(ok[:, None], z_new, z)
        lam = np.where(ok, np.maximum(lam * 0.1, 1e-12), np.minimum(lam * 10.0, 1e8))
    r = residual(z, 1)
    cost = np.sum(r**2, axis=1)
    cond = (vt, h, gamma, turn_rate, pullup_rate)
    states = constrained_state(z, *cond, engine_power(z[:, 0]))
    controls = np.stack([z[:, 0], z[:, 1], z[:, 3], z[:, 4]], axis=1)
    span = bounds.high - bounds.low
    at_bound = (z <= bounds.low + 1e-9 * span) | (z >= bounds.high - 1e-9 * span)
    return TrimSolution(states, controls, cost, it, at_bound)
