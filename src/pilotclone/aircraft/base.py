"""The aircraft protocol every model meets, its signal names and units, and input checking.

An aircraft holds a batch of ``B`` states and advances them together::

    ac = F16()
    tp = ac.trim(750.0, 15000.0)
    ac.reset(np.tile(tp.state, (56, 1)), np.tile(tp.controls, (56, 1)))
    x = ac.step(commands, dt=0.01)      # commands (56, 4) -> states (56, 13)

Arrays are batch-first: states ``(B, 13)``, controls ``(B, 4)``. Units are in the names below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

STATE_NAMES: tuple[str, ...] = (
    "vt",
    "alpha",
    "beta",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
    "pn",
    "pe",
    "h",
    "pow",
)
STATE_UNITS: tuple[str, ...] = (
    "ft/s",
    "rad",
    "rad",
    "rad",
    "rad",
    "rad",
    "rad/s",
    "rad/s",
    "rad/s",
    "ft",
    "ft",
    "ft",
    "percent",
)
CONTROL_NAMES: tuple[str, ...] = ("throttle", "elevator", "aileron", "rudder")
CONTROL_UNITS: tuple[str, ...] = ("0..1", "deg", "deg", "deg")
N_STATES = len(STATE_NAMES)
N_CONTROLS = len(CONTROL_NAMES)

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ControlLimits:
    """Position limits ``low``/``high`` and rate limits ``rate`` (units/s) of the 4 controls.

    ``normalise`` maps applied controls to the policy's units: throttle 0..1 unchanged,
    surfaces as a fraction -1..1 of their (symmetric) limit.
    """

    low: Array
    high: Array
    rate: Array

    def __post_init__(self) -> None:
        for name in ("low", "high", "rate"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (N_CONTROLS,):
                raise ValueError(f"ControlLimits.{name} must have shape (4,), got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if np.any(self.low >= self.high):
            raise ValueError(f"ControlLimits: low {self.low} must be below high {self.high}")

    def clip(self, u: Array) -> Array:
        return np.clip(u, self.low, self.high)

    def normalise(self, u: Array) -> Array:
        scale = np.where(np.arange(N_CONTROLS) == 0, 1.0, self.high)
        return np.asarray(u, dtype=np.float64) / scale

    def denormalise(self, un: Array) -> Array:
        scale = np.where(np.arange(N_CONTROLS) == 0, 1.0, self.high)
        return np.asarray(un, dtype=np.float64) * scale


@dataclass(frozen=True)
class TrimPoint:
    """A steady-flight operating point found by ``trim``.

    ``state`` (13,) and ``controls`` (4,) in the units of :data:`STATE_UNITS` and
    :data:`CONTROL_UNITS`; ``residual`` is the Stevens & Lewis trim cost
    ``vt_dot^2 + 100 (alpha_dot^2 + beta_dot^2) + 10 (p_dot^2 + q_dot^2 + r_dot^2)`` at the
    solution (SI-free: ft/s^2 and rad/s^2 as they come).
    """

    aircraft: str
    speed_fps: float
    altitude_ft: float
    state: Array
    controls: Array
    residual: float
    gamma_rad: float = 0.0
    turn_rate_rps: float = 0.0
    pullup_rate_rps: float = 0.0
    xcg: float | None = None
    iterations: int = 0

    def __post_init__(self) -> None:
        s = np.array(self.state, dtype=np.float64)
        c = np.array(self.controls, dtype=np.float64)
        if s.shape != (N_STATES,) or c.shape != (N_CONTROLS,):
            raise ValueError(f"TrimPoint: state (13,) and controls (4,), got {s.shape}, {c.shape}")
        s.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "state", s)
        object.__setattr__(self, "controls", c)

    @property
    def label(self) -> str:
        return f"{self.aircraft} at {self.speed_fps:g} ft/s, {self.altitude_ft:g} ft"

    def as_dict(self) -> dict[str, float | str]:
        out: dict[str, float | str] = {
            "aircraft": self.aircraft,
            "speed_fps": self.speed_fps,
            "altitude_ft": self.altitude_ft,
            "gamma_rad": self.gamma_rad,
            "turn_rate_rps": self.turn_rate_rps,
            "pullup_rate_rps": self.pullup_rate_rps,
            "throttle": float(self.controls[0]),
            "elevator_deg": float(self.controls[1]),
            "aileron_deg": float(self.controls[2]),
            "rudder_deg": float(self.controls[3]),
            "alpha_rad": float(self.state[1]),
            "beta_rad": float(self.state[2]),
            "phi_rad": float(self.state[3]),
            "theta_rad": float(self.state[4]),
            "power_percent": float(self.state[12]),
            "residual": self.residual,
            "iterations": self.iterations,
        }
        if self.xcg is not None:
            out["xcg"] = self.xcg
        return out


@runtime_checkable
class Aircraft(Protocol):
    """What a pilot and the simulation need from a model (see DESIGN.md).

    ``state``/``controls`` hold the batch after ``reset``; ``step`` advances it by ``dt``
    seconds under ``commands`` (B, 4) and returns the new states (B, 13).
    """

    name: str
    state_names: tuple[str, ...]
    state_units: tuple[str, ...]
    control_names: tuple[str, ...]
    control_units: tuple[str, ...]
    control_limits: ControlLimits

    @property
    def state(self) -> Array: ...

    @property
    def controls(self) -> Array: ...

    @property
    def load_factor(self) -> Array: ...

    def reset(self, x0: Array, u0: Array | None = None) -> Array: ...

    def step(self, commands: Array, dt: float) -> Array: ...

    def trim(self, speed_fps: float, altitude_ft: float, **kwargs: float) -> TrimPoint: ...


def as_batch(name: str, value: object, width: int, *, finite: bool = True) -> Array:
    """``value`` as a C-contiguous float64 ``(B, width)`` array, or a ``ValueError`` naming it.

    A 1-D array of length ``width`` is taken as a batch of one.
    """
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == width:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != width or a.shape[0] == 0:
        raise ValueError(f"{name} must have shape (B, {width}) with B >= 1, got {a.shape}")
    if finite and not np.isfinite(a).all():
        rows = np.flatnonzero(~np.isfinite(a).all(axis=1))
        raise ValueError(
            f"{name} contains non-finite values (NaN or inf) in batch rows {rows[:10].tolist()}"
            f"{' ...' if rows.size > 10 else ''}; every entry must be finite"
        )
    return np.ascontiguousarray(a)
