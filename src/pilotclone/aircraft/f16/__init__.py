"""Native F-16: Stevens & Lewis low-fidelity model with NASA TP-1538 aerodynamic data."""

from pilotclone.aircraft.f16.model import F16

__all__ = ["F16"]
