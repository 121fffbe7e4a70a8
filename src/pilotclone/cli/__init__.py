"""The ``pilotclone`` command line (thin: parses options, calls the library, prints results).

One module per command group — :mod:`~pilotclone.cli.sim` (``trim``, ``simulate``),
:mod:`~pilotclone.cli.demos` (``demos``, ``plot demos``), :mod:`~pilotclone.cli.train`,
:mod:`~pilotclone.cli.evaluate` (``evaluate``, ``sensitivity``),
:mod:`~pilotclone.cli.dagger` (``critical-error``, ``dagger``),
:mod:`~pilotclone.cli.bench` (``bench sim|demos|policy``),
:mod:`~pilotclone.cli.checkpoint` (``convert-checkpoint``, ``ensemble``), :mod:`~pilotclone.cli.fly`
(``fly``), :mod:`~pilotclone.cli.interop` (``export-acmi``), :mod:`~pilotclone.cli.report`
(``report``) — with the option types they share
in :mod:`~pilotclone.cli.options` and the one error handler in :mod:`~pilotclone.cli.errors`.
This module builds :data:`app` and registers every command; heavy libraries (torch,
matplotlib) are imported only by the command that needs them.
"""

from __future__ import annotations

import sys

import typer

from pilotclone.cli import bench, checkpoint, dagger, demos, evaluate, export, sim, train
from pilotclone.cli import fly as fly_cli
from pilotclone.cli import interop as interop_cli
from pilotclone.cli import report as report_cli
from pilotclone.cli import run as run_cli
from pilotclone.cli import serve as serve_cli
from pilotclone.cli import transfer as transfer_cli

app = typer.Typer(
    help="pilotclone: learn an expert pilot from demonstrations and fly it in closed loop.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
bench_app = typer.Typer(
    help="Benchmarks (speed figures with ratios to peers).", no_args_is_help=True
)
app.add_typer(bench_app, name="bench")
plot_app = typer.Typer(help="Figures from files a command wrote.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")

app.command()(sim.trim)
app.command()(sim.simulate)
app.command()(demos.demos)
plot_app.command("demos")(demos.plot_demos)
app.command()(train.train)
app.command()(evaluate.evaluate)
app.command()(evaluate.sensitivity)
app.command("critical-error")(dagger.critical_error)
app.command()(dagger.dagger)
app.command("convert-checkpoint")(checkpoint.convert_checkpoint)
app.command()(checkpoint.ensemble)
app.command()(serve_cli.serve)
app.command()(fly_cli.fly)
app.command("export-acmi")(interop_cli.export_acmi)
app.command()(export.export)
app.command()(report_cli.report)
app.command()(run_cli.run)
bench_app.command("sim")(bench.bench_sim)
bench_app.command("demos")(bench.bench_demos)
bench_app.command("executors")(bench.bench_executors)
bench_app.command("policy")(bench.bench_policy)
bench_app.command("train")(bench.bench_train)
bench_app.command("dagger")(bench.bench_dagger)
bench_app.command("server")(bench.bench_server)
bench_app.command("envs")(bench.bench_envs)
bench_app.command("realtime")(bench.bench_realtime)
bench_app.command("jsbsim")(bench.bench_jsbsim)
bench_app.command("transfer")(bench.bench_transfer)
app.command()(transfer_cli.transfer)
app.command("compare-models")(transfer_cli.compare_models)


def main() -> None:  # pragma: no cover
    """Console-script entry point."""
    sys.exit(app())


__all__ = ["app", "main"]
