"""Kinematic flight paths for verdict tests: the velocity frame turns as told, the body follows.

A path is a list of segments ``(duration_s, axis, rate_dps)``: the wind (velocity) frame
rotates at ``rate_dps`` about ``axis`` (3,) given in the wind frame itself (x along the
velocity, y right wing, z down in level flight), one segment after the other; a rate of 0 is
straight flight. The body is the wind frame pitched up by a constant ``alpha`` (beta 0), the
speed is constant. Every sample is computed in closed form from the segments, so the Euler
angles, body rates, position and load factor agree with each other exactly as a 6-DOF state
would: phi and psi jump by 180 deg where the path passes the vertical, as they do in flight.
"""

from __future__ import annotations

import math

import numpy as np

G = 32.17
X, Y, Z = np.eye(3)


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) about unit ``axis`` by ``angle`` (T,) (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def fly(
    segments: list[tuple[float, np.ndarray, float]],
    *,
    t_end: float = 20.0,
    speed_fps: float = 600.0,
    h0_ft: float = 12000.0,
    alpha_rad: float = 0.03,
    psi0_rad: float = 0.3,
    dt: float = 0.04,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time_s (T,), states (T, 13), load_factor (T,))`` of the path (straight after the
    last segment, until ``t_end``)."""
    t = np.arange(round(t_end / dt) + 1) * dt
    n = t.size
    c, s = math.cos(psi0_rad), math.sin(psi0_rad)
    w = np.broadcast_to(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), (n, 3, 3))
    omega_w = np.zeros((n, 3))  # wind-frame rates, rad/s
    start = 0.0
    for dur, axis, rate_dps in segments:
        a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        rate = math.radians(rate_dps)
        w = w @ _rot(a, rate * np.clip(t - start, 0.0, dur))
        active = (t >= start) & (t < start + dur)
        omega_w[active] = rate * a
        start += dur
    ca, sa = math.cos(alpha_rad), math.sin(alpha_rad)
    ry = np.array([[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]])
    body = w @ ry  # body-to-NED
    x = np.zeros((n, 13))
    x[:, 0] = speed_fps
    x[:, 1] = alpha_rad
    x[:, 3] = np.arctan2(body[:, 2, 1], body[:, 2, 2])
    x[:, 4] = -np.arcsin(np.clip(body[:, 2, 0], -1.0, 1.0))
    x[:, 5] = np.arctan2(body[:, 1, 0], body[:, 0, 0])
    x[:, 6:9] = omega_w @ ry  # body rates: ry.T @ omega for each sample
    vel = speed_fps * w[:, :, 0]  # NED velocity
    pos = np.zeros((n, 3))
    pos[1:] = np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)
    x[:, 9], x[:, 10], x[:, 11] = pos[:, 0], pos[:, 1], h0_ft - pos[:, 2]
    x[:, 12] = 50.0
    # specific force = acceleration - gravity; load factor along the body's -z axis
    acc_w = speed_fps * np.cross(omega_w, X)
    acc = np.einsum("tij,tj->ti", w, acc_w)
    f = acc - np.array([0.0, 0.0, G])
    nz = -np.einsum("ti,ti->t", f, body[:, :, 2]) / G
    return t, x, nz


LEVEL_S = 3.0
ROLL_DPS = 150.0
PULL_DPS = 20.0


def split_s(*, t_end: float = 20.0, **kw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Level 3 s, 180 deg roll at 150 deg/s, half-loop at 20 deg/s (9 s), level on the
    reciprocal heading: 3,440 ft lost at 600 ft/s, 5.5..7.5 g."""
    return fly(
        [(LEVEL_S, X, 0.0), (1.2, X, ROLL_DPS), (180.0 / PULL_DPS, Y, PULL_DPS)],
        t_end=t_end,
        **kw,
    )


def level_turn(bank_deg: float = 80.0, **kw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Level 3 s, roll to ``bank_deg``, a level coordinated 180 deg turn, roll out: the
    wind frame turns about the vertical, i.e. about (0, sin mu, cos mu) in its own axes."""
    mu = math.radians(bank_deg)
    speed = kw.get("speed_fps", 600.0)
    turn_dps = math.degrees(G * math.tan(mu) / speed)
    roll_s = bank_deg / 60.0
    return fly(
        [
            (LEVEL_S, X, 0.0),
            (roll_s, X, 60.0),
            (180.0 / turn_dps, np.array([0.0, math.sin(mu), math.cos(mu)]), turn_dps),
            (roll_s, X, -60.0),
        ],
        **kw,
    )
