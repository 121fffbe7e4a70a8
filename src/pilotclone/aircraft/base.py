"""The aircraft protocol every model meets, its signal names and units, and input checking.

An aircraft holds a batch of ``B`` states and advances them together::

    ac = F16()
    tp = ac.trim(750.0, 15000.0)
    ac.reset(np.tile(tp.state, (56, 1)), np.tile(tp.controls, (56, 1)))
    x = ac.step(commands, dt=0.01)      # commands (56, 4) -> states (56, 13)

Arrays are batch-first: states ``(B, 13)``, controls ``(B, 4)``. Units are in the names below.

What every aircraft offers is :class:`Aircraft` (:func:`missing_members` lists what an object
lacks); what only some offer is a capability of its own, tested with :func:`has_equations`
and :func:`measures_angular_acceleration` (``isinstance`` with the ``runtime_checkable``
protocols works too, but on Python 3.11 it reads the properties, which an aircraft refuses
before its first ``reset``):

* :class:`AircraftWithEquations` -- ``derivatives`` and ``derivatives_and_load_factor``: the
  equations of motion, which model-based control (the NDI expert) inverts. A simulator we
  only step (JSBSim) has none; the NDI expert refuses it by name
  (:func:`require_equations`) and the sensor-based INDI expert flies it.
* :class:`MeasuresAngularAcceleration` -- ``angular_acceleration`` (B, 3): the body angular
  accelerations at the current state, what INDI feeds back.
* :class:`HasCentreOfGravity` -- ``xcg``: a centre of gravity set by the caller. Construction
  options (``xcg=``, a JSBSim aircraft's control mode) are the registry's business
  (:mod:`pilotclone.aircraft.registry`): each aircraft declares the options it takes.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from pilotclone.errors import PilotcloneError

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

    Limits may be asymmetric (JSBSim's elevators are: the F-15's travels -26..+15 deg). The
    throttle needs ``low < high``; each surface needs ``low < 0 < high`` (a surface at rest
    sits at zero deflection).

    ``normalise`` maps applied controls to the policy's units: the throttle affinely onto
    0..1 (``low`` -> 0, ``high`` -> 1; unchanged for the usual 0..1 throttle); each surface
    onto -1..1 as a fraction of the limit on its own side (``u / high`` for ``u >= 0``,
    ``u / -low`` below), so zero stays zero, the sign of a deflection is kept, both limits
    map to +-1 and a tanh output in -1..1 reaches every position in ``low..high`` -- the same
    zero-centred map JSBSim's ``aerosurface_scale`` applies. For symmetric limits it is
    ``u / high``, bit for bit. ``denormalise`` is its inverse.
    """

    low: Array
    high: Array
    rate: Array

    def __post_init__(self) -> None:
        for name in ("low", "high", "rate"):
            a = np.array(getattr(self, name), dtype=np.float64)
            if a.shape != (N_CONTROLS,):
                raise ValueError(f"ControlLimits.{name} must have shape (4,), got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if np.any(self.low >= self.high):
            raise ValueError(f"ControlLimits: low {self.low} must be below high {self.high}")
        if not (np.all(self.low[1:] < 0.0) and np.all(self.high[1:] > 0.0)):
            raise ValueError(
                f"ControlLimits: each surface ({', '.join(CONTROL_NAMES[1:])}) needs "
                f"low < 0 < high, got low {self.low[1:]} and high {self.high[1:]}"
            )
        if np.any(np.isnan(self.rate)) or np.any(self.rate <= 0.0):
            raise ValueError(f"ControlLimits: rates must be > 0 (inf: none), got {self.rate}")

    @property
    def symmetric(self) -> bool:
        """True when every surface's limits are ``-high..high``."""
        return bool(np.array_equal(-self.low[1:], self.high[1:]))

    def clip(self, u: Array) -> Array:
        return np.clip(u, self.low, self.high)

    def _scale(self, sign_source: Array) -> Array:
        """Per-entry scale: the throttle's span, each surface's limit on the side of
        ``sign_source``."""
        side = np.where(sign_source >= 0.0, self.high, -self.low)
        return np.where(_THROTTLE_MASK, self.high - self.low, side)

    def normalise(self, u: Array) -> Array:
        """Applied controls (..., 4) in the aircraft's units -> the policy's (see class doc)."""
        u = np.asarray(u, dtype=np.float64)
        offset = np.where(_THROTTLE_MASK, self.low, 0.0)
        return (u - offset) / self._scale(u)

    def denormalise(self, un: Array) -> Array:
        """Normalised controls (..., 4) -> the aircraft's units (inverse of ``normalise``)."""
        un = np.asarray(un, dtype=np.float64)
        offset = np.where(_THROTTLE_MASK, self.low, 0.0)
        return un * self._scale(un) + offset


_THROTTLE_MASK = np.arange(N_CONTROLS) == 0


@dataclass(frozen=True)
class StateRange:
    """Where an aircraft's model holds (an optional capability, ``aircraft.state_range``):
    ``bounds`` maps a state index to its ``(low, high)`` in the state's units
    (:data:`STATE_UNITS`), ``max_mach`` is the largest Mach number of its data (None: no
    limit); the aircraft's ``state_range`` docstring cites where they come from."""

    bounds: dict[int, tuple[float, float]]
    max_mach: float | None


def out_of_range(aircraft: object, x: Array, u: Array) -> str | None:
    """Why one aircraft's state ``x`` (13,) and applied controls ``u`` (4,) are outside what
    ``aircraft`` flies, or None: each control within ``aircraft.control_limits``; where the
    aircraft declares a :class:`StateRange`, each bounded state within its bounds (in the
    order given) and the Mach number of (vt, h) within ``max_mach``. The text is short enough for
    a pilot-server reply (48 bytes): the field, its value, the valid range
    (``state[1] alpha 1e+06 not in -0.175..0.785 rad``). ``x`` and ``u`` must be finite."""

    def num(v: float) -> str:
        return f"{round(float(v), 3):g}"

    xs, us = x.tolist(), u.tolist()  # plain floats: a per-frame check, few numpy calls
    rng = getattr(aircraft, "state_range", None)
    if isinstance(rng, StateRange):
        for i, (lo, hi) in rng.bounds.items():
            if not lo <= xs[i] <= hi:
                return (
                    f"state[{i}] {STATE_NAMES[i]} {xs[i]:.3g} not in {num(lo)}..{num(hi)} "
                    f"{STATE_UNITS[i]}"
                )
        if rng.max_mach is not None and hasattr(aircraft, "air_data"):
            mach = float(np.asarray(aircraft.air_data(xs[0], xs[11])[0]))
            if not mach <= rng.max_mach:
                return f"state[0] vt {xs[0]:.3g} ft/s: Mach {mach:.3g} > {num(rng.max_mach)}"
    limits = getattr(aircraft, "control_limits", None)
    if isinstance(limits, ControlLimits):
        for j, (lo, hi) in enumerate(zip(limits.low.tolist(), limits.high.tolist())):
            if not lo <= us[j] <= hi:
                return f"controls[{j}] {CONTROL_NAMES[j]} {us[j]:.3g} not in {num(lo)}..{num(hi)}"
    return None


class MissingCapabilityError(PilotcloneError, TypeError):
    """An aircraft lacks what a caller needs (e.g. the equations the NDI expert inverts)."""


@dataclass(frozen=True)
class TrimPoint:
    """A steady-flight operating point found by ``trim``.

    ``state`` (13,) in the units of :data:`STATE_UNITS` and ``controls`` (4,) in the
    aircraft's ``control_units`` (recorded here; :data:`CONTROL_UNITS` by default; ``as_dict``
    names them when they differ); ``residual`` is the Stevens & Lewis trim cost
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
    control_units: tuple[str, ...] = CONTROL_UNITS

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
        if tuple(self.control_units) != CONTROL_UNITS:
            out["control_units"] = ",".join(self.control_units)
        return out


@runtime_checkable
class Aircraft(Protocol):
    """What every aircraft offers: what a pilot, a rollout and the data pipeline use.

    Names and units: ``name`` (the name the registry builds it by, so that
    ``get_aircraft(ac.name)`` gives the same aircraft), ``state_names``/``state_units`` (13,
    :data:`STATE_NAMES`), ``control_names``/``control_units`` (4; the units may differ from
    :data:`CONTROL_UNITS`: a JSBSim aircraft flown by stick takes normalised stick inputs),
    ``control_limits`` (:class:`ControlLimits`, possibly asymmetric).

    Simulation: ``reset(x0, u0)`` sets the batch to states (B, 13) with the controls at
    ``u0`` (B, 4) and returns the states; ``step(commands, dt)`` advances it by ``dt`` s
    under ``commands`` (B, 4; clipped to the limits) and returns the new states (B, 13);
    ``state`` (B, 13), ``controls`` (B, 4, as applied), ``load_factor`` (B,: normal load
    factor in g, +1 in level flight) and ``batch_size`` describe the current batch. A step
    whose result is not finite raises :class:`~pilotclone.errors.SimulationDivergedError`
    naming the rows.

    Trim: ``trim(speed_fps, altitude_ft, **conditions)`` -> :class:`TrimPoint` (wings-level
    steady flight by default; ``gamma_rad`` and whatever else the aircraft supports as
    keyword conditions; an unsupported non-zero condition is a
    :class:`~pilotclone.errors.TrimError`); ``trim_batch(speeds, altitudes, *, strict=True,
    errors=None, **conditions)`` trims N points, and with ``strict=False`` returns ``None``
    for a point that does not trim and appends ``(index, reason)`` to ``errors``;
    ``trim_grid(speeds, altitudes, **conditions)`` trims the grid's pairs speed-major.
    A state and controls taken from a trim point and given to ``reset`` fly the same run
    every time (``check_aircraft`` checks it bit for bit).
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

    @property
    def batch_size(self) -> int: ...

    def reset(self, x0: Array, u0: Array | None = None) -> Array: ...

    def step(self, commands: Array, dt: float) -> Array: ...

    def trim(self, speed_fps: float, altitude_ft: float, **conditions: float) -> TrimPoint: ...

    def trim_batch(
        self,
        speeds_fps: Sequence[float],
        altitudes_ft: Sequence[float],
        *,
        strict: bool = True,
        errors: list[tuple[int, str]] | None = None,
        **conditions: float,
    ) -> list[TrimPoint | None]: ...

    def trim_grid(
        self, speeds_fps: Sequence[float], altitudes_ft: Sequence[float], **conditions: float
    ) -> list[TrimPoint]: ...


@runtime_checkable
class AircraftWithEquations(Aircraft, Protocol):
    """An aircraft whose equations of motion we have (the native F-16).

    ``derivatives(x, u)`` is the state derivative (B, 13) of states (B, 13) under controls
    (B, 4) taken as surface positions (no actuator, no clipping);
    ``derivatives_and_load_factor`` adds the normal load factor (B,) in g. Both are pure
    functions of their arguments: a batch equals its rows evaluated one by one.
    """

    def derivatives(self, x: Array, u: Array) -> Array: ...

    def derivatives_and_load_factor(self, x: Array, u: Array) -> tuple[Array, Array]: ...


@runtime_checkable
class MeasuresAngularAcceleration(Protocol):
    """An aircraft that reports its body angular accelerations (what INDI feeds back)."""

    @property
    def angular_acceleration(self) -> Array:
        """(B, 3) ``(p_dot, q_dot, r_dot)`` in rad/s^2 at the current state."""
        ...


@runtime_checkable
class HasCentreOfGravity(Protocol):
    """An aircraft built for a centre of gravity the caller chose (fraction of the chord)."""

    xcg: float


#: The members of :class:`Aircraft`.
AIRCRAFT_MEMBERS: tuple[str, ...] = (
    "name",
    "state_names",
    "state_units",
    "control_names",
    "control_units",
    "control_limits",
    "state",
    "controls",
    "load_factor",
    "batch_size",
    "reset",
    "step",
    "trim",
    "trim_batch",
    "trim_grid",
)


def _offers(obj: object, member: str) -> bool:
    """Whether ``obj`` has ``member``, without evaluating a property."""
    try:
        inspect.getattr_static(obj, member)
    except AttributeError:
        return False
    return True


def missing_members(obj: object) -> list[str]:
    """The members of :class:`Aircraft` that ``obj`` lacks (properties are not evaluated)."""
    return [m for m in AIRCRAFT_MEMBERS if not _offers(obj, m)]


def measures_angular_acceleration(aircraft: object) -> bool:
    """Whether ``aircraft`` reports its body angular accelerations
    (:class:`MeasuresAngularAcceleration`)."""
    return _offers(aircraft, "angular_acceleration")


def has_equations(aircraft: object) -> bool:
    """Whether ``aircraft`` offers the equations model-based control inverts
    (``derivatives_and_load_factor``)."""
    return callable(getattr(aircraft, "derivatives_and_load_factor", None))


def require_equations(aircraft: object, who: str, *, instead: str = "") -> None:
    """Raise :class:`MissingCapabilityError` unless ``aircraft`` has its equations of motion.

    ``who`` names the caller (``"the NDI expert"``), ``instead`` what flies such an aircraft.
    """
    if has_equations(aircraft):
        return
    name = getattr(aircraft, "name", type(aircraft).__name__)
    hint = f"; fly it with {instead}" if instead else ""
    raise MissingCapabilityError(
        f"{who} needs the aircraft's equations of motion (derivatives_and_load_factor), "
        f"and aircraft {name!r} has none{hint}"
    )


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
