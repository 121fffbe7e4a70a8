"""Aircraft by name: the names the CLI and configs accept."""

from __future__ import annotations

from collections.abc import Callable

from pilotclone.aircraft.base import Aircraft
from pilotclone.aircraft.f16 import F16
from pilotclone.errors import UnknownNameError

_FACTORIES: dict[str, Callable[..., Aircraft]] = {"f16": F16}


def aircraft_names() -> list[str]:
    return sorted(_FACTORIES)


def get_aircraft(name: str, **kwargs: object) -> Aircraft:
    """Build the aircraft registered as ``name`` (e.g. ``get_aircraft("f16", xcg=0.3)``)."""
    key = name.strip().lower()
    if key not in _FACTORIES:
        raise UnknownNameError("aircraft", name, aircraft_names())
    return _FACTORIES[key](**kwargs)


def register_aircraft(name: str, factory: Callable[..., Aircraft]) -> None:
    """Make a user's model available by name (it should pass ``check_aircraft``)."""
    _FACTORIES[name.strip().lower()] = factory
