"""``pilotclone run``: every stage from one validated TOML configuration (docs/pipeline.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pilotclone.cli.demos import RayAddress
from pilotclone.cli.errors import user_errors

if TYPE_CHECKING:
    from pilotclone.pipeline.stages import Stage


def _reporter(progress: Any, console: Any) -> Any:
    """A :class:`~pilotclone.pipeline.runner.Reporter` on a rich ``progress``: one bar per
    running stage (its name, the bar, done/total, elapsed, time left), a line per stage."""
    from pilotclone.pipeline.runner import Reporter

    class RichReporter(Reporter):
        def __init__(self) -> None:
            self.task: Any = None
            self.stage: Stage | None = None

        def stage_start(self, stage: Stage, index: int, n: int, why: str) -> None:
            self.stage = stage
            console.print(f"[bold]stage {index}/{n}: {stage.name}[/] ({stage.title}; {why})")
            self.task = progress.add_task(stage.name, total=None, what="")

        def update(self, completed: float, total: float | None = None, what: str = "") -> None:
            if self.task is not None:
                progress.update(self.task, completed=completed, total=total, what=what)

        def message(self, text: str) -> None:
            console.print(f"  {text}", highlight=False, markup=False, soft_wrap=True)

        def stage_end(self, stage: Stage, status: str, seconds: float) -> None:
            if self.task is not None:
                progress.remove_task(self.task)
                self.task = None
            if status == "done":
                console.print(f"  {stage.name}: done in {seconds:.0f} s")
            else:
                note = "up to date" if status == "skipped" else "nothing asked of it"
                console.print(f"stage {stage.name}: {status} ({note})")

    return RichReporter()


@user_errors()
def run(
    out: Annotated[Path, typer.Option(help="Run folder (e.g. runs/NAME).")],
    profile: Annotated[
        str,
        typer.Option(
            help="Built-in profile: quick (make run), thesis, ensemble, dart, limit-dart, "
            "robust or tcn."
        ),
    ] = "quick",
    config: Annotated[
        Path | None,
        typer.Option(help="TOML file read over the profile (docs/pipeline.md lists the keys)."),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="SECTION.KEY=VALUE over the profile and --config (repeatable), e.g. "
            "train.features=thesis18 or dagger.iterations=5.",
        ),
    ] = None,
    resume: Annotated[
        bool, typer.Option(help="Continue a stage an interrupted run left unfinished.")
    ] = False,
    until: Annotated[
        str | None, typer.Option(help="Stop after this stage (demos, train, ..., report).")
    ] = None,
    show_config: Annotated[
        bool, typer.Option(help="Print the resolved configuration as TOML and stop.")
    ] = False,
    executor: Annotated[
        str,
        typer.Option(
            help="Where independent loops (the ensemble's members) run: local (--workers "
            "processes, one loop each; 1: one after another here) or ray (a Ray cluster, one "
            "task per loop; docs/executors.md). Not part of the configuration."
        ),
    ] = "local",
    workers: Annotated[
        int, typer.Option(help="Local executor: loops run side by side (one per core).")
    ] = 1,
    ray_address: RayAddress = None,
) -> None:
    """Every stage, demonstrations to report, from one validated configuration; a stage whose
    outputs are up to date is skipped, one whose configuration or inputs changed is redone."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from pilotclone.pipeline import load_config, run_pipeline, to_toml
    from pilotclone.pipeline.runner import check_until
    from pilotclone.pipeline.stages import ExecutorSpec

    check_until(until)  # --show-config or not, an unknown stage is an error
    spec = ExecutorSpec(executor.strip().lower(), workers, ray_address)
    overrides = list(set_ or [])
    cfg = load_config(profile, config, overrides)  # nothing is written before this passes
    source = f"profile {profile}" + (f", --config {config}" if config else "")
    source += "".join(f", --set {o}" for o in overrides)
    if show_config:
        typer.echo(to_toml(cfg, source), nl=False)
        return
    console = Console()
    cols = [
        SpinnerColumn(),
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[what]}"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
    ]
    with Progress(*cols, console=console, transient=True) as bar:
        res = run_pipeline(
            cfg,
            out,
            resume=resume,
            until=until,
            reporter=_reporter(bar, console),
            source=source,
            executor=spec,
        )
    done = [s for s in res.stages if s.status == "done"]
    skipped = [s.name for s in res.stages if s.status == "skipped"]
    typer.echo(
        f"run folder {out}: {len(done)} stage(s) run"
        + (f", skipped (up to date): {', '.join(skipped)}" if skipped else "")
        + f"; configuration {out / 'config.toml'}"
    )
    if (out / "report.html").is_file() and (until is None or until == "report"):
        typer.echo(f"report: {out / 'report.html'}")
