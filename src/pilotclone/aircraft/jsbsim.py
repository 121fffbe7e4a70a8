"""JSBSim aircraft under the aircraft protocol (the only module that imports ``jsbsim``).

Any aircraft the ``jsbsim`` package ships flies by name, with no code written for it::

    ac = JSBSimAircraft("f16")                 # or get_aircraft("jsbsim:f16")
    tp = ac.trim(750.0, 15000.0)               # JSBSim's own trim, engine running, gear up
    ac.reset(np.tile(tp.state, (8, 1)), np.tile(tp.controls, (8, 1)))
    x = ac.step(commands, dt=0.04)             # (8, 4) -> (8, 13): 8 FDM instances

**Data and output.** The package's own aircraft, engine and system files
(``FGFDMExec(None)``). JSBSim is quiet: its log records go to a collector of this module
(:func:`jsbsim_log`), never to the console, and an aircraft's ``<output>`` directives are
disabled (the T38 would write ``T38.csv`` into the working folder otherwise). A trim or load
that fails raises with JSBSim's own reason.

**States** are mapped to :data:`~pilotclone.aircraft.base.STATE_NAMES` and its units:
true airspeed, alpha, beta, Euler angles (phi and psi kept continuous from step to step, as
the native model integrates them), body rates relative to the Earth, position north and east
in ft from where the run started (JSBSim's ``from-start-neu`` position, plus the ``pn``,
``pe`` of the state the run was reset to), altitude above sea level in ft, and ``pow``: the
engines' mean N2 in percent for turbines (the spool speed that sets the thrust), the mean
throttle position in percent for other engines. The load factor is JSBSim's ``Nz`` (g, +1
in level flight); :attr:`JSBSimAircraft.angular_acceleration` is (p_dot, q_dot, r_dot).

**Controls and signs.** pilotclone's sign convention is Stevens & Lewis': positive elevator
pitches the nose down, positive aileron rolls left, positive rudder yaws the nose left (the
native F-16's response to +2 deg on each, measured). JSBSim's stick pitches the nose down for
positive ``elevator-cmd-norm``, rolls right for positive ``aileron-cmd-norm`` and yaws the
nose left for positive ``rudder-cmd-norm`` (measured on the f16, f15 and A4; the tests
measure it again), so the aileron changes sign (:data:`STICK_SIGN`). Two control modes:

* ``stick`` (default): throttle 0..1 and elevator, aileron and rudder as normalised stick and
  pedal -1..1, flown through the aircraft's own flight-control system (the f16's
  fly-by-wire alpha/g limiter, roll-rate loop and yaw damper), as a pilot in a simulator
  flies it. A control is the stick plus the trim JSBSim's trim found (the trim offset is held
  and the command is written relative to it), so the trim point's controls are the total.
* ``surface``: throttle 0..1 and surface deflections in degrees, through a generated copy of
  the aircraft whose flight-control system passes the command straight to the surfaces
  (:func:`surface_passthrough`). The limits are the aircraft's own, often asymmetric
  (f15 elevator -26..+15 deg). Surfaces follow the command at once (no actuator): the limits
  have no rate.

**Batches and resets.** A batch of B aircraft is B ``FGFDMExec`` instances, stepped one
after the other in this process, each with its property nodes bound (an FDM cannot be copied
or pickled; a process pool would pay only with idle cores, see ``docs/aircraft.md``). Each
``reset`` row gets a freshly loaded FDM (JSBSim's own reset keeps rounding from what its
initial conditions held before, so only a fresh FDM replays a run bit for bit): a trim point
this process found for the same aircraft replays the trim (the first time on the FDM it was
found on); a row reset to the state and controls it already has keeps its FDM and flies on;
any other state is set through JSBSim's initial conditions (altitude, Euler angles, body
velocities, body rates), the FCS's filters and integrators starting from zero and the engine
from JSBSim's running-engine state -- close on a direct-surface model, poor on a
fly-by-wire one (its FCS integrators are not restored).

**Integration.** ``step(commands, dt)`` runs ``dt / dt_s`` JSBSim steps (``dt_s`` 0.01 s by
default). JSBSim integrates the body rates by rectangular Euler (its default rotational-rate
integrator), so a row's rates one JSBSim step later are the rates plus ``dt_s`` times
:attr:`~JSBSimAircraft.angular_acceleration` (the tests check it to 1e-6 rad/s^2).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import time
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.aircraft.base import (
    CONTROL_NAMES,
    N_CONTROLS,
    N_STATES,
    STATE_NAMES,
    STATE_UNITS,
    Array,
    ControlLimits,
    TrimPoint,
    as_batch,
)
from pilotclone.atomic import folder_lock, write_text_atomic
from pilotclone.errors import PilotcloneError, SimulationDivergedError, TrimError, UnknownNameError

#: Name prefix of JSBSim aircraft in the registry: ``jsbsim:<model>[:<mode>]``.
PREFIX = "jsbsim"
CONTROL_MODES = ("stick", "surface")
#: JSBSim's integration step (s). JSBSim aircraft are written for 1/120 s; 0.01 s divides the
#: 0.04-s sample period of the demonstrations (4 steps) and flies the same doublet.
DEFAULT_DT_S = 0.01
#: Where runs start on the Earth (any fixed point; the runs are short enough for its choice not to
#: matter, and a fixed one keeps them reproducible).
LATITUDE_DEG = 37.0
LONGITUDE_DEG = -122.0
#: Environment variable naming the cache folder of generated surface-mode aircraft.
CACHE_ENV = "PILOTCLONE_JSBSIM_CACHE"
#: Trimmed, never-flown FDMs an aircraft keeps for the first reset to each trim point.
MAX_SPARES = 256
#: Version of the pass-through generator (part of the cache key).
PASSTHROUGH_VERSION = 2

#: Sign from JSBSim's stick (and its surfaces) to pilotclone's convention, per control
#: (throttle, elevator, aileron, rudder); see the module docstring.
STICK_SIGN = np.array([1.0, 1.0, -1.0, 1.0])

STICK_UNITS: tuple[str, ...] = ("0..1", "-1..1", "-1..1", "-1..1")
SURFACE_UNITS: tuple[str, ...] = ("0..1", "deg", "deg", "deg")

# --- JSBSim property names (nowhere else in pilotclone) ------------------------------------
_STATE_PROPS = (
    "velocities/vt-fps",
    "aero/alpha-rad",
    "aero/beta-rad",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "velocities/p-rad_sec",
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
    "position/from-start-neu-n-ft",
    "position/from-start-neu-e-ft",
    "position/h-sl-ft",
)
_EXTRA_PROPS = (
    "accelerations/Nz",
    "accelerations/pdot-rad_sec2",
    "accelerations/qdot-rad_sec2",
    "accelerations/rdot-rad_sec2",
)
#: Read for the trim residual: body velocities and accelerations, alpha and beta rates.
_RESIDUAL_PROPS = (
    "velocities/u-fps",
    "velocities/v-fps",
    "velocities/w-fps",
    "accelerations/udot-ft_sec2",
    "accelerations/vdot-ft_sec2",
    "accelerations/wdot-ft_sec2",
    "aero/alphadot-rad_sec",
    "aero/betadot-rad_sec",
)
_N2 = "propulsion/engine[{i}]/n2"
_THROTTLE_POS = "fcs/throttle-pos-norm[{i}]"
_THROTTLE_CMD = "fcs/throttle-cmd-norm[{i}]"
_STICK_CMD = ("fcs/elevator-cmd-norm", "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm")
_TRIM_CMD = ("fcs/pitch-trim-cmd-norm", "fcs/roll-trim-cmd-norm", "fcs/yaw-trim-cmd-norm")
_PASS_CMD = (
    "pilotclone/elevator-cmd-rad",
    "pilotclone/aileron-cmd-rad",
    "pilotclone/rudder-cmd-rad",
)
_PASS_SURFACE = (
    "pilotclone/elevator-surface-rad",
    "pilotclone/aileron-surface-rad",
    "pilotclone/rudder-surface-rad",
)
_PASS_TRIM_NORM = (
    "pilotclone/elevator-trim-norm",
    "pilotclone/aileron-trim-norm",
    "pilotclone/rudder-trim-norm",
)
_PASS_TRIM = (
    "pilotclone/elevator-trim-rad",
    "pilotclone/aileron-trim-rad",
    "pilotclone/rudder-trim-rad",
)
_RUNNING = "propulsion/set-running"
_GEAR = "gear/gear-cmd-norm"
_TRIM = "simulation/do_simple_trim"
#: ``do_simple_trim`` mode: JSBSim's full trim (u, v, w, p, q, r accelerations to zero).
_TRIM_FULL = 1
_IC_LAT, _IC_LON, _IC_H = "ic/lat-geod-deg", "ic/long-gc-deg", "ic/h-sl-ft"
_IC_ANGLES = ("ic/phi-rad", "ic/theta-rad", "ic/psi-true-rad")
_IC_BODY_VEL = ("ic/u-fps", "ic/v-fps", "ic/w-fps")
_IC_RATES = ("ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec")
#: Surface position properties of each axis (JSBSim's FGFCS names) for the pass-through.
_FAMILY = (
    re.compile(r"^fcs/elevator-pos-(rad|deg|norm)$"),
    re.compile(r"^fcs/(?:left-|right-)?aileron-pos-(rad|deg|norm)$"),
    re.compile(r"^fcs/rudder-pos-(rad|deg|norm)$"),
)
#: The surface whose deflection an axis' command is, in order of preference.
_PRIMARY = (
    ("fcs/elevator-pos-rad", "fcs/elevator-pos-deg"),
    (
        "fcs/left-aileron-pos-rad",
        "fcs/aileron-pos-rad",
        "fcs/right-aileron-pos-rad",
        "fcs/left-aileron-pos-deg",
        "fcs/aileron-pos-deg",
        "fcs/right-aileron-pos-deg",
    ),
    ("fcs/rudder-pos-rad", "fcs/rudder-pos-deg"),
)
_AXIS_NAMES = CONTROL_NAMES[1:]


class JSBSimModelError(PilotcloneError, ValueError):
    """A JSBSim aircraft that cannot be loaded or initialised, or has no surface mode."""


# --- the jsbsim package, its log -------------------------------------------------------------
_LOG_RECORDS: deque[tuple[int, str]] = deque(maxlen=500)
_LOGGER: Any = None


def _jsbsim() -> Any:
    """The ``jsbsim`` module, quiet: ``JSBSIM_DEBUG=0`` (read by the first FGFDMExec) and
    this module's log collector installed for the calling thread (JSBSim's logger is
    per thread)."""
    global _LOGGER
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    if _LOGGER is None:

        class _Collector(jsbsim.FGLogger):  # type: ignore[misc, name-defined]
            """Keeps JSBSim's log records (level, text) instead of printing them."""

            def __init__(self) -> None:
                super().__init__()
                self._level = 0
                self._parts: list[str] = []

            def set_level(self, level: Any) -> None:
                self._level, self._parts = int(level), []

            def file_location(self, filename: str, line: int) -> None:
                self._parts.append(f"{filename}:{line}: ")

            def message(self, message: str) -> None:
                self._parts.append(message)

            def format(self, fmt: Any) -> None:
                pass

            def flush(self) -> None:
                text = "".join(self._parts).strip()
                if text:
                    _LOG_RECORDS.append((self._level, text))
                self._parts = []

        _LOGGER = _Collector()
    if jsbsim.get_logger() is not _LOGGER:
        jsbsim.set_logger(_LOGGER)
    return jsbsim


def jsbsim_log(since: int = 0) -> list[str]:
    """JSBSim's log records collected so far (the newest 500), from index ``since``."""
    return [t for _, t in list(_LOG_RECORDS)[since:]]


def _log_mark() -> int:
    return len(_LOG_RECORDS)


def _reasons(mark: int, error: BaseException | None = None) -> str:
    """JSBSim's exception (if any) and the warnings and errors it logged since ``mark``, as
    one line without repeats."""
    warn = 3  # jsbsim.LogLevel.WARN
    texts = [str(error)] if error is not None else []
    texts += [t for lv, t in list(_LOG_RECORDS)[mark:] if lv >= warn]
    out: list[str] = []
    for t in texts:
        t = " ".join(t.split())
        if t and not any(t in o or o in t for o in out):
            out.append(t)
    return "; ".join(out)


def jsbsim_root() -> Path:
    """The root folder of the jsbsim package's data (aircraft/, engine/, systems/)."""
    return Path(_jsbsim().get_default_root_dir())


def jsbsim_version() -> str:
    return str(_jsbsim().__version__)


def jsbsim_aircraft_names() -> list[str]:
    """Every aircraft the jsbsim package ships (a folder ``aircraft/NAME/NAME.xml``)."""
    folder = jsbsim_root() / "aircraft"
    return sorted(
        (d.name for d in folder.iterdir() if (d / f"{d.name}.xml").is_file()), key=str.lower
    )


def parse_jsbsim_name(name: str) -> tuple[str, str]:
    """``"jsbsim:f16"`` -> ``("f16", "stick")``; ``"jsbsim:A4:surface"`` -> ``("A4",
    "surface")``. The model is matched case-insensitively against the shipped aircraft;
    an unknown one raises :class:`UnknownNameError` listing them."""
    parts = name.strip().split(":")
    if parts[0].lower() != PREFIX or len(parts) not in (2, 3) or not parts[1]:
        raise UnknownNameError("aircraft", name, [f"{PREFIX}:NAME", f"{PREFIX}:NAME:MODE"])
    mode = parts[2].lower() if len(parts) == 3 else "stick"
    if mode not in CONTROL_MODES:
        raise UnknownNameError("JSBSim control mode", parts[2], CONTROL_MODES)
    return resolve_model(parts[1]), mode


def resolve_model(model: str) -> str:
    """The shipped aircraft named ``model`` (case-insensitive), or :class:`UnknownNameError`."""
    names = jsbsim_aircraft_names()
    if model in names:
        return model
    by_lower = {n.lower(): n for n in names}
    if model.lower() in by_lower:
        return by_lower[model.lower()]
    raise UnknownNameError("JSBSim aircraft", model, names)


def default_cache_dir() -> Path:
    """``$PILOTCLONE_JSBSIM_CACHE``, else ``$XDG_CACHE_HOME/pilotclone/jsbsim``, else
    ``~/.cache/pilotclone/jsbsim``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "pilotclone" / "jsbsim"


# --- the generated surface-mode copy -------------------------------------------------------
@dataclass(frozen=True)
class SurfaceAxis:
    """How one axis' command reaches the surfaces in the pass-through copy.

    ``primary``: the JSBSim property whose deflection (rad) the command is; ``low_rad`` /
    ``high_rad``: its limits, in its own sign; ``sign``: +1 when that property moves with
    JSBSim's stick for the axis, -1 otherwise (measured on the stock model); ``written``:
    the surface properties the pass-through writes, each with its sign relative to
    ``primary``.
    """

    primary: str
    low_rad: float
    high_rad: float
    sign: float
    written: tuple[tuple[str, float], ...]

    @property
    def trim_gain_rad(self) -> float:
        """Surface travel (rad) per unit of JSBSim's trim command."""
        return max(abs(self.low_rad), abs(self.high_rad))

    def limits_deg(self, stick_sign: float) -> tuple[float, float]:
        """The pilotclone command's limits (deg): the primary's, in pilotclone's sign."""
        a = stick_sign * self.sign * math.degrees(self.low_rad)
        b = stick_sign * self.sign * math.degrees(self.high_rad)
        return min(a, b), max(a, b)


@dataclass(frozen=True)
class SurfaceModel:
    """A generated pass-through copy: ``aircraft_path`` to give ``set_aircraft_path``, the
    three axes, and the aerodynamics' inputs the removed stick channels fed that are no
    surface of the three axes (no longer written: they keep their initial value)."""

    model: str
    aircraft_path: Path
    axes: tuple[SurfaceAxis, SurfaceAxis, SurfaceAxis]
    held_at_zero: tuple[str, ...] = ()

    def to_json(self) -> str:
        d = {
            "model": self.model,
            "axes": [
                {
                    "primary": a.primary,
                    "low_rad": a.low_rad,
                    "high_rad": a.high_rad,
                    "sign": a.sign,
                    "written": [list(w) for w in a.written],
                }
                for a in self.axes
            ],
            "held_at_zero": list(self.held_at_zero),
        }
        return json.dumps(d, indent=2)

    @classmethod
    def from_json(cls, text: str, aircraft_path: Path) -> SurfaceModel:
        d = json.loads(text)
        axes = tuple(
            SurfaceAxis(
                a["primary"],
                float(a["low_rad"]),
                float(a["high_rad"]),
                float(a["sign"]),
                tuple((str(p), float(s)) for p, s in a["written"]),
            )
            for a in d["axes"]
        )
        if len(axes) != 3:
            raise JSBSimModelError(f"{aircraft_path}: a pass-through manifest has 3 axes")
        return cls(d["model"], aircraft_path, axes, tuple(d["held_at_zero"]))  # type: ignore[arg-type]


_PROP_TOKEN = re.compile(r"[A-Za-z_][\w.\-]*(?:/[\w.\-\[\]]+)+")
_NOT_COMPONENTS = {"property", "documentation", "description"}


@dataclass
class _Component:
    element: ET.Element
    channel: ET.Element
    outputs: set[str]
    inputs: set[str]


def _component_property(name: str) -> str:
    """The property of a component named ``name`` (JSBSim's FGFCSComponent: a name without a
    slash goes under ``fcs/``, lower-cased, spaces turned to dashes)."""
    name = name.strip()
    if "/" in name:
        return name.lstrip("/")
    return "fcs/" + name.lower().replace(" ", "-")


def _components(container: ET.Element) -> list[_Component]:
    """Every FCS component in the channels under ``container``, with the properties it
    writes (its own and its ``<output>``s) and every property its text mentions."""
    out = []
    for channel in container.iter("channel"):
        for el in list(channel):
            if not isinstance(el.tag, str) or el.tag in _NOT_COMPONENTS:
                continue
            outs = {o.text.strip().lstrip("/") for o in el.iter("output") if o.text}
            if el.get("name"):
                outs.add(_component_property(el.get("name", "")))
            text = " ".join([*el.itertext(), *(v for e in el.iter() for v in e.attrib.values())])
            ins = {t.lstrip("-") for t in _PROP_TOKEN.findall(text)} - outs
            out.append(_Component(el, channel, outs, ins))
    return out


def _number(el: ET.Element | None) -> float | None:
    try:
        return float(el.text) if el is not None and el.text is not None else None
    except ValueError:
        return None


def _output_range(comp: _Component, prop: str) -> tuple[float, float] | None:
    """Limits of what ``comp`` writes to ``prop``, in rad (a ``-deg`` property's converted),
    if the component states them: an ``aerosurface_scale`` range times its gain (JSBSim's
    FGGain scales, then applies the gain, then clips), a ``clipto``, or a kinematic's
    positions."""
    el = comp.element
    lo = hi = None
    gain = _number(el.find("gain"))
    rng = el.find("range")
    if el.tag == "aerosurface_scale" and rng is not None:
        a, b = _number(rng.find("min")), _number(rng.find("max"))
        if a is not None and b is not None:
            g = 1.0 if gain is None else gain
            lo, hi = sorted((a * g, b * g))
    clip = el.find("clipto")
    if clip is not None:
        a, b = _number(clip.find("min")), _number(clip.find("max"))
        if a is not None and b is not None:
            lo = a if lo is None else max(lo, a)
            hi = b if hi is None else min(hi, b)
    if lo is None and el.tag == "kinematic":
        pos = [_number(p) for p in el.iter("position")]
        if pos and all(p is not None for p in pos):
            lo, hi = min(pos), max(pos)  # type: ignore[type-var]
    if lo is None or hi is None:
        return None
    if prop.endswith("-deg"):
        lo, hi = math.radians(lo), math.radians(hi)
    return (float(lo), float(hi))


@dataclass
class _FCSFile:
    """An XML tree holding FCS channels: the aircraft file, or a system file it names."""

    tree: ET.ElementTree
    source: Path
    target: Path  # where the copy goes, relative to the copied aircraft folder
    components: list[_Component] = field(default_factory=list)


def _fcs_files(model: str, root: Path) -> tuple[_FCSFile, list[_FCSFile]]:
    """The aircraft file and the system/autopilot/flight-control files it includes (found
    where JSBSim looks: the aircraft's ``Systems/``, its folder, the package's
    ``systems/``)."""
    folder = root / "aircraft" / model
    main_path = folder / f"{model}.xml"
    main = _FCSFile(ET.parse(main_path), main_path, Path(f"{model}.xml"))
    main.components = _components(main.tree.getroot())
    others = []
    for el in main.tree.getroot():
        if el.tag not in ("system", "autopilot", "flight_control") or not el.get("file"):
            continue
        name = el.get("file", "")
        name = name if name.endswith(".xml") else name + ".xml"
        for cand, target in (
            (folder / "Systems" / name, Path("Systems") / name),
            (folder / name, Path(name)),
            (root / "systems" / name, Path("Systems") / name),
        ):
            if cand.is_file():
                f = _FCSFile(ET.parse(cand), cand, target)
                f.components = _components(f.tree.getroot())
                others.append(f)
                break
    return main, others


def _aero_inputs(tree: ET.ElementTree) -> set[str]:
    aero = tree.getroot().find("aerodynamics")
    if aero is None:
        return set()
    return {t.lstrip("/") for t in _PROP_TOKEN.findall(" ".join(aero.itertext()))}


def _driven(comps: list[_Component], sources: set[str], family: re.Pattern[str]) -> set[int]:
    """Indices of the components downstream of ``sources``, the propagation cut at the
    axis' surface properties (which the pass-through writes itself)."""
    live = set(sources)
    driven: set[int] = set()
    changed = True
    while changed:
        changed = False
        for i, c in enumerate(comps):
            if i not in driven and c.inputs & live:
                driven.add(i)
                live |= {o for o in c.outputs if not family.match(o)}
                changed = True
    return driven


def _identify_signs(model: str, props: list[str]) -> dict[str, float]:
    """The response of each of ``props`` to +0.2 on each axis' stick, on the stock model:
    its change 0.05 s after the input, against the same run without it, from a wings-level
    initial condition at 600 ft/s, 15,000 ft (the largest change over the three axes)."""
    deltas: dict[str, float] = {}
    start = np.zeros(N_STATES)
    start[[0, 11]] = 600.0, 15000.0
    for axis in range(3):
        values = []
        for cmd in (0.0, 0.2):
            fdm = _new_fdm(model, None, DEFAULT_DT_S)
            _set_ic(fdm, _ic_from_state(start))
            fdm[_RUNNING] = -1
            fdm[_GEAR] = 0.0
            fdm[_STICK_CMD[axis]] = cmd
            for _ in range(5):
                fdm.run()
            values.append({p: fdm[p] for p in props if _has(fdm, p)})
        for p in values[0]:
            d = values[1][p] - values[0][p]
            if abs(d) > abs(deltas.get(p, 0.0)):
                deltas[p] = d
    return deltas


def surface_passthrough(model: str, cache_dir: str | Path | None = None) -> SurfaceModel:
    """The surface-mode copy of ``model``, generated into ``cache_dir`` on first use.

    The copy is the stock aircraft with each axis' stick path replaced: every FCS component
    downstream of the axis' stick and trim commands (the propagation stops at the axis'
    surface-position properties) is removed, and a system that runs first writes those
    surface properties from ``pilotclone/<axis>-cmd-rad`` plus JSBSim's trim commands (its
    full trim moves the pitch trim and the aileron and rudder sticks), clipped to the primary
    surface's limits (rad and deg properties take the deflection, norm ones the fraction of
    the limit on its side, each with the sign the stock model shows). Components that read a
    surface position (the f16's differential tail and flaperon mix) are kept and see the
    commanded surfaces. JSBSim's trim still works, and trims to the stock model's alpha (the
    tests check 0.01 deg). ``<output>`` directives are dropped. The copy goes to
    ``<cache>/<jsbsim version>-<model>-<digest>/aircraft/<model>/`` (the digest covers the
    stock files and the generator's version) with what was found in ``passthrough.json``;
    it is built in a temporary folder and renamed under a lock, so a reader never sees half
    of it. Raises :class:`JSBSimModelError` for an aircraft whose FCS writes no surface
    position with stated limits on some axis.
    """
    root = jsbsim_root()
    model = resolve_model(model)
    main, others = _fcs_files(model, root)
    digest = hashlib.sha256(f"{PASSTHROUGH_VERSION}:{model}".encode())
    for f in (main, *others):
        digest.update(f.source.read_bytes())
    cache = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    final = cache / f"{jsbsim_version()}-{model}-{digest.hexdigest()[:16]}"
    manifest = final / "passthrough.json"
    if manifest.is_file():
        return SurfaceModel.from_json(manifest.read_text(encoding="utf-8"), final / "aircraft")

    files = [main, *others]
    comps = [c for f in files for c in f.components]
    aero = _aero_inputs(main.tree)
    writers: dict[str, _Component] = {}
    for c in comps:
        for o in c.outputs:
            writers.setdefault(o, c)
    remove: set[int] = set()
    plans: list[tuple[str, tuple[float, float], list[str]]] = []
    for k in range(3):
        fam = _FAMILY[k]
        drv = _driven(comps, {_STICK_CMD[k], _TRIM_CMD[k]}, fam)
        remove |= drv
        written = sorted({o for i in drv for o in comps[i].outputs if fam.match(o)})
        cands = [p for p in _PRIMARY[k] if p in writers]
        ranked = [p for p in cands if p in aero] + [p for p in cands if p not in aero]
        found = None
        for p in ranked:
            rng = _output_range(writers[p], p)
            if rng is not None and rng[0] < 0.0 < rng[1]:
                found = (p, rng)
                break
        if found is None or not written:
            raise JSBSimModelError(
                f"JSBSim aircraft {model!r} has no surface mode: its {_AXIS_NAMES[k]} channel "
                f"writes no surface position in rad or deg with stated limits (looked for "
                f"{', '.join(_PRIMARY[k])}); fly it in stick mode"
            )
        plans.append((found[0], found[1], written))
    removed_outputs = {o for i in remove for o in comps[i].outputs}
    held = sorted(p for p in aero & removed_outputs if not any(f.match(p) for f in _FAMILY))
    deltas = _identify_signs(model, sorted({p for pl in plans for p in (pl[0], *pl[2])}))
    axes = []
    for k, (primary, rng, written) in enumerate(plans):
        d0 = deltas.get(primary, 0.0)
        if d0 == 0.0:
            raise JSBSimModelError(
                f"JSBSim aircraft {model!r}: {primary} does not respond to the "
                f"{_AXIS_NAMES[k]} stick; no surface mode for it"
            )
        signs = tuple((p, 1.0 if deltas.get(p, d0) * d0 >= 0.0 else -1.0) for p in written)
        axes.append(SurfaceAxis(primary, rng[0], rng[1], math.copysign(1.0, d0), signs))
    surf = SurfaceModel(model, final / "aircraft", tuple(axes), tuple(held))  # type: ignore[arg-type]

    # strip the removed components, add the pass-through system, write the copy
    removed_ids = {id(comps[i].element) for i in remove}
    changed = [main] + [
        f for f in others if any(id(c.element) in removed_ids for c in f.components)
    ]
    for f in changed:
        for c in f.components:
            if id(c.element) in removed_ids:
                c.channel.remove(c.element)
        for container in list(f.tree.getroot().iter()):
            for ch in [ch for ch in container if ch.tag == "channel" and len(ch) == 0]:
                container.remove(ch)
    root_el = main.tree.getroot()
    for out in root_el.findall("output"):
        root_el.remove(out)
    first = next(
        (i for i, el in enumerate(root_el) if el.tag in ("system", "autopilot", "flight_control")),
        len(root_el),
    )
    root_el.insert(first, _passthrough_system(surf))
    cache.mkdir(parents=True, exist_ok=True)
    with folder_lock(cache):
        if not manifest.is_file():
            tmp = cache / f".{final.name}.{os.getpid()}.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            dest = tmp / "aircraft" / model
            shutil.copytree(root / "aircraft" / model, dest)
            for f in changed:  # a package system file goes to Systems/, which JSBSim reads first
                ET.indent(f.tree)
                text = ET.tostring(f.tree.getroot(), encoding="unicode")
                write_text_atomic(dest / f.target, '<?xml version="1.0"?>\n' + text + "\n")
            write_text_atomic(tmp / "passthrough.json", surf.to_json())
            shutil.rmtree(final, ignore_errors=True)
            os.replace(tmp, final)
    return SurfaceModel.from_json(manifest.read_text(encoding="utf-8"), final / "aircraft")


def _passthrough_system(surf: SurfaceModel) -> ET.Element:
    """The ``<system>`` that writes the three axes' surface properties."""
    sys_el = ET.Element("system", name="pilotclone surface pass-through")
    for p in _PASS_CMD:
        ET.SubElement(sys_el, "property", value="0").text = p
    for k, ax in enumerate(surf.axes):
        ch = ET.SubElement(sys_el, "channel", name=f"pilotclone {_AXIS_NAMES[k]}")
        # JSBSim's full trim moves the pitch trim and the aileron and rudder sticks
        t = ET.SubElement(ch, "summer", name=_PASS_TRIM_NORM[k])
        ET.SubElement(t, "input").text = _TRIM_CMD[k]
        ET.SubElement(t, "input").text = _STICK_CMD[k]
        g = ET.SubElement(ch, "pure_gain", name=_PASS_TRIM[k])
        ET.SubElement(g, "input").text = _PASS_TRIM_NORM[k]
        ET.SubElement(g, "gain").text = repr(ax.sign * ax.trim_gain_rad)
        s = ET.SubElement(ch, "summer", name=_PASS_SURFACE[k])
        ET.SubElement(s, "input").text = _PASS_CMD[k]
        ET.SubElement(s, "input").text = _PASS_TRIM[k]
        clip = ET.SubElement(s, "clipto")
        ET.SubElement(clip, "min").text = repr(ax.low_rad)
        ET.SubElement(clip, "max").text = repr(ax.high_rad)
        for j, (prop, sign) in enumerate(ax.written):
            src = ("-" if sign < 0 else "") + _PASS_SURFACE[k]
            name = f"pilotclone/{_AXIS_NAMES[k]}-out-{j}"
            if prop.endswith("-norm"):
                # the fraction of the limit on its side: JSBSim's zero-centred scaling
                lo, hi = sorted((sign * ax.low_rad, sign * ax.high_rad))
                c = ET.SubElement(ch, "aerosurface_scale", name=name)
                ET.SubElement(c, "input").text = src
                dom = ET.SubElement(c, "domain")
                ET.SubElement(dom, "min").text = repr(lo)
                ET.SubElement(dom, "max").text = repr(hi)
                rng = ET.SubElement(c, "range")
                ET.SubElement(rng, "min").text = "-1"
                ET.SubElement(rng, "max").text = "1"
            else:
                c = ET.SubElement(ch, "pure_gain", name=name)
                ET.SubElement(c, "input").text = src
                ET.SubElement(c, "gain").text = repr(
                    math.degrees(1.0) if prop.endswith("-deg") else 1.0
                )
            ET.SubElement(c, "output").text = prop
    return sys_el


# --- one FDM ---------------------------------------------------------------------------------
def _new_fdm(model: str, aircraft_path: Path | None, dt_s: float) -> Any:
    """A loaded, quiet FGFDMExec of ``model`` (the package's data, or ``aircraft_path``),
    output directives disabled."""
    jsbsim = _jsbsim()
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    if aircraft_path is not None:
        fdm.set_aircraft_path(str(aircraft_path))
    mark = _log_mark()
    try:
        ok = fdm.load_model(model)
    except jsbsim.BaseError as e:
        raise JSBSimModelError(
            f"JSBSim could not load aircraft {model!r}: {_reasons(mark, e)}"
        ) from None
    if not ok:
        raise JSBSimModelError(f"JSBSim could not load aircraft {model!r}: {_reasons(mark)}")
    fdm.disable_output()
    fdm.set_dt(dt_s)
    return fdm


def _has(fdm: Any, prop: str) -> bool:
    return bool(fdm.get_property_manager().hasNode(prop))


def _set_ic(fdm: Any, values: dict[str, float]) -> None:
    """Set the initial conditions (position first, then ``values`` in order) and run them."""
    jsbsim = _jsbsim()
    fdm[_IC_LAT] = LATITUDE_DEG
    fdm[_IC_LON] = LONGITUDE_DEG
    for k, v in values.items():
        fdm[k] = v
    mark = _log_mark()
    try:
        fdm.run_ic()
    except jsbsim.BaseError as e:
        raise JSBSimModelError(
            f"JSBSim could not initialise aircraft {fdm.get_model_name()!r}: {_reasons(mark, e)}"
        ) from None


def _ic_from_state(x: Sequence[float]) -> dict[str, float]:
    """Initial conditions for a state (13,): altitude, Euler angles, body velocities, body
    rates, in this order (JSBSim's setters keep part of what was set before -- a new theta
    keeps the velocity in the local frame -- so the order matters)."""
    vt, al, be = float(x[0]), float(x[1]), float(x[2])
    ic = {_IC_H: float(x[11])}
    ic.update(zip(_IC_ANGLES, (float(x[3]), float(x[4]), float(x[5]) % (2 * math.pi))))
    uvw = (
        vt * math.cos(al) * math.cos(be),
        vt * math.sin(be),
        vt * math.sin(al) * math.cos(be),
    )
    ic.update(zip(_IC_BODY_VEL, uvw))
    ic.update(zip(_IC_RATES, (float(x[6]), float(x[7]), float(x[8]))))
    return ic


@dataclass(frozen=True)
class _TrimRequest:
    speed_fps: float
    altitude_ft: float
    gamma_rad: float


def _trim_procedure(fdm: Any, req: _TrimRequest, label: str) -> None:
    """The trim that works for the package's aircraft: initial conditions, engines running (else
    JSBSim "trims" with the engine off), gear up, ``do_simple_trim`` (JSBSim's full trim).
    Raises :class:`TrimError` with JSBSim's reason."""
    jsbsim = _jsbsim()
    start = np.zeros(N_STATES)  # wings level at zero alpha, on the flight path
    start[[0, 4, 11]] = req.speed_fps, req.gamma_rad, req.altitude_ft
    _set_ic(fdm, _ic_from_state(start))
    fdm[_RUNNING] = -1
    fdm[_GEAR] = 0.0
    mark = _log_mark()
    try:
        fdm[_TRIM] = _TRIM_FULL
    except jsbsim.TrimFailureError as e:
        why = _reasons(mark, e)
        raise TrimError(
            f"trim of {label} at {req.speed_fps:g} ft/s, {req.altitude_ft:g} ft "
            f"(gamma {req.gamma_rad:g} rad) failed: JSBSim: {why}"
            + ("" if "trimmable" in why else " (its full trim did not converge there)")
        ) from None


_PI = math.pi
_TWO_PI = 2 * math.pi


class _NotFinite(Exception):
    """A command row that is not finite (turned into a ValueError naming the row)."""


@dataclass(frozen=True)
class _CommandMap:
    """From pilotclone's controls to JSBSim's: clip to ``low``..``high``, then
    ``scale * u - held`` (``held``: what the row's trim holds), as plain float lists."""

    low: list[float]
    high: list[float]
    scale: list[float]


@dataclass(frozen=True)
class _Spec:
    """What an FDM row is built from."""

    name: str
    model: str
    mode: str
    dt_s: float
    aircraft_path: Path | None
    n_engines: int
    turbine: bool


class _Row:
    """One FGFDMExec, initialised once, with its property nodes bound (reading a bound node
    takes ~0.1 us, a property path ~0.5 us).

    A row is initialised once (:meth:`trim` or :meth:`set_state`) on a freshly loaded FDM:
    JSBSim's ``ResetToInitialConditions`` re-initialises the FCS and engines, but its
    initial-condition setters keep rounding from what was set before (a replayed trim then
    differs in the 12th digit), so a fresh load is what makes a replay bit-exact.
    """

    def __init__(self, spec: _Spec) -> None:
        self.spec = spec
        self.fdm = _new_fdm(spec.model, spec.aircraft_path, spec.dt_s)
        pm = self.fdm.get_property_manager()

        def node(p: str) -> Any:
            n = pm.get_node(p)
            if n is None:
                raise JSBSimModelError(f"JSBSim aircraft {spec.model!r} has no property {p}")
            return n

        n_eng = spec.n_engines
        power = [(_N2 if spec.turbine else _THROTTLE_POS).format(i=i) for i in range(n_eng)]
        self._get = [node(p).get_double_value for p in (*_STATE_PROPS, *power)]
        self._get_extra = [node(p).get_double_value for p in _EXTRA_PROPS]
        self._power_scale = (1.0 if spec.turbine else 100.0) / n_eng
        self._set_throttle = [
            node(_THROTTLE_CMD.format(i=i)).set_double_value for i in range(n_eng)
        ]
        cmds = _PASS_CMD if spec.mode == "surface" else _STICK_CMD
        self._set_axis = [node(p).set_double_value for p in cmds]
        self._trim_nodes = [node(p) for p in _TRIM_CMD]
        self._stick_nodes = [node(p) for p in _STICK_CMD]
        self.run = self.fdm.run
        self.initialised = False
        self.read = self._read_one if n_eng == 1 and spec.turbine else self._read_mean
        # the run in flight (start_flight): command map, trim-held part, last write, and
        # what maps JSBSim's angles and positions onto pilotclone's
        self.map = _CommandMap([], [], [])
        self.held: list[float] = [0.0] * N_CONTROLS
        self.last: list[float] = []
        self.angles = [0.0, 0.0]
        self.turns = [0.0, 0.0]
        self.offset = [0.0, 0.0]
        self.u: list[float] = [0.0] * N_CONTROLS
        self.diverged = False

    def _read_one(self) -> list[float]:
        """The state (13,) in JSBSim's units and frame: 12 states, then the N2 (%)."""
        return [g() for g in self._get]

    def _read_mean(self) -> list[float]:
        """The state (13,): 12 states, then the engines' mean N2 or throttle position (%)."""
        v = [g() for g in self._get]
        v[12:] = [sum(v[12:]) * self._power_scale]
        return v

    def extras(self) -> list[float]:
        """Nz (g), pdot, qdot, rdot (rad/s^2) at the current state."""
        return [g() for g in self._get_extra]

    def write(self, values: Sequence[float]) -> None:
        """JSBSim commands: throttle (all engines), then the three axes' commands."""
        for s in self._set_throttle:
            s(values[0])
        for s, v in zip(self._set_axis, values[1:]):
            s(v)

    def trims(self) -> list[float]:
        """JSBSim's trim commands (pitch, roll, yaw), -1..1."""
        return [n.get_double_value() for n in self._trim_nodes]

    def sticks(self) -> list[float]:
        """JSBSim's stick and pedal commands, -1..1 (its full trim moves the aileron and
        rudder sticks, and the pitch trim rather than the elevator stick)."""
        return [n.get_double_value() for n in self._stick_nodes]

    def held_offsets(self) -> list[float]:
        """What the trim holds of each axis' command, in the units the row writes: the trim
        commands in stick mode (the sticks are written); in surface mode, trim plus stick,
        which the pass-through adds to the written command."""
        t = self.trims()
        if self.spec.mode == "surface":
            return [a + b for a, b in zip(t, self.sticks())]
        return t

    def _start(self) -> None:
        if self.initialised:
            raise RuntimeError("a JSBSim row is initialised once; build a new one")
        self.initialised = True

    def trim(self, req: _TrimRequest) -> None:
        """JSBSim's full trim at the request; raises TrimError."""
        self._start()
        _trim_procedure(self.fdm, req, self.spec.name)

    def set_state(self, x: Array, js_cmd: list[float]) -> None:
        """Initial conditions from a state (13,), trims zero, commands ``js_cmd``."""
        self._start()
        self.write(js_cmd)
        _set_ic(self.fdm, _ic_from_state(x))
        self.fdm[_RUNNING] = -1
        self.fdm[_GEAR] = 0.0

    def residual(self) -> float:
        """Stevens & Lewis' trim cost (see :class:`TrimPoint`) from JSBSim's derivatives."""
        u, v, w, ud, vd, wd, ad, bd = (self.fdm[p] for p in _RESIDUAL_PROPS)
        vt = math.sqrt(u * u + v * v + w * w)
        vtd = (u * ud + v * vd + w * wd) / vt
        pd, qd, rd = (self.fdm[p] for p in _EXTRA_PROPS[1:])
        return vtd**2 + 100.0 * (ad**2 + bd**2) + 10.0 * (pd**2 + qd**2 + rd**2)

    def surface_rad(self) -> list[float]:
        return [self.fdm[p] for p in _PASS_SURFACE]

    def start_flight(
        self,
        cmd_map: _CommandMap,
        held: list[float],
        x0: list[float],
        u0: list[float],
        replayed: bool,
    ) -> list[float]:
        """Begin a run at ``x0`` (13,) under controls ``u0`` (4,) with ``held`` (4,) of each
        command held by the trim; returns the state as pilotclone reports it (``x0`` itself
        for a replayed trim). The commands ``u0`` maps to count as written: the FDM holds
        them (a trim left its own values, which a step under ``u0`` leaves untouched)."""
        self.map, self.held, self.u = cmd_map, held, list(u0)
        self.last = [u * a - h for u, a, h in zip(u0, cmd_map.scale, held)]
        r = self.read()
        self.angles = [r[3], r[5]]
        self.turns = [
            float(np.rint((x0[3] - r[3]) / _TWO_PI)),
            float(np.rint((x0[5] - r[5]) / _TWO_PI)),
        ]
        self.offset = [x0[9] - r[9], x0[10] - r[10]]
        if replayed:
            return list(x0)
        r[3] += _TWO_PI * self.turns[0]
        r[5] += _TWO_PI * self.turns[1]
        r[9], r[10] = x0[9], x0[10]
        return r

    def step(self, c: list[float], n: int) -> list[float] | None:
        """One protocol step of this row: clip the command ``c`` (4,), write what changed,
        run ``n`` JSBSim steps, read, and map to pilotclone's state. Returns the state (13,)
        and keeps the applied controls in ``u``; returns ``None`` if JSBSim stopped the run
        or the state is not finite (then ``diverged`` is set).

        Plain Python floats, one call per row: for one aircraft the fixed cost of a dozen
        small numpy calls per step would exceed JSBSim's own step."""
        m, h = self.map, self.held
        lo, hi, a = m.low, m.high, m.scale
        u0 = min(max(c[0], lo[0]), hi[0])
        u1 = min(max(c[1], lo[1]), hi[1])
        u2 = min(max(c[2], lo[2]), hi[2])
        u3 = min(max(c[3], lo[3]), hi[3])
        if not math.isfinite(u0 + u1 + u2 + u3):
            raise _NotFinite
        js = [u0 * a[0] - h[0], u1 * a[1] - h[1], u2 * a[2] - h[2], u3 * a[3] - h[3]]
        if js != self.last:
            self.write(js)
            self.last = js
        run = self.run
        for _ in range(n):
            if not run():
                return None
        r = self.read()
        ang, t = self.angles, self.turns
        jump = r[3] - ang[0]
        if jump > _PI or jump < -_PI:
            t[0] -= float(np.rint(jump / _TWO_PI))
        jump = r[5] - ang[1]
        if jump > _PI or jump < -_PI:
            t[1] -= float(np.rint(jump / _TWO_PI))
        ang[0], ang[1] = r[3], r[5]
        r[3] += _TWO_PI * t[0]
        r[5] += _TWO_PI * t[1]
        r[9] += self.offset[0]
        r[10] += self.offset[1]
        self.u = [u0, u1, u2, u3]
        if not math.isfinite(sum(r)):
            self.diverged = True
            return None
        return r


# --- the aircraft ----------------------------------------------------------------------------
#: Trim points found in this process: (aircraft name, dt, state bytes, controls bytes) ->
#: the request, so that ``reset`` to one replays the trim.
_TRIMS: dict[tuple[str, float, bytes, bytes], _TrimRequest] = {}


class JSBSimAircraft:
    """A batch of JSBSim aircraft under the aircraft protocol (see the module docstring).

    Parameters
    ----------
    model:
        A shipped aircraft (:func:`jsbsim_aircraft_names`), e.g. ``"f16"``, ``"f15"``, ``"A4"``.
    mode:
        ``"stick"`` (default) or ``"surface"``.
    dt_s:
        JSBSim's integration step; ``step(dt)`` runs ``dt / dt_s`` JSBSim steps.
    cache_dir:
        Folder of the generated surface-mode copies (default :func:`default_cache_dir`).

    It offers :attr:`angular_acceleration` (what INDI feeds back) and no equations of motion
    (``derivatives``): the NDI expert refuses it.
    """

    state_names = STATE_NAMES
    state_units = STATE_UNITS
    control_names = CONTROL_NAMES

    def __init__(
        self,
        model: str = "f16",
        *,
        mode: str = "stick",
        dt_s: float = DEFAULT_DT_S,
        cache_dir: str | Path | None = None,
    ) -> None:
        if mode not in CONTROL_MODES:
            raise UnknownNameError("JSBSim control mode", mode, CONTROL_MODES)
        if not (isinstance(dt_s, int | float) and 0.0 < dt_s <= 0.05):
            raise ValueError(f"dt_s must be a JSBSim step in (0, 0.05] s, got {dt_s!r}")
        self.model = resolve_model(model)
        self.mode = mode
        self.dt_s = float(dt_s)
        self.name = f"{PREFIX}:{self.model}" + (":surface" if mode == "surface" else "")
        self.surface: SurfaceModel | None = None
        self._cache = cache_dir
        path = None
        if mode == "surface":
            self.surface = surface_passthrough(self.model, cache_dir)
            path = self.surface.aircraft_path
        probe = _new_fdm(self.model, path, self.dt_s)
        n_eng = int(probe.get_propulsion().get_num_engines())
        if n_eng < 1:
            raise JSBSimModelError(f"JSBSim aircraft {self.model!r} has no engine to fly with")
        turbine = _has(probe, _N2.format(i=0))
        del probe
        self._spec = _Spec(self.name, self.model, mode, self.dt_s, path, n_eng, turbine)
        #: what the state's ``pow`` is for this aircraft
        self.power_source = "mean N2" if turbine else "mean throttle position"
        # command map: JSBSim value = a * u - held (held: what each row's trim holds)
        if self.surface is not None:
            axes = self.surface.axes
            lims = [ax.limits_deg(STICK_SIGN[k + 1]) for k, ax in enumerate(axes)]
            low = np.array([0.0, *(lo for lo, _ in lims)])
            high = np.array([1.0, *(hi for _, hi in lims)])
            self._a = np.array(
                [1.0, *(STICK_SIGN[k + 1] * ax.sign * math.pi / 180 for k, ax in enumerate(axes))]
            )
            self._trim_gain = np.array([0.0, *(ax.sign * ax.trim_gain_rad for ax in axes)])
            self.control_units = SURFACE_UNITS
        else:
            low, high = np.array([0.0, -1.0, -1.0, -1.0]), np.ones(N_CONTROLS)
            self._a = STICK_SIGN.copy()
            self._trim_gain = np.array([0.0, 1.0, 1.0, 1.0])
            self.control_units = STICK_UNITS
        self.control_limits = ControlLimits(low=low, high=high, rate=np.full(N_CONTROLS, np.inf))
        self._map = _CommandMap(low.tolist(), high.tolist(), self._a.tolist())
        self._rows: list[_Row] = []
        #: trimmed, never-flown FDMs by trim key: the first reset to a trim point takes one
        self._spares: dict[tuple[str, float, bytes, bytes], _Row] = {}
        self._x: Array | None = None
        self._u: Array | None = None  # None: not gathered from the rows since the last step
        self._extra: Array | None = None  # (B, 4) Nz, pdot, qdot, rdot; None: not read yet
        self._dt_last, self._n_last = math.nan, 0

    def __repr__(self) -> str:
        return f"JSBSimAircraft({self.model!r}, mode={self.mode!r}, dt_s={self.dt_s})"

    # --- protocol: state ----------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return 0 if self._x is None else self._x.shape[0]

    def _require(self) -> Array:
        if self._x is None:
            raise RuntimeError(f"{self.name}: call reset(x0) before stepping or reading the state")
        return self._x

    @property
    def state(self) -> Array:
        """Current states (B, 13); a read-only view."""
        v = self._require().view()
        v.setflags(write=False)
        return v

    @property
    def controls(self) -> Array:
        """Applied controls (B, 4): the clipped commands, in :attr:`control_units`."""
        self._require()
        if self._u is None:
            self._u = np.array([r.u for r in self._rows])
            self._u.setflags(write=False)
        return self._u

    def _extras(self) -> Array:
        self._require()
        if self._extra is None:  # read on demand: four fewer reads per row and step
            self._extra = np.array([r.extras() for r in self._rows])
        return self._extra

    @property
    def load_factor(self) -> Array:
        """Normal load factor (B,) in g (JSBSim's Nz, +1 in level flight)."""
        return self._extras()[:, 0].copy()

    @property
    def angular_acceleration(self) -> Array:
        """Body angular accelerations (B, 3) ``(p_dot, q_dot, r_dot)``, rad/s^2, as JSBSim
        computed them at the current state (the rates one JSBSim step later are the rates
        plus ``dt_s`` times these): the measurement INDI feeds back."""
        return self._extras()[:, 1:4].copy()

    @property
    def trim_offsets(self) -> Array:
        """(B, 4) the part of each control the trim holds, in pilotclone's units and sign
        (the rest is written as the command each step)."""
        self._require()
        return np.array([r.held for r in self._rows]) / self._a

    def control_effectiveness(
        self, trim: TrimPoint, *, delta: Sequence[float] | None = None, steps: int = 1
    ) -> tuple[Array, Array]:
        """Identify the control effectiveness at ``trim`` (the INDI hook): the change of the
        body angular accelerations per unit of elevator, aileron and rudder.

        Four FDMs start from the trim point (a replay, so this aircraft's batch is left as it
        is): one under the trim controls and one per surface under the trim plus
        ``delta[j]`` (default 2 % of the surface's travel), for ``steps`` JSBSim steps.
        Returns ``(G, w_dot)``: ``G`` (3, 3) in rad/s^2 per control unit, rows (p_dot, q_dot,
        r_dot), columns (elevator, aileron, rudder), and the trim's own angular
        accelerations (3,). In surface mode one step sees the surfaces' full effect; in
        stick mode the FCS (filters, rate limits, feedback) is in the path, and ``steps``
        sets how much of it the identification includes.
        """
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        span = self.control_limits.high - self.control_limits.low
        d = 0.02 * span[1:] if delta is None else np.asarray(delta, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d == 0.0):
            raise ValueError(f"delta must be 3 finite non-zero control changes, got {delta!r}")
        probe = JSBSimAircraft(self.model, mode=self.mode, dt_s=self.dt_s, cache_dir=self._cache)
        u = np.tile(trim.controls, (4, 1))
        u[1:, 1:] += np.diag(d)
        probe.reset(np.tile(trim.state, (4, 1)), np.tile(trim.controls, (4, 1)))
        probe.step(u, steps * self.dt_s)
        acc = probe.angular_acceleration
        applied = probe.controls[1:, 1:] - trim.controls[1:]  # clipped at a limit: less
        return (acc[1:] - acc[0]).T / np.diag(applied), acc[0]

    # --- protocol: simulation -----------------------------------------------------------
    def reset(self, x0: Array, u0: Array | None = None) -> Array:
        """Set the batch to states ``x0`` (B, 13) with controls ``u0`` (B, 4; default zero,
        clipped). A row given a trim point found in this process replays the trim; a row
        given the state and controls it has keeps flying as it is; other rows start from
        JSBSim initial conditions (see the module docstring). Returns a copy of the
        states."""
        x0 = as_batch("x0", x0, N_STATES)
        b = x0.shape[0]
        u0 = np.zeros((b, N_CONTROLS)) if u0 is None else as_batch("u0", u0, N_CONTROLS)
        if u0.shape[0] != b:
            raise ValueError(f"u0 must have shape ({b}, 4), got {u0.shape}")
        u0 = self.control_limits.clip(u0)
        keep = np.zeros(b, dtype=bool)
        if self._x is not None and self._x.shape[0] == b:
            keep = (x0 == self._x).all(axis=1) & (u0 == self.controls).all(axis=1)
        x = x0.copy()
        rows: list[_Row] = []
        for i in range(b):
            if keep[i]:
                rows.append(self._rows[i])
                continue
            key = (self.name, self.dt_s, x0[i].tobytes(), u0[i].tobytes())
            req = _TRIMS.get(key)
            held = [0.0] * N_CONTROLS
            if req is not None:
                row = self._spares.pop(key, None)
                if row is None:
                    row = _Row(self._spec)
                    row.trim(req)
                held[1:] = (np.asarray(row.held_offsets()) * self._trim_gain[1:]).tolist()
            else:
                row = _Row(self._spec)
                row.set_state(x0[i], (u0[i] * self._a).tolist())
            x[i] = row.start_flight(
                self._map, held, x0[i].tolist(), u0[i].tolist(), req is not None
            )
            rows.append(row)
        self._rows = rows
        self._u = u0.copy()
        self._u.setflags(write=False)
        self._x, self._extra = x, None
        return self._x.copy()

    def step(self, commands: Array, dt: float) -> Array:
        """Advance the batch by ``dt`` s (a multiple of ``dt_s``) under ``commands`` (B, 4;
        clipped to the limits). Returns the new states (read-only). A row JSBSim stops, or
        whose state is not finite, raises :class:`SimulationDivergedError` naming it (the
        other rows have advanced); a command that is not finite is a ``ValueError``."""
        x = self._require()
        b = x.shape[0]
        cmd = np.asarray(commands, dtype=np.float64)
        if cmd.shape != (b, N_CONTROLS):
            cmd = as_batch("commands", cmd, N_CONTROLS, finite=False)
            if cmd.shape[0] != b:
                raise ValueError(f"commands must have shape ({b}, 4), got {cmd.shape}")
        n = self._n_steps(dt)
        cl = cmd.tolist()
        try:
            out = [r.step(c, n) for r, c in zip(self._rows, cl)]
        except _NotFinite:
            bad = [i for i, c in enumerate(cl) if not all(map(math.isfinite, c))]
            raise ValueError(
                f"commands are not finite in batch rows {bad[:10]}; every entry must be finite"
            ) from None
        self._extra = self._u = None
        if None in out:
            bad = [i for i, o in enumerate(out) if o is None]
            nonfinite = [i for i in bad if self._rows[i].diverged]
            why = "non-finite state" if nonfinite else "JSBSim stopped the run"
            raise SimulationDivergedError(f"{self.name}: {why} in batch rows {bad[:10]}", rows=bad)
        xn = np.array(out)
        xn.setflags(write=False)
        self._x = xn
        return xn

    def _n_steps(self, dt: float) -> int:
        """JSBSim steps in ``dt`` (a positive multiple of ``dt_s``), or a ValueError."""
        if dt == self._dt_last:
            return self._n_last
        n = round(dt / self.dt_s) if dt > 0 else 0
        if n < 1 or abs(n * self.dt_s - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(
                f"dt must be a positive multiple of the JSBSim step dt_s={self.dt_s} s, got {dt}"
            )
        self._dt_last, self._n_last = dt, n
        return n

    # --- protocol: trim -----------------------------------------------------------------
    def trim(
        self,
        speed_fps: float,
        altitude_ft: float,
        *,
        gamma_rad: float = 0.0,
        turn_rate_rps: float = 0.0,
        pullup_rate_rps: float = 0.0,
    ) -> TrimPoint:
        """Steady wings-level flight at ``speed_fps``, ``altitude_ft`` and flight-path angle
        ``gamma_rad``, by JSBSim's full trim with the engines running and the gear up.

        Raises :class:`TrimError` with JSBSim's reason when it fails; turns and pull-ups
        (``turn_rate_rps``, ``pullup_rate_rps`` non-zero) are not offered.
        """
        pt = self.trim_batch(
            [speed_fps],
            [altitude_ft],
            gamma_rad=gamma_rad,
            turn_rate_rps=turn_rate_rps,
            pullup_rate_rps=pullup_rate_rps,
        )[0]
        assert pt is not None
        return pt

    def trim_grid(
        self, speeds_fps: Sequence[float], altitudes_ft: Sequence[float], **conditions: float
    ) -> list[TrimPoint]:
        """Trim every (speed, altitude) pair of the grid, speed-major order."""
        s, a = np.meshgrid(
            np.asarray(speeds_fps, float), np.asarray(altitudes_ft, float), indexing="ij"
        )
        return self.trim_batch(s.ravel(), a.ravel(), **conditions)  # type: ignore[return-value]

    def trim_batch(
        self,
        speeds_fps: Sequence[float],
        altitudes_ft: Sequence[float],
        *,
        gamma_rad: float = 0.0,
        turn_rate_rps: float = 0.0,
        pullup_rate_rps: float = 0.0,
        strict: bool = True,
        errors: list[tuple[int, str]] | None = None,
    ) -> list[TrimPoint | None]:
        """Trim N points (one after the other, each on a freshly loaded FDM, which the first
        reset to the point then flies). With ``strict`` (default) the first failure raises
        :class:`TrimError`; otherwise it is ``None`` in the result and ``(index, reason)`` is
        appended to ``errors``."""
        vt_all = np.asarray(speeds_fps, dtype=np.float64).ravel()
        h_all = np.asarray(altitudes_ft, dtype=np.float64).ravel()
        if vt_all.shape != h_all.shape or vt_all.size == 0:
            raise ValueError(
                f"speeds and altitudes must be equal-length, got {vt_all.shape}, {h_all.shape}"
            )
        if turn_rate_rps != 0.0 or pullup_rate_rps != 0.0:
            raise TrimError(
                f"{self.name} trims wings-level flight at a flight-path angle (gamma_rad); "
                f"turn_rate_rps={turn_rate_rps:g} and pullup_rate_rps={pullup_rate_rps:g} "
                "must be 0"
            )
        if not (math.isfinite(gamma_rad) and abs(gamma_rad) < math.pi / 2):
            raise TrimError(f"gamma_rad must be within (-pi/2, pi/2), got {gamma_rad!r}")
        out: list[TrimPoint | None] = []
        for i, (v, h) in enumerate(zip(vt_all.tolist(), h_all.tolist())):
            try:
                out.append(self._trim_one(_TrimRequest(v, h, float(gamma_rad))))
            except TrimError as e:
                if strict:
                    raise
                if errors is not None:
                    errors.append((i, str(e)))
                out.append(None)
        return out

    def _trim_one(self, req: _TrimRequest) -> TrimPoint:
        if not (math.isfinite(req.speed_fps) and req.speed_fps > 0.0):
            raise TrimError(f"cannot trim {self.name} at speed {req.speed_fps:g} ft/s: must be > 0")
        if not (math.isfinite(req.altitude_ft) and -1000.0 <= req.altitude_ft <= 100_000.0):
            raise TrimError(
                f"cannot trim {self.name} at altitude {req.altitude_ft:g} ft: valid -1000..100000"
            )
        row = _Row(self._spec)
        row.trim(req)
        x = np.array(row.read())
        x[9:11] = 0.0  # a run starts at pn = pe = 0
        x[3:6:2] = (x[3:6:2] + np.pi) % (2 * np.pi) - np.pi  # phi, psi within -pi..pi
        u = np.empty(N_CONTROLS)
        u[0] = row.fdm[_THROTTLE_CMD.format(i=0)]
        if self.surface is not None:
            u[1:] = np.asarray(row.surface_rad()) / self._a[1:]
        else:
            u[1:] = (np.asarray(row.trims()) + np.asarray(row.sticks())) / self._a[1:]
        u = self.control_limits.clip(u)
        tp = TrimPoint(
            aircraft=self.name,
            speed_fps=req.speed_fps,
            altitude_ft=req.altitude_ft,
            state=x,
            controls=u,
            residual=row.residual(),
            gamma_rad=req.gamma_rad,
            control_units=self.control_units,
        )
        key = (self.name, self.dt_s, tp.state.tobytes(), tp.controls.tobytes())
        _TRIMS[key] = req
        if len(self._spares) >= MAX_SPARES:
            self._spares.pop(next(iter(self._spares)))
        self._spares[key] = row
        return tp


# --- the peer measurement of the simulation benchmark --------------------------------------
@dataclass(frozen=True)
class JSBSimTiming:
    model: str
    dt_s: float
    steps: int
    seconds: float
    trimmed: bool

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds

    @property
    def realtime_factor(self) -> float:
        return self.steps * self.dt_s / self.seconds


def stock_fdm(
    model: str = "f16",
    *,
    dt_s: float = DEFAULT_DT_S,
    speed_fps: float = 750.0,
    altitude_ft: float = 15000.0,
) -> Any:
    """A raw, quiet ``FGFDMExec`` of a stock aircraft, trimmed as the adapter trims (the peer
    of the benchmarks). A failed trim raises :class:`TrimError` whose second argument is the
    untrimmed FDM."""
    fdm = _new_fdm(resolve_model(model), None, dt_s)
    try:
        _trim_procedure(fdm, _TrimRequest(speed_fps, altitude_ft, 0.0), model)
    except TrimError as e:
        raise TrimError(str(e), fdm) from None
    return fdm


def time_stock_run(
    model: str = "f16",
    *,
    steps: int = 20000,
    dt_s: float = 1.0 / 120.0,
    speed_fps: float = 750.0,
    altitude_ft: float = 15000.0,
) -> JSBSimTiming:
    """Wall time of ``steps`` calls of ``FGFDMExec.run()`` for a stock JSBSim aircraft.

    Set-up (load, initial conditions, trim) is not timed. The trim is the adapter's (engine
    running, gear up, ``simulation/do_simple_trim``); a failed trim is reported, not raised.
    """
    trimmed = True
    try:
        fdm = stock_fdm(model, dt_s=dt_s, speed_fps=speed_fps, altitude_ft=altitude_ft)
    except TrimError as e:
        fdm, trimmed = e.args[1], False
    run = fdm.run
    t0 = time.perf_counter()
    for _ in range(steps):
        run()
    seconds = time.perf_counter() - t0
    return JSBSimTiming(model, dt_s, steps, seconds, trimmed)
