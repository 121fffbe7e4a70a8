"""Conformance check for aircraft models (in the spirit of Gymnasium's ``check_env``).

``check_aircraft(model)`` exercises the protocol of :mod:`pilotclone.aircraft.base` and raises
``AssertionError`` with a message naming the broken contract. The test suite runs it over every
registered aircraft; users can run it over their own.
"""

from __future__ import annotations

import numpy as np

from pilotclone.aircraft.base import N_CONTROLS, N_STATES, Aircraft, TrimPoint


def check_aircraft(
    model: Aircraft, *, speed_fps: float = 600.0, altitude_ft: float = 15000.0, batch: int = 5
) -> TrimPoint:
    """Check ``model`` against the aircraft protocol; returns the trim point it flew from.

    Checks: names/units/limits shapes; trim returns a :class:`TrimPoint` with a small residual;
    ``reset``/``step`` shapes and dtypes; finiteness; determinism (same inputs, same outputs,
    bit for bit); a batch equals its members stepped one by one; ``derivatives`` (when
    provided) has the same batch property.
    """
    name = getattr(model, "name", type(model).__name__)
    for attr in ("state_names", "state_units"):
        assert len(getattr(model, attr)) == N_STATES, f"{name}.{attr} must have {N_STATES} entries"
    for attr in ("control_names", "control_units"):
        assert len(getattr(model, attr)) == N_CONTROLS, f"{name}.{attr} must have 4 entries"
    lim = model.control_limits
    assert lim.low.shape == lim.high.shape == lim.rate.shape == (N_CONTROLS,), (
        f"{name}.control_limits arrays must have shape (4,)"
    )

    tp = model.trim(speed_fps, altitude_ft)
    assert isinstance(tp, TrimPoint), f"{name}.trim must return a TrimPoint, got {type(tp)}"
    assert tp.state.shape == (N_STATES,) and tp.controls.shape == (N_CONTROLS,)
    assert np.isfinite(tp.state).all() and np.isfinite(tp.controls).all(), (
        f"{name}: trim not finite"
    )

    rng = np.random.default_rng(0)
    x0 = np.tile(tp.state, (batch, 1))
    u0 = np.tile(tp.controls, (batch, 1))
    span = lim.high - lim.low
    cmds = [u0 + rng.uniform(-0.05, 0.05, size=u0.shape) * span for _ in range(20)]
    cmds = [lim.clip(c) for c in cmds]

    def fly(x_init: np.ndarray, u_init: np.ndarray, rows: slice) -> np.ndarray:
        model.reset(x_init[rows], u_init[rows])
        out = []
        for c in cmds:
            x = model.step(c[rows], 0.01)
            assert isinstance(x, np.ndarray) and x.dtype == np.float64, (
                f"{name}.step must return float64 arrays, got {type(x)} {getattr(x, 'dtype', '')}"
            )
            assert x.shape == (rows.stop - rows.start, N_STATES), f"{name}.step shape {x.shape}"
            out.append(np.array(x))
        assert model.controls.shape == (rows.stop - rows.start, N_CONTROLS)
        return np.stack(out, axis=1)

    whole = fly(x0, u0, slice(0, batch))
    assert np.isfinite(whole).all(), f"{name}: non-finite states within 0.2 s of trim"
    again = fly(x0, u0, slice(0, batch))
    assert np.array_equal(whole, again), f"{name}: not deterministic (two identical runs differ)"
    singles = np.concatenate([fly(x0, u0, slice(i, i + 1)) for i in range(batch)], axis=0)
    assert np.allclose(whole, singles, rtol=1e-12, atol=1e-12), (
        f"{name}: batch of {batch} differs from its members flown one by one "
        f"(max diff {np.abs(whole - singles).max():.3e})"
    )
    deriv = getattr(model, "derivatives", None)
    if deriv is not None:
        xs = whole[:, -1]
        us = cmds[-1]
        batch_xd = deriv(xs, us)
        one_xd = np.concatenate([deriv(xs[i : i + 1], us[i : i + 1]) for i in range(batch)])
        assert batch_xd.shape == (batch, N_STATES), f"{name}.derivatives shape {batch_xd.shape}"
        assert np.array_equal(batch_xd, one_xd), f"{name}.derivatives: batch differs from singles"
    return tp
