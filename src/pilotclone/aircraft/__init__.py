"""Physics layer: the aircraft protocol, the native batched F-16, trim and conformance checks."""

from pilotclone.aircraft.base import (
    CONTROL_NAMES,
    CONTROL_UNITS,
    STATE_NAMES,
    STATE_UNITS,
    Aircraft,
    ControlLimits,
    TrimPoint,
)
from pilotclone.aircraft.check import check_aircraft
from pilotclone.aircraft.f16 import F16
from pilotclone.aircraft.registry import aircraft_names, get_aircraft, register_aircraft
from pilotclone.errors import TrimError

__all__ = [
    "CONTROL_NAMES",
    "CONTROL_UNITS",
    "F16",
    "STATE_NAMES",
    "STATE_UNITS",
    "Aircraft",
    "ControlLimits",
    "TrimError",
    "TrimPoint",
    "aircraft_names",
    "check_aircraft",
    "get_aircraft",
    "register_aircraft",
]
