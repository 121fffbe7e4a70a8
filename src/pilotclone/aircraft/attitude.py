"""Attitude arithmetic, batched: 3-2-1 Euler angles, direction-cosine matrices, rotation by body
rates. Euler angles are singular at theta = +-90 deg (phi and psi are then undefined and flip
by 180 deg as the nose passes the vertical); the DCM is not, so anything that must stay
continuous through the vertical (a Split-S dives through it) is computed on the DCM.

Convention (Stevens & Lewis, Sec. 1.3): ``C`` maps body axes to the local NED frame,
``v_ned = C @ v_body``; ``C = R_z(psi) R_y(theta) R_x(phi)``.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.base import Array


def euler_to_dcm(phi: Array, theta: Array, psi: Array) -> Array:
    """Body-to-NED direction cosines (..., 3, 3) of 3-2-1 Euler angles (...)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    c = np.empty((*np.broadcast(phi, theta, psi).shape, 3, 3))
    c[..., 0, 0] = ct * cp
    c[..., 0, 1] = sf * st * cp - cf * sp
    c[..., 0, 2] = cf * st * cp + sf * sp
    c[..., 1, 0] = ct * sp
    c[..., 1, 1] = sf * st * sp + cf * cp
    c[..., 1, 2] = cf * st * sp - sf * cp
    c[..., 2, 0] = -st
    c[..., 2, 1] = sf * ct
    c[..., 2, 2] = cf * ct
    return c


def dcm_to_euler(c: Array) -> tuple[Array, Array, Array]:
    """3-2-1 Euler angles (phi, theta, psi) of body-to-NED direction cosines (..., 3, 3)."""
    phi = np.arctan2(c[..., 2, 1], c[..., 2, 2])
    theta = -np.arcsin(np.clip(c[..., 2, 0], -1.0, 1.0))
    psi = np.arctan2(c[..., 1, 0], c[..., 0, 0])
    return phi, theta, psi


def rotate_by_body_rates(c: Array, rates: Array, dt: float) -> Array:
    """The attitude ``c`` (..., 3, 3) after turning at constant body rates (..., 3) rad/s for
    ``dt`` s (Rodrigues' formula: exact for constant rates)."""
    w = np.asarray(rates, dtype=np.float64) * dt
    ang = np.linalg.norm(w, axis=-1)
    small = ang < 1e-12
    safe = np.where(small, 1.0, ang)
    k = w / safe[..., None]
    kx = np.zeros((*w.shape[:-1], 3, 3))
    kx[..., 0, 1], kx[..., 0, 2] = -k[..., 2], k[..., 1]
    kx[..., 1, 0], kx[..., 1, 2] = k[..., 2], -k[..., 0]
    kx[..., 2, 0], kx[..., 2, 1] = -k[..., 1], k[..., 0]
    s = np.where(small, 0.0, np.sin(ang))[..., None, None]
    v = np.where(small, 0.0, 1.0 - np.cos(ang))[..., None, None]
    r = np.eye(3) + s * kx + v * (kx @ kx)
    return c @ r
