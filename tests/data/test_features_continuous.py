"""Attitude features through the vertical: ``dcm24`` is continuous, the Euler-based sets jump,
and every feature set is computed online (``PolicyPilot``) exactly as offline (training).

The guided Split-S pulls through theta = -90 deg. There 3-2-1 Euler angles are singular: the
nose passes within a fraction of a degree of straight down and phi and psi swing by up to
180 deg between two samples that are about a degree of rotation apart. Features built from
phi and psi (``thesis18``: unwrapped phi, psi; ``invariant20``: sin/cos phi, sin/cos of the
heading change) jump there; the direction-cosine matrix of ``dcm24`` is a smooth function of
the attitude, each entry moving by no more than 2 sin(a/2) for a rotation by angle a.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from pilotclone.aircraft import get_aircraft
from pilotclone.control import NDIRateController
from pilotclone.data.features import (
    DCM_NAMES,
    FEATURE_SETS,
    FIXED_RANGES,
    attitude_dcm,
    compute_features,
    continuous_angle,
    feature_names,
    scaler_ranges,
)
from pilotclone.data.files import CONTROL_COLUMNS, STATE_COLUMNS
from pilotclone.data.windows import MinMaxScaler, load_runs
from pilotclone.maneuvers import SplitS
from pilotclone.policy import (
    CompositeLSTMAutoencoder,
    PolicyCheckpoint,
    PolicyConfig,
    PolicyPilot,
    load_checkpoint,
)
from pilotclone.policy.checkpoint import save_checkpoint
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.rollout import rollout

# trim points across the envelope: slow/fast, low/high
POINTS = (
    (600.0, 10000.0),
    (700.0, 12000.0),
    (800.0, 15000.0),
    (900.0, 20000.0),
    (650.0, 18000.0),
    (850.0, 11000.0),
)
EULER_JUMP_RAD = np.radians(90.0)


def _quaternions(phi, theta, psi):
    """Unit quaternions (..., 4) [w, x, y, z] of 3-2-1 Euler angles, qz(psi) qy(theta) qx(phi):
    written from the half-angle formulas, independently of :func:`attitude_dcm`."""
    cf, sf = np.cos(phi / 2), np.sin(phi / 2)
    ct, st = np.cos(theta / 2), np.sin(theta / 2)
    cs, ss = np.cos(psi / 2), np.sin(psi / 2)
    return np.stack(
        [
            cs * ct * cf + ss * st * sf,
            cs * ct * sf - ss * st * cf,
            cs * st * cf + ss * ct * sf,
            ss * ct * cf - cs * st * sf,
        ],
        axis=-1,
    )


def _rotation_angle(q1, q2):
    """Rotation angle (rad) between attitudes q1 and q2 (..., 4): 2 atan2(|v|, |w|) of q1* q2,
    accurate for small angles too."""
    w = np.sum(q1 * q2, axis=-1)
    v = q1[..., :1] * q2[..., 1:] - q2[..., :1] * q1[..., 1:] - np.cross(q1[..., 1:], q2[..., 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))


def _arc(c, s, k):
    """Angle (rad) between unit vectors (c, s) k samples apart along the last axis (..., T-k)."""
    return np.abs(
        np.arctan2(
            c[..., :-k] * s[..., k:] - s[..., :-k] * c[..., k:],
            c[..., :-k] * c[..., k:] + s[..., :-k] * s[..., k:],
        )
    )


@pytest.fixture(scope="module")
def through_vertical():
    """The guided expert's Split-S from every point of POINTS: trajectory and limits."""
    ac = get_aircraft("f16")
    trims = ac.trim_batch([p[0] for p in POINTS], [p[1] for p in POINTS])
    traj = rollout(ac, ExpertPilot(NDIRateController(ac), SplitS()), trims)
    assert np.isfinite(traj.states).all()
    return traj, ac.control_limits


def _features(traj, limits, name):
    x = traj.states.copy()
    x[..., 3] = np.unwrap(x[..., 3], axis=1)  # as training does (data/windows.py)
    x[..., 5] = np.unwrap(x[..., 5], axis=1)
    u = limits.normalise(traj.controls)
    return compute_features(name, x, u, traj.load_factor, traj.time_s, x[:, :1])


def _col(name, feature):
    return feature_names(name).index(feature)


def test_attitude_dcm_is_the_rotation_of_the_euler_angles(rng) -> None:
    phi, theta, psi = (rng.uniform(-4, 4, 500) for _ in range(3))
    c = attitude_dcm(phi, theta, psi)
    np.testing.assert_allclose(
        c @ np.swapaxes(c, -1, -2), np.broadcast_to(np.eye(3), c.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(c), 1.0, atol=1e-12)
    w, qx, qy, qz = np.moveaxis(_quaternions(phi, theta, psi), -1, 0)
    from_q = np.stack(
        [
            np.stack([1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)], -1),
            np.stack([2 * (qx * qy + w * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - w * qx)], -1),
            np.stack([2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx**2 + qy**2)], -1),
        ],
        axis=-2,
    )
    np.testing.assert_allclose(c, from_q, atol=1e-12)
    # gravity in body axes is the last row; wrapping an angle by 2 pi changes nothing
    np.testing.assert_allclose(
        c[:, 2],
        np.stack([-np.sin(theta), np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)], -1),
        atol=1e-15,
    )
    np.testing.assert_allclose(attitude_dcm(phi + 2 * np.pi, theta, psi - 2 * np.pi), c, atol=1e-12)


def test_dcm24_is_invariant20_with_the_attitude_as_a_matrix(through_vertical) -> None:
    traj, limits = through_vertical
    f24, f20 = _features(traj, limits, "dcm24"), _features(traj, limits, "invariant20")
    assert (
        f24.shape == (*traj.states.shape[:2], 24) == (len(POINTS), 705, len(FEATURE_SETS["dcm24"]))
    )
    for i, n in enumerate(feature_names("dcm24")):
        if n in feature_names("invariant20"):
            np.testing.assert_array_equal(f24[..., i], f20[..., _col("invariant20", n)], n)
    # at the start the attitude is level on the start heading: C = R_y(theta0) R_x(phi0)
    c0 = f24[:, 0, 3:12].reshape(-1, 3, 3)
    np.testing.assert_allclose(c0, attitude_dcm(traj.states[:, 0, 3], traj.states[:, 0, 4], 0.0))
    # a Split-S ends on the reciprocal heading: the nose points back along the start heading
    assert np.all(f24[:, -1, _col("dcm24", "dcm_fx")] < -0.9)


def test_dcm_features_are_continuous_where_euler_features_jump(through_vertical) -> None:
    """Between any two samples (1, 3 and 10 apart) every DCM entry moves by at most 2 sin(a/2),
    a being the rotation angle between the two attitudes (from quaternions, independently of
    the features). The Euler-based features do not: in some run the unwrapped phi and psi of
    thesis18 and the sin/cos angles of invariant20 swing by >= 90 deg within 3 samples (0.12 s)
    that are less than 5 deg of rotation apart, with the nose within 5 deg of straight down.
    (How close to -90 deg theta gets decides how fast the swing is: 3 samples, not 1, keeps the
    check independent of a fraction of a degree in the expert's pull.)"""
    traj, limits = through_vertical
    x = traj.states
    q = _quaternions(x[..., 3], x[..., 4], x[..., 5])
    f24 = _features(traj, limits, "dcm24")
    dcm = f24[..., [_col("dcm24", n) for n in DCM_NAMES]]
    f18, f20 = _features(traj, limits, "thesis18"), _features(traj, limits, "invariant20")
    theta = x[..., 4]
    assert _rotation_angle(q[:, :-1], q[:, 1:]).max() < np.radians(10.0)  # resolved in time
    for k in (1, 3, 10):
        a = _rotation_angle(q[:, :-k], q[:, k:])  # (B, T-k)
        step = np.abs(dcm[:, k:] - dcm[:, :-k]).max(axis=-1)
        bound = 2.0 * np.sin(a / 2.0)
        assert np.all(step <= bound + 1e-12), (k, float((step - bound).max()))
        assert step.max() > 0.5 * bound.max()  # not vacuous: entries do move that much
    k = 3
    a = _rotation_angle(q[:, :-k], q[:, k:])
    step = np.abs(dcm[:, k:] - dcm[:, :-k]).max(axis=-1)
    lowest = np.min([theta[:, j : theta.shape[1] - k + j] for j in range(k + 1)], axis=0)
    phi18, psi18 = (f18[..., _col("thesis18", n)] for n in ("phi_rad", "psi_rad"))
    swings = {  # unwrapped angles: their change; sin/cos pairs: the angle between them
        "thesis18 phi": np.abs(phi18[:, k:] - phi18[:, :-k]),
        "thesis18 psi": np.abs(psi18[:, k:] - psi18[:, :-k]),
        "invariant20 phi": _arc(
            f20[..., _col("invariant20", "cos_phi")], f20[..., _col("invariant20", "sin_phi")], k
        ),
        "invariant20 dpsi": _arc(
            f20[..., _col("invariant20", "cos_dpsi")], f20[..., _col("invariant20", "sin_dpsi")], k
        ),
    }
    for what, d in swings.items():
        swing = (d >= EULER_JUMP_RAD) & (a < np.radians(5.0))
        assert swing.any(), f"{what}: no >= 90 deg swing within {k} samples in any run"
        assert np.all(lowest[swing] < np.radians(-85.0)), f"{what} swings away from the vertical"
        # where the Euler feature swings by >= 90 deg, no DCM entry moves by more than 0.09
        assert step[swing].max() <= 2.0 * np.sin(np.radians(5.0) / 2.0) + 1e-12


@pytest.mark.parametrize("feature_set", sorted(FEATURE_SETS))
def test_online_features_equal_offline(small_demos: Path, feature_set: str) -> None:
    """PolicyPilot stepped through each demonstration run as ``act`` is (reset at the trim
    point, then one ``act`` per sample) holds in its window exactly the features training
    computes from the demonstration table; its raw features equal them to 1e-6."""
    ac = get_aircraft("f16")
    limits = ac.control_limits
    runs = load_runs(small_demos, feature_set, limits)  # offline: the training path
    scaler = MinMaxScaler.fit(runs.features, fixed=scaler_ranges(feature_set))
    cfg = PolicyConfig(feature_set=feature_set, window=4, hidden=8, pred_hidden=8, pred_layers=1)
    torch.manual_seed(0)
    model = CompositeLSTMAutoencoder(len(feature_names(feature_set)), cfg)
    ck = PolicyCheckpoint(cfg, feature_names(feature_set), scaler, model.state_dict())
    identity = MinMaxScaler(np.zeros(len(ck.features)), np.ones(len(ck.features)))
    raw_ck = PolicyCheckpoint(cfg, ck.features, identity, model.state_dict())

    tab = pq.read_table(small_demos / "demos" / "demos.parquet").to_pandas()
    tab = tab.sort_values(["run_id", "time_s"])
    r, n_t = runs.n_runs, runs.features.shape[1]
    x = tab[list(STATE_COLUMNS)].to_numpy().reshape(r, n_t, 13)
    u = tab[list(CONTROL_COLUMNS)].to_numpy().reshape(r, n_t, 4)
    an = tab["an_g"].to_numpy().reshape(r, n_t)
    # the demonstrations go through the vertical: the Euler angles jump somewhere
    assert np.abs(np.diff(np.unwrap(x[..., 3], axis=1), axis=1)).max() > EULER_JUMP_RAD
    trims = ac.trim_batch(runs.speeds_fps.tolist(), runs.altitudes_ft.tolist())
    step = {"i": 0}
    pilot = PolicyPilot(ck, limits, load_factor_fn=lambda: an[:, step["i"]])
    raw = PolicyPilot(raw_ck, limits, load_factor_fn=lambda: an[:, step["i"]])
    pilot.reset(trims)
    raw.reset(trims)
    online = np.empty_like(runs.features)
    scaled = np.empty_like(runs.features)
    phi, psi = x[:, 0, 3].copy(), x[:, 0, 5].copy()
    for i in range(n_t):
        step["i"] = i
        pilot.act(runs.time_s[i], x[:, i], u[:, i])
        scaled[:, i] = pilot.windows[:, -1]
        raw.act(runs.time_s[i], x[:, i], u[:, i])
        # the raw pilot's window is float32; its float64 features are _features' output
        if i:
            phi, psi = continuous_angle(phi, x[:, i, 3]), continuous_angle(psi, x[:, i, 5])
        np.testing.assert_array_equal(raw._phi, phi)
        np.testing.assert_array_equal(raw._psi, psi)
        online[:, i] = raw._features(runs.time_s[i], x[:, i], u[:, i], an[:, i])
    np.testing.assert_allclose(online, runs.features, rtol=0, atol=1e-6)
    np.testing.assert_allclose(scaled, scaler.transform(runs.features), rtol=0, atol=1e-6)


def test_fixed_scaler_ranges_for_direction_cosines(small_demos: Path, tmp_path: Path) -> None:
    limits = get_aircraft("f16").control_limits
    runs = load_runs(small_demos, "dcm24", limits)
    fitted = MinMaxScaler.fit(runs.features)
    fixed = MinMaxScaler.fit(runs.features, fixed=scaler_ranges("dcm24"))
    names = feature_names("dcm24")
    is_dcm = np.array([n in DCM_NAMES for n in names])
    assert is_dcm.sum() == 9 and set(DCM_NAMES) <= set(FIXED_RANGES)
    np.testing.assert_array_equal(fixed.low[is_dcm], -1.0)
    np.testing.assert_array_equal(fixed.high[is_dcm], 1.0)
    np.testing.assert_array_equal(fixed.low[~is_dcm], fitted.low[~is_dcm])
    np.testing.assert_array_equal(fixed.high[~is_dcm], fitted.high[~is_dcm])
    # fitted, some direction cosine spans well under its natural range (a gain the fixed
    # range does not have); fixed, every attitude lands in [0, 1]
    assert (fitted.high - fitted.low)[is_dcm].min() < 1.0
    z = fixed.transform(runs.features)[..., is_dcm]
    assert z.min() >= 0.0 and z.max() <= 1.0
    # the other sets have no fixed range: fitting is unchanged
    for name in ("thesis18", "invariant20"):
        lo, hi = scaler_ranges(name)
        assert np.isnan(lo).all() and np.isnan(hi).all()
    # the fixed ranges are part of the checkpoint's scaler and come back from it
    cfg = PolicyConfig(feature_set="dcm24", window=4, hidden=8, pred_hidden=8, pred_layers=1)
    model = CompositeLSTMAutoencoder(len(names), cfg)
    p = save_checkpoint(PolicyCheckpoint(cfg, names, fixed, model.state_dict()), tmp_path / "c.pt")
    back = load_checkpoint(p, feature_set="dcm24")
    np.testing.assert_array_equal(back.scaler.low, fixed.low)
    np.testing.assert_array_equal(back.scaler.high, fixed.high)
    assert back.features == names


def test_dcm24_does_not_depend_on_where_and_on_which_heading_the_run_starts(
    through_vertical,
) -> None:
    """The same flight started elsewhere on another heading has the same dcm24 features."""
    traj, limits = through_vertical
    f = _features(traj, limits, "dcm24")
    for heading in (0.7, -2.5, np.pi):
        x = traj.states.copy()
        c, s = np.cos(heading), np.sin(heading)
        pn, pe = x[..., 9].copy(), x[..., 10].copy()
        x[..., 9], x[..., 10] = c * pn - s * pe + 1.0e5, s * pn + c * pe - 3.0e4
        x[..., 11] += 2000.0
        x[..., 5] = np.angle(np.exp(1j * (x[..., 5] + heading)))  # wrapped as the sim reports
        moved = dataclasses.replace(traj, states=x)
        np.testing.assert_allclose(_features(moved, limits, "dcm24"), f, rtol=0, atol=1e-6)


def test_dcm20_is_dcm24_without_the_controls(through_vertical) -> None:
    """The states-only set: the same columns as dcm24 less the four applied controls."""
    traj, limits = through_vertical
    f24, f20 = _features(traj, limits, "dcm24"), _features(traj, limits, "dcm20")
    keep = [i for i, n in enumerate(feature_names("dcm24")) if n in feature_names("dcm20")]
    assert len(feature_names("dcm20")) == 20 and len(keep) == 20
    assert not {"throttle", "elevator", "aileron", "rudder"} & set(feature_names("dcm20"))
    np.testing.assert_array_equal(f20, f24[..., keep])


def test_dcm21_is_dcm20_with_the_mach_number(through_vertical) -> None:
    """dcm20's columns in their order, then the Mach number from airspeed and altitude (the
    native F-16's own air-data model) before time."""
    from pilotclone.aircraft.f16.kernel import atmosphere
    from pilotclone.data.features import mach_number

    traj, limits = through_vertical
    f20, f21 = _features(traj, limits, "dcm20"), _features(traj, limits, "dcm21")
    names = feature_names("dcm21")
    assert len(names) == 21 and names[-2:] == ("mach", "time_s")
    keep = [i for i, n in enumerate(names) if n != "mach"]
    np.testing.assert_array_equal(f21[..., keep], f20)
    vt, h = traj.states[..., 0], traj.states[..., 11]
    ok = np.isfinite(f21[..., -2])
    want = np.vectorize(lambda v, a: atmosphere(v, a)[0])(vt[ok], h[ok])
    np.testing.assert_allclose(f21[..., -2][ok], want, rtol=1e-12)
    # the standard sea-level speed of sound, 1116.45 ft/s (U.S. Standard Atmosphere 1976), to
    # within the model's rounding (519 deg R for the standard's 518.67: 3e-4)
    assert mach_number(1116.45, 0.0) == pytest.approx(1.0, abs=4e-4)
    # the stratosphere's constant temperature (390 deg R above 35,000 ft)
    assert mach_number(900.0, 40000.0) == pytest.approx(mach_number(900.0, 50000.0))
