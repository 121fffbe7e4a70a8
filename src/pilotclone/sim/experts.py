"""The experts, by name: construction and naming of the pilot that demonstrates.

**An expert's name** is ``ndi`` (the model-based NDI rate controller,
:mod:`pilotclone.control.ndi`) or ``indi`` (the sensor-based INDI controller,
:mod:`pilotclone.control.indi`, which needs no equations of motion), optionally with the
load-factor limit of its envelope protection: ``ndi:max-g=8`` (:func:`parse_expert`). The
limit is the expert's, not the verdict's (the verdict allows 9 g): the default, 8.5 g
(:attr:`~pilotclone.control.ndi.NDIConfig.n_max_g`), leaves half a g between what the expert
holds in the pull-through and what fails the run. The canonical name (:func:`check_expert`)
drops a limit equal to the default, so ``ndi:max-g=8.5`` is ``ndi``; it is what the
manifests, the policies' flight contexts and the loop's labels record and compare, so a
policy trained on one expert's demonstrations is labelled by the same expert.

:func:`expert_controller` builds an expert's rate controller for an aircraft (the INDI
expert's control-effectiveness table is identified on the aircraft, or read from the cache:
:func:`pilotclone.control.identify.load_or_identify`; docs/indi.md) and
:func:`guided_expert` the expert flying the Split-S guidance.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.sim.rollout import SAMPLE_DT_S

if TYPE_CHECKING:
    from pilotclone.aircraft.base import Aircraft
    from pilotclone.control import NDIConfig
    from pilotclone.control.identify import EffectivenessSchedule
    from pilotclone.sim.expert import ExpertPilot, RateController


#: The experts' rate controllers, by name: ``ndi`` (model-based, the default) and ``indi``.
EXPERTS: tuple[str, ...] = ("ndi", "indi")


class ExpertError(PilotcloneError, ValueError):
    """An expert request that cannot be flown as asked."""


#: The range (g) an expert's load-factor limit may be set in: above 1 g (level flight) and
#: at most the Split-S verdict's 9 g (an expert allowed more fails its own runs).
EXPERT_MAX_G_RANGE: tuple[float, float] = (2.0, 9.0)

#: How an expert's name is written, for the error messages.
EXPERT_FORM = "NAME or NAME:max-g=G (NAME one of ndi, indi; G in g)"


@dataclass(frozen=True)
class ExpertSpec:
    """An expert: its rate controller (``kind``, one of :data:`EXPERTS`) and the load-factor
    limit of its envelope protection (``max_g``; None = the controller's default)."""

    kind: str
    max_g: float | None = None

    @property
    def name(self) -> str:
        """The canonical name (:func:`check_expert`)."""
        return self.kind if self.max_g is None else f"{self.kind}:max-g={self.max_g:g}"

    def rates_config(self, sample_dt_s: float = SAMPLE_DT_S) -> NDIConfig:
        """The NDI expert's configuration (the INDI expert's desired dynamics and
        protection) called every ``sample_dt_s``, with this expert's load-factor limit."""
        from pilotclone.control import NDIConfig

        if self.max_g is None:
            return NDIConfig(command_period_s=sample_dt_s)
        return NDIConfig(command_period_s=sample_dt_s, n_max_g=self.max_g)


def parse_expert(name: str) -> ExpertSpec:
    """The expert ``name`` names: ``ndi``, ``indi``, or either with ``:max-g=G`` (the
    load-factor limit of its envelope protection, in g, within :data:`EXPERT_MAX_G_RANGE`).
    An unknown controller is an :class:`UnknownNameError` listing :data:`EXPERTS`; a malformed
    option or a limit out of range an :class:`ExpertError` naming the accepted form."""
    from pilotclone.control import NDIConfig

    text = str(name).strip().lower()
    kind, _, opts = text.partition(":")
    if kind not in EXPERTS:
        raise UnknownNameError("expert", name, EXPERTS)
    if not opts:
        return ExpertSpec(kind)
    key, eq, value = opts.partition("=")
    if key.strip() != "max-g" or not eq:
        raise ExpertError(
            f"expert {name!r}: unknown option {opts!r}; an expert is written {EXPERT_FORM}"
        )
    try:
        g = float(value)
    except ValueError:
        raise ExpertError(f"expert {name!r}: max-g must be a number of g, got {value!r}") from None
    lo, hi = EXPERT_MAX_G_RANGE
    if not lo <= g <= hi:  # also refuses nan
        raise ExpertError(
            f"expert {name!r}: max-g {value.strip()} is outside {lo:g}..{hi:g} g (the "
            f"Split-S verdict allows {hi:g} g; the default is {NDIConfig.n_max_g:g})"
        )
    return ExpertSpec(kind, None if g == NDIConfig.n_max_g else g)


def check_expert(name: str) -> str:
    """The expert's canonical name (:func:`parse_expert`; a limit equal to the default is
    dropped), or the error that names what is wrong."""
    return parse_expert(name).name


def expert_kind(name: str) -> str:
    """The rate controller of the expert ``name``: ``ndi`` or ``indi``."""
    return parse_expert(name).kind


def expert_controller(
    aircraft: Aircraft,
    expert: str = "ndi",
    *,
    sample_dt_s: float = SAMPLE_DT_S,
    schedule: EffectivenessSchedule | None = None,
    cache_dir: str | Path | None = None,
) -> RateController:
    """The rate controller of the expert ``expert`` (a name :func:`parse_expert` reads) for
    ``aircraft``, called every ``sample_dt_s``. For ``indi``, ``schedule`` is its
    effectiveness table (default: the aircraft's, from the cache or identified now, which
    resets the aircraft's batch)."""
    from pilotclone.control import NDIRateController
    from pilotclone.control.identify import load_or_identify
    from pilotclone.control.indi import INDIConfig, INDIRateController

    who = parse_expert(expert)
    rates = who.rates_config(sample_dt_s)
    if who.kind == "ndi":
        return NDIRateController(aircraft, rates)
    table = schedule if schedule is not None else load_or_identify(aircraft, cache_dir=cache_dir)
    return INDIRateController(aircraft, table, INDIConfig(rates=rates))


def expert_label(expert: str) -> str:
    """How a report names the pilot that is the expert ``expert``: ``expert`` for the default
    NDI expert, else ``expert (INDI)``, ``expert (ndi:max-g=8)``."""
    who = check_expert(expert)
    if who == "ndi":
        return "expert"
    return f"expert ({who.upper() if who == 'indi' else who})"


def guided_expert(
    aircraft: Aircraft,
    expert: str = "ndi",
    *,
    sample_dt_s: float = SAMPLE_DT_S,
    schedule: EffectivenessSchedule | None = None,
    cache_dir: str | Path | None = None,
) -> ExpertPilot:
    """The guided expert ``expert`` flying the Split-S on ``aircraft``: its rate controller
    (:func:`expert_controller`, load-factor limit included) under the Split-S guidance. What
    ``fly``, the pilot server and the environments fly as "the expert"."""
    from pilotclone.maneuvers import SplitS
    from pilotclone.sim.expert import ExpertPilot

    ctl = expert_controller(
        aircraft, expert, sample_dt_s=sample_dt_s, schedule=schedule, cache_dir=cache_dir
    )
    return ExpertPilot(ctl, SplitS())
