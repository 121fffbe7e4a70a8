"""Demonstrations by a chosen expert: the model-based NDI expert (what
:func:`~pilotclone.data.demos.generate_demos` flies) or the sensor-based INDI expert
(:mod:`pilotclone.control.indi`), which needs no equations of motion.

Both fly the same guidance (:class:`~pilotclone.maneuvers.SplitS`, or a replayed profile)
through :class:`~pilotclone.sim.expert.ExpertPilot`, on the same sampling, and their runs are
judged and written alike (:func:`~pilotclone.data.demos.demo_table`,
:func:`~pilotclone.data.demos.write_demos`), through the one path
:func:`~pilotclone.data.demos.generate_demos` (worker processes and executors included). The
request's ``DemoSpec.expert`` names the expert, so the manifest and the data file's metadata
record who flew. The INDI expert's control-effectiveness table is identified on the aircraft,
or read from the cache (:func:`pilotclone.control.identify.load_or_identify`; docs/indi.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

from pilotclone.data.demos import DemoResult, DemoSpec, generate_demos
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.sim.rollout import SAMPLE_DT_S

if TYPE_CHECKING:
    from pilotclone.aircraft.base import Aircraft
    from pilotclone.control.identify import EffectivenessSchedule
    from pilotclone.sim.expert import RateController

#: The experts' rate controllers, by name: ``ndi`` (model-based, the default) and ``indi``.
EXPERTS: tuple[str, ...] = ("ndi", "indi")


class ExpertDemosError(PilotcloneError, ValueError):
    """An expert request that cannot be flown as asked."""


def check_expert(name: str) -> str:
    """The expert's canonical name, or an :class:`UnknownNameError` listing :data:`EXPERTS`."""
    key = str(name).strip().lower()
    if key not in EXPERTS:
        raise UnknownNameError("expert", name, EXPERTS)
    return key


def expert_controller(
    aircraft: Aircraft,
    expert: str = "ndi",
    *,
    sample_dt_s: float = SAMPLE_DT_S,
    schedule: EffectivenessSchedule | None = None,
    cache_dir: str | Path | None = None,
) -> RateController:
    """The rate controller of the expert ``expert`` for ``aircraft``, called every
    ``sample_dt_s``. For ``indi``, ``schedule`` is its effectiveness table (default: the
    aircraft's, from the cache or identified now, which resets the aircraft's batch)."""
    from pilotclone.control import NDIConfig, NDIRateController
    from pilotclone.control.identify import load_or_identify
    from pilotclone.control.indi import INDIConfig, INDIRateController

    rates = NDIConfig(command_period_s=sample_dt_s)
    if check_expert(expert) == "ndi":
        return NDIRateController(aircraft, rates)
    table = schedule if schedule is not None else load_or_identify(aircraft, cache_dir=cache_dir)
    return INDIRateController(aircraft, table, INDIConfig(rates=rates))


@dataclass(frozen=True)
class ExpertDemoSpec(DemoSpec):
    """A :class:`~pilotclone.data.demos.DemoSpec` whose expert defaults to ``indi`` (kept for
    callers written before ``DemoSpec`` had its ``expert`` field)."""

    expert: str = "indi"


def with_expert(spec: DemoSpec, expert: str) -> DemoSpec:
    """``spec`` (as a plain :class:`~pilotclone.data.demos.DemoSpec`) flown by ``expert``."""
    base = {f.name: getattr(spec, f.name) for f in fields(DemoSpec)}
    return DemoSpec(**{**base, "expert": check_expert(expert)})


def spec_expert(spec: DemoSpec) -> str:
    """Who flies ``spec`` (its ``expert`` field)."""
    return spec.expert


def generate_expert_demos(
    spec: DemoSpec,
    *,
    workers: int = 1,
    strict: bool = False,
    progress: Callable[[int, int], None] | None = None,
    cache_dir: str | Path | None = None,
) -> DemoResult:
    """Fly ``spec``'s expert over its points: :func:`~pilotclone.data.demos.generate_demos`,
    the one path for every expert (``workers`` processes; the INDI expert's table identified
    once, or read from the cache in ``cache_dir``). Points that cannot be trimmed are skipped
    (``strict``: a ``TrimError``), as there."""
    return generate_demos(
        spec, workers=workers, strict=strict, progress=progress, cache_dir=cache_dir
    )
