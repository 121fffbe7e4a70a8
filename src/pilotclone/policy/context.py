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
(``PolicyCheckpoint.aircraft``) is then all that is known, and only that is compared by
:func:`check_flight_context` (:func:`check_policy_context`, which the commands call, compares
nothing then and warns: behaviour cloning wrote no context and left that field at its
default, ``f16``, whatever it was trained on).

**Where contexts are written and checked.** Behaviour cloning (:func:`pilotclone.learn.bc.train`,
hence every retraining of the DAgger loop) records the demonstrations' context
(:func:`demos_context`: the manifest's aircraft, xcg, sample period and expert) in every
checkpoint it saves; transfer records its target's. Everything that flies a policy on an
aircraft calls :func:`check_policy_context` first (``evaluate``, ``fly``, ``serve``,
``dagger``): a mismatch raises :class:`FlightContextError` naming each differing field, trained
-> asked, unless the command is given ``--allow-context-mismatch`` (then it flies, with a
:class:`FlightContextWarning` naming them); a checkpoint without a context (an older file) is
flown with a :class:`FlightContextWarning`, not refused. The context asked is the *nominal*
aircraft's: a robustness disturbance (``cg-aft``, ...) changes the plant the policy flies, on
purpose, not the aircraft it is asked to fly, and is not a context change. The expert is
compared only where labels are made (``dagger``): evaluating or flying a policy uses no
expert's labels.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pilotclone.errors import PilotcloneError
from pilotclone.sim.rollout import SAMPLE_DT_S

if TYPE_CHECKING:
    from pilotclone.aircraft.base import Aircraft
    from pilotclone.policy.checkpoint import PolicyCheckpoint
    from pilotclone.policy.onnx import OnnxPolicy

#: the keys :func:`flight_context` writes and :func:`check_flight_context` compares
CONTEXT_KEYS: tuple[str, ...] = (
    "aircraft",
    "xcg",
    "sample_dt_s",
    "control_mode",
    "control_units",
    "expert",
)


#: The command-line option that lets a policy fly off its recorded context.
ALLOW_OPTION = "--allow-context-mismatch"


class FlightContextError(PilotcloneError, ValueError):
    """A policy asked to fly in another flight context than it was trained in."""


class FlightContextWarning(UserWarning):
    """A policy flown without its context checked: its file records none (written before
    pilotclone recorded one), or the mismatch was allowed."""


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


def context_of(ckpt: PolicyCheckpoint | OnnxPolicy) -> dict[str, Any]:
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
    ckpt: PolicyCheckpoint | OnnxPolicy,
    now: dict[str, Any],
    *,
    allow_mismatch: bool = False,
    override: str = ALLOW_OPTION,
    where: str | Path | None = None,
) -> list[str]:
    """The differences between ``ckpt``'s context and ``now`` (:func:`flight_context`);
    raises :class:`FlightContextError` naming them (trained -> asked) and ``override``, the
    option that allows the mismatch, unless ``allow_mismatch``. ``where``: the policy file,
    named first in the message."""
    diff = context_differences(context_of(ckpt), now)
    if diff and not allow_mismatch:
        raise FlightContextError(
            (f"{where}: " if where is not None else "")
            + "the policy was trained in another flight context (trained -> asked: "
            + "; ".join(diff)
            + "); transfer it to this aircraft (`pilotclone transfer --policy CKPT --target "
            f"{now.get('aircraft')}`) or pass {override} to fly it anyway"
        )
    return diff


def asked_context(
    aircraft: Aircraft, *, expert: str | None = None, sample_dt_s: float = SAMPLE_DT_S
) -> dict[str, Any]:
    """The context a policy is asked to fly in: :func:`flight_context` of ``aircraft`` (the
    nominal one, before any disturbance), without ``expert`` when ``expert`` is None (then
    the expert is not compared: only flying, no expert's labels)."""
    ctx = flight_context(aircraft, expert=expert or "", sample_dt_s=sample_dt_s)
    if expert is None:
        del ctx["expert"]
    return ctx


def check_policy_context(
    policy: PolicyCheckpoint | OnnxPolicy,
    aircraft: Aircraft,
    *,
    allow_mismatch: bool = False,
    expert: str | None = None,
    sample_dt_s: float = SAMPLE_DT_S,
    where: str | Path | None = None,
    override: str = ALLOW_OPTION,
) -> list[str]:
    """Check, before flying ``policy`` on ``aircraft``, that it was trained there
    (:func:`asked_context`); the differences (``key: trained -> asked``).

    A mismatch raises :class:`FlightContextError` (:func:`check_flight_context`) unless
    ``allow_mismatch``, which flies it with a :class:`FlightContextWarning` naming the
    differences. A policy that records no context (a file written before pilotclone recorded
    one) is not refused: a :class:`FlightContextWarning` says it flies unchecked, and ``[]``
    is returned."""
    name = f"{where}: " if where is not None else ""
    if not policy.context:
        warnings.warn(
            f"{name}the policy records no flight context (written before pilotclone recorded "
            f"one): flown on {aircraft.name} unchecked; train or transfer it again to record "
            "it",
            FlightContextWarning,
            stacklevel=2,
        )
        return []
    now = asked_context(aircraft, expert=expert, sample_dt_s=sample_dt_s)
    diff = check_flight_context(
        policy, now, allow_mismatch=allow_mismatch, override=override, where=where
    )
    if diff:
        warnings.warn(
            f"{name}flying the policy off its flight context, as {override} allows (trained "
            "-> asked: " + "; ".join(diff) + ")",
            FlightContextWarning,
            stacklevel=2,
        )
    return diff


def demos_context(spec: dict[str, Any]) -> dict[str, Any]:
    """The context of a policy trained on demonstrations of ``spec`` (a manifest's
    ``"spec"``: aircraft, xcg, sample period, expert; a manifest written before the expert
    or the sample period were recorded has the defaults, NDI and :data:`SAMPLE_DT_S`)."""
    from pilotclone.aircraft import get_aircraft

    ac = get_aircraft(str(spec.get("aircraft", "f16")), xcg=float(spec.get("xcg", 0.35)))
    return flight_context(
        ac,
        expert=str(spec.get("expert") or "ndi"),
        sample_dt_s=float(spec.get("sample_dt_s", SAMPLE_DT_S)),
    )


def same_aircraft(a: str, b: str) -> bool:
    """Whether two aircraft names name the same aircraft (case aside; a JSBSim aircraft's
    default ``:stick`` mode spelt out or not)."""

    def key(name: str) -> str:
        k = name.strip().lower()
        return k[: -len(":stick")] if k.startswith("jsbsim:") and k.endswith(":stick") else k

    return key(a) == key(b)


__all__ = [
    "ALLOW_OPTION",
    "CONTEXT_KEYS",
    "FlightContextError",
    "FlightContextWarning",
    "asked_context",
    "check_flight_context",
    "check_policy_context",
    "context_differences",
    "context_of",
    "control_mode",
    "demos_context",
    "flight_context",
    "same_aircraft",
]
