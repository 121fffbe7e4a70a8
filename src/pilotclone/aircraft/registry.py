"""Aircraft by name: the names the CLI and configs accept, and the options each takes.

* ``f16``: the native batched F-16 (:class:`~pilotclone.aircraft.f16.F16`); options ``xcg``
  (centre of gravity, fraction of the chord) and ``actuator_time_constant_s``.
* ``jsbsim:NAME[:MODE]``: any aircraft the ``jsbsim`` package ships
  (:class:`~pilotclone.aircraft.jsbsim.JSBSimAircraft`), ``MODE`` ``stick`` (default) or
  ``surface``; options ``dt_s`` and ``cache_dir`` (``mode`` too, if the name gives none).
  An unknown ``NAME`` is refused with the list of shipped aircraft.

Options are per aircraft: each entry declares the ones its factory takes, and an option it
does not take is refused by name. One exception keeps the command line simple: an option in
:data:`SHARED_OPTION_DEFAULTS` (the CLI passes ``--xcg 0.35`` to every aircraft) is dropped,
for an aircraft that does not take it, when it has that default value -- a JSBSim aircraft
flies with the centre of gravity of its own mass model -- and refused with any other value.
``get_aircraft(ac.name)`` builds the aircraft ``ac`` is (its name carries a JSBSim mode).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pilotclone.aircraft.base import Aircraft
from pilotclone.aircraft.f16 import F16
from pilotclone.errors import PilotcloneError, UnknownNameError

#: Options callers pass whatever the aircraft, with the value that means "the model's own".
SHARED_OPTION_DEFAULTS: dict[str, object] = {"xcg": 0.35}
#: How a JSBSim aircraft is named: ``jsbsim:f16``, ``jsbsim:A4:surface``.
JSBSIM_PATTERN = "jsbsim:NAME[:stick|surface]"


class AircraftOptionError(PilotcloneError, TypeError):
    """An option the aircraft does not take (the message names the ones it does)."""


@dataclass(frozen=True)
class AircraftEntry:
    """A registered aircraft: its factory and the keyword options the factory takes
    (``None``: whatever is given)."""

    factory: Callable[..., Aircraft]
    options: tuple[str, ...] | None = ()


_FACTORIES: dict[str, AircraftEntry] = {
    "f16": AircraftEntry(F16, ("xcg", "actuator_time_constant_s")),
}
_JSBSIM_OPTIONS = ("mode", "dt_s", "cache_dir")


def aircraft_names() -> list[str]:
    """The registered names (JSBSim's aircraft are named by :data:`JSBSIM_PATTERN`; an
    unknown one is refused with the list of those the jsbsim package ships)."""
    return sorted(_FACTORIES)


def _options(
    name: str, accepted: tuple[str, ...] | None, options: dict[str, Any]
) -> dict[str, Any]:
    """The options to pass: the accepted ones; a shared option at its default is dropped."""
    if accepted is None:
        return dict(options)
    out = {}
    for key, value in options.items():
        if key in accepted:
            out[key] = value
        elif key in SHARED_OPTION_DEFAULTS and (
            value is None or value == SHARED_OPTION_DEFAULTS[key]
        ):
            continue
        else:
            takes = ", ".join(accepted) if accepted else "none"
            raise AircraftOptionError(
                f"aircraft {name!r} takes no option {key}={value!r}; its options: {takes}"
                + (
                    " (it flies with the centre of gravity of its own mass model)"
                    if key == "xcg"
                    else ""
                )
            )
    return out


def get_aircraft(name: str, **options: Any) -> Aircraft:
    """Build the aircraft registered as ``name`` (``get_aircraft("f16", xcg=0.3)``,
    ``get_aircraft("jsbsim:f15")``, ``get_aircraft("jsbsim:A4:surface")``)."""
    key = name.strip().lower()
    if key.startswith("jsbsim:"):
        from pilotclone.aircraft.jsbsim import JSBSimAircraft, parse_jsbsim_name

        model, mode = parse_jsbsim_name(name)
        opts = _options(name, _JSBSIM_OPTIONS, options)
        if name.strip().count(":") == 2 and opts.get("mode", mode) != mode:
            raise AircraftOptionError(
                f"aircraft {name!r} names mode {mode!r} and the option mode={opts['mode']!r}"
            )
        opts["mode"] = opts.get("mode", mode)
        return JSBSimAircraft(model, **opts)
    if key not in _FACTORIES:
        raise UnknownNameError("aircraft", name, [*aircraft_names(), JSBSIM_PATTERN])
    entry = _FACTORIES[key]
    return entry.factory(**_options(name, entry.options, options))


def register_aircraft(
    name: str, factory: Callable[..., Aircraft], options: tuple[str, ...] | None = None
) -> None:
    """Make a user's model available by name (it should pass ``check_aircraft``).

    ``options``: the keyword options ``factory`` takes (``None``, the default: every option
    is passed through as given)."""
    key = name.strip().lower()
    if key.startswith("jsbsim:"):
        raise ValueError(f"names starting with 'jsbsim:' are JSBSim's aircraft, got {name!r}")
    _FACTORIES[key] = AircraftEntry(factory, options)
