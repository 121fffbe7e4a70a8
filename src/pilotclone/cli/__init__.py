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
from collections.abc import Sequence

import typer

from pilotclone.cli import bench, checkpoint, dagger, demos, evaluate, export, sim, train
from pilotclone.cli import fly as fly_cli
from pilotclone.cli import interop as interop_cli
from pilotclone.cli import report as report_cli
from pilotclone.cli import run as run_cli
from pilotclone.cli import serve as serve_cli
from pilotclone.cli import transfer as transfer_cli
from pilotclone.cli.errors import USER_ERROR_EXIT_CODE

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


def run_command(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default: the process's arguments); its exit code.

    Every user error is one line on standard error, ``error: ...``, and exit code 2: those a
    command reports (:mod:`pilotclone.cli.errors`) and those of the command line itself (an
    unknown command or option, a value of the wrong type, a missing option), which Click
    would print as a framed usage block. No arguments print the help (exit code 2).
    """
    # typer carries its own copy of Click; its usage errors are these
    from typer._click import exceptions as click

    try:
        code = app(args=argv, prog_name="pilotclone", standalone_mode=False)
    except click.NoArgsIsHelpError as e:
        typer.echo(e.format_message())
        return USER_ERROR_EXIT_CODE
    except click.UsageError as e:
        where = e.ctx.command_path if e.ctx is not None else "pilotclone"
        msg = " ".join(e.format_message().split())
        typer.echo(f"error: {where}: {msg} (see {where} --help)", err=True)
        return USER_ERROR_EXIT_CODE
    except click.ClickException as e:
        typer.echo(f"error: {' '.join(e.format_message().split())}", err=True)
        return e.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 1
    return code if isinstance(code, int) else 0


def main() -> None:  # pragma: no cover
    """Console-script entry point."""
    sys.exit(run_command())


__all__ = ["app", "main", "run_command"]
