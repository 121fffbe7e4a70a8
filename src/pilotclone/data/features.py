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

``dcm24`` is ``invariant20`` with the attitude given as a rotation matrix instead of Euler
angles, so that it stays continuous through the vertical. The Split-S dives through
theta = -90 deg, where 3-2-1 Euler angles are singular: phi and psi swing by 180 deg within a
fraction of a second while the attitude itself hardly moves, so in ``thesis18`` (phi, psi
unwrapped) and ``invariant20`` (sin/cos phi, sin/cos dpsi) two nearly identical attitudes look
180 deg apart exactly where the maneuver needs precise control. ``dcm24`` instead carries the
nine entries of the direction-cosine matrix from body axes to the local-level frame of the
start heading, ``C = R_z(-psi0) R_body = R_z(psi - psi0) R_y(theta) R_x(phi)``::

    dcm_fx dcm_fy dcm_fz     rows: the start-heading frame's forward, right, down axes
    dcm_rx dcm_ry dcm_rz     columns: the body x, y, z axes
    dcm_dx dcm_dy dcm_dz

so column ``x`` is the nose direction in the start-heading frame and row ``d`` is gravity's
direction in body axes, ``(-sin theta, sin phi cos theta, cos phi cos theta)``. A rotation
matrix is a smooth function on the rotation group: between two attitudes a rotation angle
``a`` apart every entry changes by at most ``2 sin(a/2) <= a`` (the spectral norm of
``C1 - C2``), whatever the Euler angles do. The matrix is computed from sin/cos of the Euler
angles the state carries, so it does not matter whether phi and psi are wrapped or unwrapped.
The vector is
``[Vt, alpha, beta, dcm_fx .. dcm_dz, P, Q, R, x_fwd, x_right, dh, an, dT, d_ele, d_ail,
d_rud, t]``.

``dcm20`` is ``dcm24`` without the applied controls (states only). A pilot that sees its own
previous commands can lower its imitation loss by copying them — the expert's command moves
at most a surface's rate limit per sample, so the last command predicts the next one well —
and learn little of the feedback from the aircraft's state that the expert uses (the
"copycat" failure of behaviour cloning with action history). Measured on a ``dcm24``
Limit-DAgger pilot along expert flights: the elevator command's largest sensitivity (summed
over the window, per unit of scaled feature) is to the past elevator (0.91), with the pitch
rate not among its eight largest inputs, and the aileron's is to the past aileron (0.31),
the roll rate not among its eight largest. ``dcm20`` leaves only the states (and time):
``[Vt, alpha, beta, dcm_fx .. dcm_dz, P, Q, R, x_fwd, x_right, dh, an, t]``.

``dcm21`` is ``dcm20`` with the flight Mach number after ``an``. None of the other sets
carries the absolute altitude (``dh`` is the change from the start), so a pilot cannot tell
the same true airspeed at 10,000 ft from 20,000 ft, where the speed of sound differs by 4 %.
An airframe whose pitch stiffness changes with Mach (JSBSim's F-16: ``Cma_M`` in its pitch
moment, docs/transfer.md) needs another elevator per g at the same airspeed at another
altitude. The Mach number is computed from the true airspeed and the altitude with the
Stevens & Lewis air-data model (:func:`mach_number`).

Controls enter normalised (throttle 0..1, surfaces -1..1 of their limits) as applied.

Scaling: the learned pilot sees every feature min-max scaled to [0, 1] by a ``MinMaxScaler``
(``data/windows.py``) whose per-feature ``low``/``high`` are stored in the checkpoint and used
as they are by the runtime. ``MinMaxScaler.fit(features)`` fits ``low``/``high`` of every
feature on the training runs; that is what behaviour cloning (``learn/bc.py``) does for all
three sets, the DCM entries included. ``MinMaxScaler.fit(features, fixed=scaler_ranges(name))``
instead keeps the natural range of the features that have one (:data:`FIXED_RANGES`: the DCM
entries, [-1, 1]) and fits the others; the checkpoint then carries those ranges. Fitted, the
DCM entries of the ``thesis56`` demonstrations span 0.50 (``dcm_fy``) to 2.0, a gain of at
most 4 over the fixed range, but what a direction cosine spans depends on the data: one that
barely moves in the demonstrations (a lateral component of a maneuver flown in the vertical
plane) would get a large gain and a learned pilot's small lateral deviation would reach the
network far outside [0, 1], and a growing dataset (DAgger) moves the scaling of every entry.
The fixed range maps every attitude into [0, 1] whatever the data.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.attitude import euler_to_dcm
from pilotclone.aircraft.base import Array
from pilotclone.errors import UnknownNameError

#: Direction-cosine entries ``dcm_<level axis><body axis>``: level axes f(orward), r(ight),
#: d(own) of the start-heading frame; body axes x, y, z.
DCM_NAMES: tuple[str, ...] = tuple(f"dcm_{a}{b}" for a in "frd" for b in "xyz")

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
    "dcm24": (
        "vt_fps",
        "alpha_rad",
        "beta_rad",
        *DCM_NAMES,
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
FEATURE_SETS["dcm20"] = tuple(
    f for f in FEATURE_SETS["dcm24"] if f not in ("throttle", "elevator", "aileron", "rudder")
)
FEATURE_SETS["dcm21"] = (*FEATURE_SETS["dcm20"][:-1], "mach", "time_s")

#: Natural [low, high] of features whose scaling is fixed rather than fitted on training data.
FIXED_RANGES: dict[str, tuple[float, float]] = {n: (-1.0, 1.0) for n in DCM_NAMES}


def feature_names(name: str) -> tuple[str, ...]:
    if name not in FEATURE_SETS:
        raise UnknownNameError("feature set", name, list(FEATURE_SETS))
    return FEATURE_SETS[name]


def attitude_dcm(phi: Array, theta: Array, psi: Array) -> Array:
    """Direction-cosine matrices (..., 3, 3) from body axes to the local-level (north, east,
    down) frame of heading ``psi``: ``R_z(psi) R_y(theta) R_x(phi)``; row i, column j is the
    component along level axis i of body axis j. Pass ``psi - psi0`` for the frame of heading
    ``psi0``. Continuous in the attitude for any Euler angles, wrapped or not."""
    return euler_to_dcm(phi, theta, psi)


def mach_number(vt_fps: Array, altitude_ft: Array) -> Array:
    """Flight Mach number at true airspeed ``vt_fps`` and altitude ``altitude_ft`` (any
    broadcastable shapes): the air data of Stevens & Lewis' subroutine ADC (*Aircraft Control
    and Simulation*, Appendix A), which the native F-16 flies with
    (:func:`pilotclone.aircraft.f16.model.air_data`)."""
    from pilotclone.aircraft.f16.model import air_data

    return air_data(vt_fps, altitude_ft)[0]


def scaler_ranges(name: str) -> tuple[Array, Array]:
    """Per-feature fixed ``(low, high)`` of feature set ``name`` (F,) each: the
    :data:`FIXED_RANGES` entry where a feature has one, NaN where it is to be fitted."""
    lo = np.array([FIXED_RANGES.get(f, (np.nan, np.nan))[0] for f in feature_names(name)])
    hi = np.array([FIXED_RANGES.get(f, (np.nan, np.nan))[1] for f in feature_names(name)])
    return lo, hi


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
    pos = [c0 * dn + s0 * de, -s0 * dn + c0 * de, x[..., 11] - x0[..., 11]]
    if name in ("dcm24", "dcm20", "dcm21"):
        dcm = attitude_dcm(x[..., 3], x[..., 4], dpsi).reshape(*dpsi.shape, 9)
        head = np.stack([x[..., 0], x[..., 1], x[..., 2]], axis=-1)
        tail = np.stack([x[..., 6], x[..., 7], x[..., 8], *pos], axis=-1)
        if name == "dcm20":
            return np.concatenate([head, dcm, tail, an, t], axis=-1)
        if name == "dcm21":
            mach = mach_number(x[..., 0], x[..., 11])[..., None]
            return np.concatenate([head, dcm, tail, an, mach, t], axis=-1)
        return np.concatenate([head, dcm, tail, an, u, t], axis=-1)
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
        *pos,
    ]
    return np.concatenate([np.stack(cols, axis=-1), an, u, t], axis=-1)


def continuous_angle(previous: Array, wrapped: Array) -> Array:
    """Continue ``previous`` (continuous) by the wrapped step to ``wrapped``: the online
    equivalent of ``np.unwrap`` along time."""
    return previous + (np.remainder(wrapped - previous + np.pi, 2.0 * np.pi) - np.pi)
