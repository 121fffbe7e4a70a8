"""The command line's one error handler: a user error is one line on standard error and exit
code 2, never a traceback; a bug still shows its traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.cli.errors import user_errors
from pilotclone.errors import TrimError, UnknownNameError
from pilotclone.sim.grids import GridSpecError

runner = CliRunner()
GRIDS = "error: unknown grid 'big'; valid: thesis56, thesis147, heldout72, random:N[:SEED]\n"
AIRCRAFT = "error: unknown aircraft 'f99'; valid: f16, jsbsim:NAME[:stick|surface]\n"


def _one_line_error(r, expected: str) -> None:
    assert r.exit_code == 2, r.output
    assert r.output == expected  # the whole output: one line, no traceback
    assert isinstance(r.exception, SystemExit)


@pytest.mark.parametrize(
    "args",
    [
        ["demos", "--out", "{tmp}", "--grid", "big"],
        ["evaluate", "--grid", "big"],
        ["bench", "demos", "--grid", "big"],
    ],
)
def test_unknown_grid_is_one_line_with_the_valid_names(tmp_path: Path, args: list[str]) -> None:
    r = runner.invoke(app, [a.format(tmp=tmp_path) for a in args])
    _one_line_error(r, GRIDS)
    assert not (tmp_path / "demos").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["trim"],
        ["simulate", "--out", "{tmp}"],
        ["demos", "--out", "{tmp}", "--speeds", "700", "--altitudes", "15000"],
        ["evaluate", "--speeds", "700", "--altitudes", "15000"],
    ],
)
def test_unknown_aircraft_is_one_line_with_the_valid_names(tmp_path: Path, args: list[str]) -> None:
    r = runner.invoke(app, [a.format(tmp=tmp_path) for a in args] + ["--aircraft", "f99"])
    _one_line_error(r, AIRCRAFT)


def test_unknown_pilot(tmp_path: Path) -> None:
    r = runner.invoke(app, ["evaluate", "--pilot", "bob"])
    _one_line_error(r, "error: unknown pilot 'bob'; valid: expert, or --policy CKPT\n")


def test_an_output_folder_that_is_a_file_is_a_user_error(tmp_path: Path) -> None:
    # an OSError after the simulation (this printed a traceback before the handler wrapped
    # the whole command)
    f = tmp_path / "file"
    f.write_text("")
    r = runner.invoke(app, ["simulate", "--out", str(f), "--duration", "0.05"])
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1
    assert "Traceback" not in r.output and str(f) in r.output


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["demos", "--out", "{tmp}", "--speeds", "700"], "give both --speeds and --altitudes"),
        (["evaluate", "--altitudes", "1"], "give both --speeds and --altitudes"),
        (["demos", "--out", "{tmp}", "--speeds", "7x0", "--altitudes", "1"], "--speeds: expected"),
        (["simulate", "--out", "{tmp}", "--altitudes", "1:0:1"], "--altitudes: expected"),
        (["demos", "--out", "{tmp}", "--rates", "{tmp}/r.csv"], "use it with --mode replay"),
    ],
)
def test_option_value_errors_read_as_click_usage_errors(
    tmp_path: Path, args: list[str], msg: str
) -> None:
    (tmp_path / "r.csv").write_text("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n1,0,0,0\n")
    r = runner.invoke(app, [a.format(tmp=tmp_path) for a in args])
    assert r.exit_code == 2
    assert r.output.startswith(f"Usage: root {args[0]} [OPTIONS]")
    assert "Invalid value: " in r.output and msg in r.output
    assert "Traceback" not in r.output


def _toy(exc: BaseException) -> typer.Typer:
    toy = typer.Typer()

    @toy.command()
    @user_errors()
    def go(n: int = 1) -> None:
        """Raise ``exc``."""
        raise exc

    @toy.command()
    def other() -> None:
        """Raise ``exc`` inside the context manager form."""
        typer.echo("before")
        with user_errors():
            raise exc

    return toy


@pytest.mark.parametrize(
    "exc",
    [
        UnknownNameError("surface", "flap", ["elevator", "aileron"]),
        TrimError("cannot trim at 2000 ft/s"),
        ValueError("window must be positive"),
        FileNotFoundError(2, "No such file or directory", "x.csv"),
    ],
)
def test_user_errors_as_decorator_and_context_manager(exc: BaseException) -> None:
    for cmd, prefix in (("go", ""), ("other", "before\n")):
        r = runner.invoke(_toy(exc), [cmd])
        assert r.exit_code == 2
        assert r.output == f"{prefix}error: {exc}\n"


def test_a_bug_is_not_a_user_error() -> None:
    r = runner.invoke(_toy(RuntimeError("a bug")), ["go"])
    assert r.exit_code == 1 and isinstance(r.exception, RuntimeError)
    r = runner.invoke(_toy(KeyError("a bug")), ["go"])  # a plain KeyError, not an unknown name
    assert isinstance(r.exception, KeyError)


def test_grid_spec_error_reads_as_a_bad_option_value() -> None:
    r = runner.invoke(_toy(GridSpecError("give both")), ["go"])
    assert r.exit_code == 2 and "Invalid value: give both" in r.output


def test_the_decorator_keeps_the_signature() -> None:
    # Typer reads options from the signature; --n must still be an option of int type
    r = runner.invoke(_toy(ValueError("x")), ["go", "--n", "nope"])
    assert r.exit_code == 2 and "Invalid value for '--n'" in r.output


def _commands(t: typer.Typer, path: str = ""):
    for c in t.registered_commands:
        yield f"{path}{c.name or c.callback.__name__}", c.callback
    for g in t.registered_groups:
        yield from _commands(g.typer_instance, f"{path}{g.name} ")


def test_every_command_uses_the_handler() -> None:
    cmds = dict(_commands(app))
    assert set(cmds) >= {
        "trim",
        "simulate",
        "demos",
        "plot demos",
        "train",
        "evaluate",
        "convert-checkpoint",
        "bench sim",
        "bench demos",
        "bench policy",
    }
    for name, callback in cmds.items():
        # user_errors() used as a decorator wraps the command (functools.wraps)
        assert hasattr(callback, "__wrapped__"), f"{name} is not wrapped by user_errors()"


def test_unknown_network_and_a_window_budget_of_zero(small_demos: Path, tmp_path: Path) -> None:
    r = runner.invoke(
        app, ["train", "--data", str(small_demos), "--out", str(tmp_path / "t"), "--network", "gru"]
    )
    _one_line_error(r, "error: PolicyConfig.network: unknown network 'gru'; valid: lstm-ae, tcn\n")
    assert not (tmp_path / "t").exists()
    for bad in ("0", "-3"):
        r = runner.invoke(
            app,
            ["dagger", "--policy", str(tmp_path / "p"), "--demos", str(small_demos), "--out",
             str(tmp_path / "d"), "--limit", "26", "--window-budget", bad],
        )  # fmt: skip
        _one_line_error(
            r,
            "error: window_budget must be an integer >= 1 (windows per retraining epoch), or "
            f"unset for every window, got {bad}\n",
        )
        assert not (tmp_path / "d").exists()


def test_a_window_longer_than_the_runs_is_refused_before_writing(
    small_demos: Path, tmp_path: Path
) -> None:
    """``train --window 100000`` died after 42 s on a 72 GB allocation, leaving config.json."""
    r = runner.invoke(
        app,
        ["train", "--data", str(small_demos), "--out", str(tmp_path / "t"), "--window", "100000"],
    )
    _one_line_error(
        r, "error: window 100000 samples is longer than the runs (705 samples); valid: 1..705\n"
    )
    assert not (tmp_path / "t").exists()


def test_show_config_checks_until_too(tmp_path: Path) -> None:
    """``run --until training --show-config`` exited 0 while ``--until training`` is refused."""
    r = runner.invoke(
        app, ["run", "--out", str(tmp_path / "r"), "--until", "training", "--show-config"]
    )
    assert r.exit_code == 2
    assert r.output.startswith("error: --until 'training': unknown stage; valid: demos, train")
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("policy", [False, True])
def test_evaluate_refuses_a_save_path_it_cannot_write_before_flying(
    tmp_path: Path, policy: bool
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    extra = ["--policy", str(tmp_path / "no-such.pt")] if policy else []
    for save, message in (
        (blocker, f"--save {blocker}: exists and is not a folder; give a folder to write into"),
        (blocker / "sub", f"--save {blocker / 'sub'}: {blocker} is a file, not a folder"),
    ):
        args = ["evaluate", "--speeds", "700", "--altitudes", "15000", "--save", str(save)]
        r = runner.invoke(app, args + extra)
        # refused before the policy is read or a point is flown
        _one_line_error(r, f"error: {message}\n")
    assert blocker.read_text() == "not a folder"
