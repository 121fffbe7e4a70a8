"""Flying pilots over trim points, as the commands do it: the expert (its demonstrations and
its verdicts) and a learned policy against the expert on one or more grids.

Everything a request can get wrong (an unknown aircraft, maneuver or mode, a malformed rate
profile) is checked before anything is flown.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pilotclone import strictjson
from pilotclone.aircraft import get_aircraft
from pilotclone.atomic import write_text_atomic
from pilotclone.data.demos import DemoResult, DemoSpec, generate_demos
from pilotclone.errors import PilotcloneError
from pilotclone.maneuvers.replay import RateProfile
from pilotclone.sim.grids import TrimPoints, resolve_points

if TYPE_CHECKING:
    from pilotclone.policy.checkpoint import PolicyCheckpoint

#: Grids a policy is evaluated on when none is asked for: the thesis' training grid and
#: points it never saw.
DEFAULT_POLICY_GRIDS: tuple[str, ...] = ("thesis56", "heldout72")


class ExpertRequestError(PilotcloneError, ValueError):
    """Options of an expert flight that do not go together: a rate profile (``--rates``)
    with a mode other than ``replay``."""


def expert_demo_spec(
    points: TrimPoints,
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
    maneuver: str = "split-s",
    mode: str = "guided",
    rates: str | Path | None = None,
) -> DemoSpec:
    """What :func:`fly_expert` flies, checked: an unknown aircraft, maneuver or mode raises
    :class:`~pilotclone.errors.UnknownNameError`; a malformed ``rates`` profile (CSV
    ``time_s,p_dps,q_dps,r_dps``) its :class:`~pilotclone.maneuvers.replay.RateProfileError`;
    a profile with a mode other than ``replay`` an :class:`ExpertRequestError`. In that order,
    and before anything is flown."""
    get_aircraft(aircraft)  # unknown names fail here, before any work
    if rates is not None:
        RateProfile.from_csv(rates)  # a malformed profile fails before any work
        if mode != "replay":
            raise ExpertRequestError("--rates FILE is a replay profile: use it with --mode replay")
    return DemoSpec(
        tuple(points.speeds_fps),
        tuple(points.altitudes_ft),
        aircraft=aircraft,
        xcg=xcg,
        maneuver=maneuver,
        mode=mode,
        rates_csv=str(rates) if rates else None,
        grid=points.name,
    )


def fly_expert(
    points: TrimPoints,
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
    maneuver: str = "split-s",
    mode: str = "guided",
    rates: str | Path | None = None,
    workers: int = 1,
    strict: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> DemoResult:
    """Fly the expert from every trim point of ``points`` (see
    :func:`~pilotclone.sim.grids.resolve_points`): the demonstrations and each run's verdict.

    The request is checked first (:func:`expert_demo_spec`); then
    :func:`~pilotclone.data.demos.generate_demos` flies it on ``workers`` processes, skipping
    points that cannot be trimmed (or, with ``strict``, raising ``TrimError``), and calls
    ``progress(done, total)`` as batches finish.
    """
    spec = expert_demo_spec(
        points, aircraft=aircraft, xcg=xcg, maneuver=maneuver, mode=mode, rates=rates
    )
    return generate_demos(spec, workers=workers, strict=strict, progress=progress)


def policy_point_sets(
    grid: str | None = None, speeds: str | None = None, altitudes: str | None = None
) -> list[TrimPoints]:
    """The trim points a policy is evaluated on: those asked for (as
    :func:`~pilotclone.sim.grids.resolve_points` reads them), or, when nothing is asked for,
    every grid of :data:`DEFAULT_POLICY_GRIDS`."""
    if grid is None and speeds is None and altitudes is None:
        return [resolve_points(name) for name in DEFAULT_POLICY_GRIDS]
    return [resolve_points(grid, speeds, altitudes)]


def evaluate_policy_grids(
    ckpt: PolicyCheckpoint,
    point_sets: Iterable[TrimPoints],
    *,
    policy_path: str | Path,
    aircraft: str = "f16",
    xcg: float = 0.35,
    save: str | Path | None = None,
    executor: Any = None,
    disturbance: Any = None,
    allow_context_mismatch: bool = False,
) -> dict[str, Any]:
    """Fly the policy ``ckpt`` and the expert from every set of trim points
    (:func:`~pilotclone.evaluate.closed_loop.evaluate_policy`); the report as a JSON-ready
    dictionary.

    The report names the policy (``policy_path``, the checkpoint file or its training run
    folder) and the aircraft, holds the open-loop test-split MSE the training run recorded
    (``None`` if none) and, under ``grids``, each point set's report by its name. With
    ``save``, each grid's flown runs go to ``SAVE/<grid>_policy.parquet`` and
    ``SAVE/<grid>_expert.parquet``, its figures to ``SAVE/figures/`` and the report to
    ``SAVE/evaluation.json``.

    ``executor`` (:mod:`pilotclone.executors`) flies each grid's points in chunks on it
    (:func:`~pilotclone.evaluate.parallel.evaluate_policy_on`); ``disturbance``
    (:class:`~pilotclone.sim.disturbances.Disturbances`) flies policy and expert in it (one
    batch per grid: its draws are made per batch, so not with an executor) and the report
    says which.

    Before anything is flown the policy's flight context is checked on the nominal aircraft
    (:func:`~pilotclone.policy.context.check_policy_context`): a mismatch raises
    :class:`~pilotclone.policy.context.FlightContextError` unless
    ``allow_context_mismatch`` (the report then lists ``context_differences``). A disturbance
    is not a context change: it perturbs the plant of the aircraft asked for, on purpose.
    """
    # torch and matplotlib only when a policy is flown
    from pilotclone.data.files import write_trajectory
    from pilotclone.evaluate.closed_loop import evaluate_policy, open_loop_test_mse
    from pilotclone.evaluate.plots import plot_policy_vs_expert
    from pilotclone.policy.context import check_policy_context

    if executor is not None and disturbance is not None:
        raise ValueError("a disturbed evaluation flies each grid in one batch, not on an executor")
    diff = check_policy_context(
        ckpt,
        get_aircraft(aircraft, xcg=xcg),
        allow_mismatch=allow_context_mismatch,
        where=policy_path,
    )
    if executor is not None:
        from pilotclone.evaluate.parallel import evaluate_policy_on

        def fly(s, a):
            return evaluate_policy_on(executor, ckpt, s, a, aircraft=aircraft, xcg=xcg)
    else:

        def fly(s, a):
            return evaluate_policy(ckpt, s, a, aircraft=aircraft, xcg=xcg, disturbance=disturbance)

    policy = Path(policy_path)
    run_dir = policy if policy.is_dir() else policy.parent.parent
    report: dict[str, Any] = {
        "policy": str(policy),
        "aircraft": aircraft,
        "open_loop_test_mse": open_loop_test_mse(run_dir),
        "grids": {},
    }
    if diff:
        report["context_differences"] = diff
    if disturbance is not None:
        report["disturbance"] = disturbance.describe()
    out = None if save is None else Path(save)
    for s, a, name in point_sets:
        rep, flown, expert = fly(s, a)
        report["grids"][name] = rep
        if out is not None:
            write_trajectory(flown, out / f"{name}_policy.parquet")
            write_trajectory(expert, out / f"{name}_expert.parquet")
            plot_policy_vs_expert(flown, expert, out / "figures", prefix=name)
    if out is not None:  # written last and atomically: the report names complete files
        write_text_atomic(out / "evaluation.json", strictjson.dumps(report, indent=1))
    return report
