"""The textbook's arithmetic for the F-16 angular accelerations, replayed in single precision.

Stevens & Lewis print the Table 3.5-2 check case from single-precision (REAL*4) Fortran. To
tell a modelling difference from a rounding one, this module replays the moment build-up the
way the textbook's subroutines describe it — alpha and beta converted with RTOD = 57.29578,
table cells found as ``K = INT(0.2*ALPHA)`` with ``DA = S - K`` and the neighbour on the side of
``DA``, CL/CN on |beta| times sign(beta), DLDA..DNDR on ``0.1*BETA``, damping added last, the
moment equations in the c1..c9 form — with every number a ``float32``. It uses the model's own
tables (:mod:`pilotclone.aircraft.f16.data`), so it checks the arithmetic, not the data.
It is a test oracle only: scalar, slow, no engine or force equations.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.f16 import data as d

F = np.float32
RTOD = F(57.29578)  # the textbook's degrees per radian


def _trunc(s: np.float32) -> int:
    return int(np.trunc(s))  # Fortran INT: toward zero


def _step(s: np.float32) -> int:
    return 1 if s >= 0 else -1  # INT(SIGN(1.1, DA))


def _alpha_cell(alpha_deg: np.float32) -> tuple[int, int, np.float32]:
    s = F(0.2) * alpha_deg
    k = min(max(_trunc(s), -1), 8)
    da = s - F(k)
    return k, k + _step(da), abs(da)


def _bilinear(table, k, l_, da, m, n, db, row0, col0=-2):
    t = np.asarray(table, dtype=F)

    def a(i: int, j: int) -> np.float32:
        return t[j - row0, i - col0]

    v = a(k, m) + da * (a(l_, m) - a(k, m))
    w = a(k, n) + da * (a(l_, n) - a(k, n))
    return v + (w - v) * db


def _alpha_elevator(table, alpha_deg, el_deg):  # CX, CM: elevator rows -24..24 (index -2..2)
    k, l_, da = _alpha_cell(alpha_deg)
    s = el_deg / F(12.0)
    m = min(max(_trunc(s), -1), 1)
    de = s - F(m)
    return _bilinear(table, k, l_, da, m, m + _step(de), abs(de), row0=-2)


def _alpha_abs_beta(table, alpha_deg, beta_deg):  # CL, CN: |beta| rows 0..30 (index 0..6)
    k, l_, da = _alpha_cell(alpha_deg)
    s = F(0.2) * abs(beta_deg)
    m = min(max(_trunc(s), 1), 5)
    db = s - F(m)
    value = _bilinear(table, k, l_, da, m, m + _step(db), abs(db), row0=0)
    return value if beta_deg >= 0 else -value


def _alpha_beta(table, alpha_deg, beta_deg):  # DLDA..DNDR: beta rows -30..30 (index -3..3)
    k, l_, da = _alpha_cell(alpha_deg)
    s = F(0.1) * beta_deg
    m = min(max(_trunc(s), -2), 2)
    db = s - F(m)
    return _bilinear(table, k, l_, da, m, m + _step(db), abs(db), row0=-3)


def _alpha_only(row, alpha_deg):  # CZ, DAMP
    k, l_, da = _alpha_cell(alpha_deg)
    t = np.asarray(row, dtype=F)
    return t[k + 2] + da * (t[l_ + 2] - t[k + 2])


def angular_accelerations(x, u, xcg: float) -> tuple[float, float, float]:
    """Pdot, Qdot, Rdot (rad/s^2) of one aircraft, computed in float32 as the textbook does."""
    vt, alpha, beta = F(x[0]), F(x[1]) * RTOD, F(x[2]) * RTOD
    p, q, r, alt = F(x[6]), F(x[7]), F(x[8]), F(x[11])
    el, ail, rdr = F(u[1]), F(u[2]), F(u[3])
    s, b, cbar, he = F(d.S_FT2), F(d.B_FT), F(d.CBAR_FT), F(d.HENG)
    dxcg = F(d.XCG_REF) - F(xcg)

    tfac = F(1.0) - F(d.TEMP_LAPSE_PER_FT) * alt
    qbar = F(0.5) * (F(d.RHO0_SLUGFT3) * tfac ** F(d.DENSITY_EXPONENT)) * vt * vt

    dail, drdr = ail / F(d.AIL_NORM_DEG), rdr / F(d.RUD_NORM_DEG)
    cyt = F(d.CY_BETA_PER_DEG) * beta + F(d.CY_AIL) * dail + F(d.CY_RUD) * drdr
    czt = _alpha_only(d.CZ, alpha) * (F(1.0) - (beta / F(d.CZ_BETA_RAD)) ** 2)
    czt = czt + F(d.CZ_ELEVATOR) * (el / F(d.ELE_NORM_DEG))
    clt = (_alpha_abs_beta(d.CL, alpha, beta) + _alpha_beta(d.DLDA, alpha, beta) * dail
           + _alpha_beta(d.DLDR, alpha, beta) * drdr)  # fmt: skip
    cmt = _alpha_elevator(d.CM, alpha, el)
    cnt = (_alpha_abs_beta(d.CN, alpha, beta) + _alpha_beta(d.DNDA, alpha, beta) * dail
           + _alpha_beta(d.DNDR, alpha, beta) * drdr)  # fmt: skip
    damp = [_alpha_only(row, alpha) for row in d.DAMP]
    tvt = F(0.5) / vt
    b2v, cq = b * tvt, cbar * q * tvt
    cyt = cyt + b2v * (damp[1] * r + damp[2] * p)
    czt = czt + cq * damp[3]
    clt = clt + b2v * (damp[4] * r + damp[5] * p)
    cmt = cmt + cq * damp[6] + czt * dxcg
    cnt = cnt + b2v * (damp[7] * r + damp[8] * p) - cyt * dxcg * cbar / b

    c1, c2, c3, c4, c5, c6, c7, c8, c9 = (F(c) for c in (d.C1, d.C2, d.C3, d.C4, d.C5, d.C6,
                                                         d.C7, d.C8, d.C9))  # fmt: skip
    qbs = qbar * s
    pdot = (c2 * p + c1 * r + c4 * he) * q + qbs * b * (c3 * clt + c4 * cnt)
    qdot = (c5 * p - c7 * he) * r + c6 * (r * r - p * p) + qbs * cbar * c7 * cmt
    rdot = (c8 * p - c2 * r + c9 * he) * q + qbs * b * (c4 * clt + c9 * cnt)
    return float(pdot), float(qdot), float(rdot)
