"""``pilotclone demos`` and ``pilotclone plot demos``: the expert's demonstration dataset."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import (
    Aircraft,
    Altitudes,
    ExpertMode,
    Grid,
    Maneuver,
    OutDemos,
    Rates,
    Speeds,
    Workers,
    Xcg,
)

if TYPE_CHECKING:
    from pilotclone.data.demos import DemoResult, DemoSpec
    from pilotclone.executors import Executor

#: ``--expert``: the expert's rate controller (pilotclone.sim.experts.EXPERTS)
Expert = Annotated[
    str,
    typer.Option(
        help="The expert's rate controller: ndi (inverts the model's equations) or indi "
        "(measured accelerations and an identified control effectiveness; docs/indi.md); "
        "NAME:max-g=G sets the load-factor limit of its envelope protection (default 8.5 g)."
    ),
]
#: ``--executor`` and ``--ray-address`` (pilotclone.executors; docs/executors.md)
ExecutorName = Annotated[
    str,
    typer.Option(
        "--executor",
        help="Where the chunks of trim points run: local (this machine, --workers processes) "
        "or ray (a Ray cluster, --workers chunks, default its CPUs; docs/executors.md).",
    ),
]
RayAddress = Annotated[
    str | None,
    typer.Option(
        help="Ray cluster with --executor ray: ray://HOST:10001 or auto (default: "
        "RAY_ADDRESS, else a local Ray started for the command)."
    ),
]


def open_executor(name: str, workers: int, ray_address: str | None) -> Executor:
    """The executor the options ask for (:func:`pilotclone.executors.get_executor`)."""
    from pilotclone.executors import get_executor

    return get_executor(name, workers=workers, address=ray_address)


def fly_with_progress(
    spec: DemoSpec,
    *,
    workers: int = 1,
    strict: bool = False,
    quiet: bool = False,
    executor: Executor | None = None,
) -> DemoResult:
    """:func:`~pilotclone.data.demos.generate_demos` (the expert ``spec`` names) with a
    progress bar on the terminal (none with ``quiet``)."""
    from rich.progress import Progress

    from pilotclone.data.demos import generate_demos
    from pilotclone.sim.experts import ExpertError, expert_kind

    if executor is not None and executor.name != "local" and expert_kind(spec.expert) != "ndi":
        raise ExpertError(
            f"the {spec.expert.upper()} expert flies its demonstrations in one process "
            f"(one batch); drop --executor {executor.name}"
        )
    with Progress(disable=quiet, transient=True) as bar:
        task = bar.add_task(
            f"{spec.maneuver} ({spec.mode}) from {len(spec.speeds_fps)} trim points", total=None
        )

        def tick(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        if executor is not None and expert_kind(spec.expert) == "ndi":
            return generate_demos(spec, strict=strict, progress=tick, executor=executor)
        return generate_demos(spec, workers=workers, strict=strict, progress=tick)


@user_errors()
def demos(
    out: OutDemos,
    aircraft: Aircraft = "f16",
    maneuver: Maneuver = "split-s",
    mode: ExpertMode = "guided",
    rates: Rates = None,
    grid: Grid = None,
    speeds: Speeds = None,
    altitudes: Altitudes = None,
    xcg: Xcg = 0.35,
    workers: Workers = 1,
    strict: Annotated[bool, typer.Option(help="Fail on a point that cannot be trimmed.")] = False,
    expert: Expert = "ndi",
    force: Annotated[
        bool,
        typer.Option(help="Replace demonstrations of another request already in OUT."),
    ] = False,
    executor: ExecutorName = "local",
    ray_address: RayAddress = None,
) -> None:
    """Fly the expert from every trim point of a grid and write the demonstration dataset."""
    from pilotclone.data.demos import check_demos_folder, with_expert, write_demos
    from pilotclone.evaluate.runs import expert_demo_spec
    from pilotclone.sim.grids import resolve_points

    points = resolve_points(grid, speeds, altitudes)
    spec = expert_demo_spec(
        points, aircraft=aircraft, xcg=xcg, maneuver=maneuver, mode=mode, rates=rates
    )
    spec = with_expert(spec, expert)
    check_demos_folder(out, spec, force=force)  # before flying: another run's folder is refused
    with open_executor(executor, workers, ray_address) as ex:
        res = fly_with_progress(spec, workers=workers, strict=strict, executor=ex)
    for sk in res.skipped:
        typer.echo(f"skipped: {sk['error']}", err=True)
    data, manifest = write_demos(res, out, refuse_other=not force)
    failed = [(r["speed_fps"], r["altitude_ft"], r["failed"]) for r in res.runs if not r["success"]]
    typer.echo(
        f"{res.n_runs} runs x {res.spec.n_samples} samples = {res.table.num_rows} rows -> {data}"
    )
    ok = res.n_runs - len(failed)
    typer.echo(f"expert succeeded in {ok}/{res.n_runs} runs")
    if failed:
        typer.echo(f"failed runs (kept, flagged success=false): {failed}")
    typer.echo(f"manifest: {manifest}")


@user_errors()
def plot_demos(
    run_dir: Annotated[Path, typer.Argument(help="Run folder written by `pilotclone demos`.")],
) -> None:
    """Dataset figures (thesis Figs. 3.2-3.4 and 3-D trajectories) into RUN_DIR/figures/."""
    from pilotclone.data.demos import load_manifest
    from pilotclone.evaluate.plots import plot_demos as draw

    load_manifest(run_dir)
    for p in draw(run_dir / "demos" / "demos.parquet", run_dir / "figures"):
        typer.echo(str(p))
