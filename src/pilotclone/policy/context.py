"""The flight context a policy was trained in, and the check that refuses another.

A policy learns one aircraft's responses, at one sample period, in one control mode, from one
expert. :func:`flight_context` describes that (aircraft name, centre of gravity, sample
period, control mode and units, expert); it is stored in the checkpoint's ``context``
(:class:`~pilotclone.policy.checkpoint.PolicyCheckpoint`). :func:`check_flight_context`
compares a checkpoint's context with where it is about to fly and raises
:class:`FlightContextError` naming every difference, unless the caller allows the mismatch
(transfer does: it is how a pilot moves to another aircraft, and the transferred checkpoint
then records the new context).

A checkpoint written before contexts were recorded has an empty ``context``; its aircraft
(``PolicyCheckpoint.aircraft``) is then all that is known, and only that is compared.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pilotclone.errors import PilotcloneError
from pilotclone.sim.rollout import SAMPLE_DT_S

if TYPE_CHECKING:
    from pilotclone.aircraft.base import Aircraft
    from pilotclone.policy.checkpoint import PolicyCheckpoint

#: the keys :func:`flight_context` writes and :func:`check_flight_context` compares
CONTEXT_KEYS: tuple[str, ...] = (
    "aircraft",
    "xcg",
    "sample_dt_s",
    "control_mode",
    "control_units",
    "expert",
)


class FlightContextError(PilotcloneError, ValueError):
    """A policy asked to fly in another flight context than it was trained in."""


def control_mode(aircraft: Aircraft) -> str:
    """``stick`` or ``surface`` for a JSBSim aircraft (its ``mode``), ``surface`` otherwise
    (the native F-16 takes surface deflections in degrees)."""
    return str(getattr(aircraft, "mode", "surface"))


def flight_context(
    aircraft: Aircraft, *, expert: str, sample_dt_s: float = SAMPLE_DT_S
) -> dict[str, Any]:
    """The context of a policy trained on ``aircraft`` from ``expert``'s labels."""
    xcg = getattr(aircraft, "xcg", None)
    return {
        "aircraft": str(aircraft.name),
        "xcg": None if xcg is None else float(xcg),
        "sample_dt_s": float(sample_dt_s),
        "control_mode": control_mode(aircraft),
        "control_units": [str(u) for u in aircraft.control_units],
        "expert": str(expert),
    }


def context_of(ckpt: PolicyCheckpoint) -> dict[str, Any]:
    """The checkpoint's recorded context; for one written before contexts, its aircraft."""
    ctx = dict(ckpt.context or {})
    ctx.setdefault("aircraft", ckpt.aircraft)
    return ctx


def context_differences(recorded: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """``key: recorded -> now`` for every key both name and that differs."""
    out = []
    for k in CONTEXT_KEYS:
        if k in recorded and k in now and recorded[k] != now[k]:
            a, b = recorded[k], now[k]
            if isinstance(a, float) and isinstance(b, float) and abs(a - b) <= 1e-12:
                continue
            out.append(f"{k}: {a!r} -> {b!r}")
    return out


def check_flight_context(
    ckpt: PolicyCheckpoint, now: dict[str, Any], *, allow_mismatch: bool = False
) -> list[str]:
    """The differences between ``ckpt``'s context and ``now`` (:func:`flight_context`);
    raises :class:`FlightContextError` naming them unless ``allow_mismatch``."""
    diff = context_differences(context_of(ckpt), now)
    if diff and not allow_mismatch:
        raise FlightContextError(
            "the policy was trained in another flight context ("
            + "; ".join(diff)
            + "); transfer it to this aircraft (`pilotclone transfer --policy CKPT --target "
            f"{now.get('aircraft')}`) or allow the mismatch explicitly"
        )
    return diff


__all__ = [
    "CONTEXT_KEYS",
    "FlightContextError",
    "check_flight_context",
    "context_differences",
    "context_of",
    "control_mode",
    "flight_context",
]
