"""Exceptions shared by every layer.

Each error subclasses :class:`PilotcloneError` and the builtin that fits, so callers can catch
either. Messages say what was wrong and what would have been valid.
"""

from __future__ import annotations


class PilotcloneError(Exception):
    """Base class of every error raised by pilotclone."""


class UnknownNameError(PilotcloneError, KeyError):
    """A name (aircraft, maneuver, mode, surface, grid...) that is not registered."""

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.valid = tuple(valid)
        super().__init__(f"unknown {kind} {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message otherwise
        return str(self.args[0])


class TrimError(PilotcloneError, ValueError):
    """A trim request outside the model's data range, or a trim that did not converge."""


class SimulationDivergedError(PilotcloneError, FloatingPointError):
    """A simulation produced non-finite states; ``rows`` are the batch rows concerned."""

    def __init__(self, message: str, rows: list[int] | None = None) -> None:
        super().__init__(message)
        self.rows = list(rows or [])


def differing_keys(old: dict, new: dict, limit: int = 4) -> str:
    """The keys on which two flat dicts differ, as ``key: old -> new`` (at most ``limit``,
    then how many more): what a refused ``--resume`` names instead of both dicts."""
    keys = sorted(set(old) | set(new), key=str)
    diff = [
        f"{k}: {old.get(k, '(unset)')!r} -> {new.get(k, '(unset)')!r}"
        for k in keys
        if old.get(k, "(unset)") != new.get(k, "(unset)")
    ]
    more = f" and {len(diff) - limit} more" if len(diff) > limit else ""
    return "; ".join(diff[:limit]) + more
