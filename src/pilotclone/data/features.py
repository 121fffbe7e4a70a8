"""Feature sets the learned pilot sees, computed the same way offline and online.

``thesis18`` is the thesis' training vector (its Sec. 3.1.2):
``[Vt, alpha, beta, phi, theta, psi, P, Q, R, pn, pe, pd, an, dT, d_ele, d_ail, d_rud, t]``.
Because the simulation reports phi and psi wrapped to (-pi, pi], they are made continuous
along each run (unwrapped), as an Euler-angle integrator would report them.

``invariant20`` is invariant to where the maneuver starts: sin/cos of phi, heading relative
to the initial heading (sin/cos), position relative to the start in the initial-heading frame
(forward, right) and altitude change:
``[Vt, alpha, beta, sin phi, cos phi, theta, sin dpsi, cos dpsi, P, Q, R, x_fwd, x_right, dh,
an, dT, d_ele, d_ail, d_rud, t]``.

Controls enter normalised (throttle 0..1, surfaces -1..1 of their limits) as applied.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.base import Array
from pilotclone.errors import UnknownNameError

FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "thesis18": (
        "vt_fps",
        "alpha_rad",
        "beta_rad",
        "phi_rad",
        "theta_rad",
        "psi_rad",
        "p_rps",
        "q_rps",
        "r_rps",
        "pn_ft",
        "pe_ft",
        "pd_ft",
        "an_g",
        "throttle",
        "elevator",
        "aileron",
        "rudder",
        "time_s",
    ),
    "invariant20": (
        "vt_fps",
        "alpha_rad",
        "beta_rad",
        "sin_phi",
        "cos_phi",
        "theta_rad",
        "sin_dpsi",
        "cos_dpsi",
        "p_rps",
        "q_rps",
        "r_rps",
        "x_fwd_ft",
        "x_right_ft",
        "dh_ft",
        "an_g",
        "throttle",
        "elevator",
        "aileron",
        "rudder",
        "time_s",
    ),
}


def feature_names(name: str) -> tuple[str, ...]:
    if name not in FEATURE_SETS:
        raise UnknownNameError("feature set", name, list(FEATURE_SETS))
    return FEATURE_SETS[name]


def compute_features(
    name: str,
    states: Array,
    controls_norm: Array,
    load_factor: Array,
    time_s: Array,
    start_state: Array,
) -> Array:
    """Features (..., F) from states (..., 13) whose phi and psi are already continuous,
    normalised applied controls (..., 4), load factor (...), time (...), and each run's start
    state broadcastable to states (..., 13)."""
    feature_names(name)
    x = np.asarray(states, dtype=np.float64)
    u = np.asarray(controls_norm, dtype=np.float64)
    an = np.asarray(load_factor, dtype=np.float64)[..., None]
    t = np.broadcast_to(np.asarray(time_s, dtype=np.float64), an.shape[:-1])[..., None]
    if name == "thesis18":
        return np.concatenate([x[..., :11], -x[..., 11:12], an, u, t], axis=-1)
    x0 = np.asarray(start_state, dtype=np.float64)
    dpsi = x[..., 5] - x0[..., 5]
    dn, de = x[..., 9] - x0[..., 9], x[..., 10] - x0[..., 10]
    c0, s0 = np.cos(x0[..., 5]), np.sin(x0[..., 5])
    cols = [
        x[..., 0],
        x[..., 1],
        x[..., 2],
        np.sin(x[..., 3]),
        np.cos(x[..., 3]),
        x[..., 4],
        np.sin(dpsi),
        np.cos(dpsi),
        x[..., 6],
        x[..., 7],
        x[..., 8],
        c0 * dn + s0 * de,
        -s0 * dn + c0 * de,
        x[..., 11] - x0[..., 11],
    ]
    return np.concatenate([np.stack(cols, axis=-1), an, u, t], axis=-1)


def continuous_angle(previous: Array, wrapped: Array) -> Array:
    """Continue ``previous`` (continuous) by the wrapped step to ``wrapped``: the online
    equivalent of ``np.unwrap`` along time."""
    return previous + (np.remainder(wrapped - previous + np.pi, 2.0 * np.pi) - np.pi)
