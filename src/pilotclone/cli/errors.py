"""The command line's one error handler: a user error is one line and exit code 2, never a
traceback.

Every command is decorated with :func:`user_errors` (it is a context manager too). Inside it:

* a :class:`~pilotclone.errors.PilotcloneError`, ``ValueError`` or ``OSError`` (an unknown
  name, a point that cannot be trimmed, a malformed or missing file...) is printed to
  standard error as ``error: <message>`` — the message names what was wrong and what would
  have been valid — and the command exits with code 2;
* a :class:`~pilotclone.sim.grids.GridSpecError` (a ``--speeds``/``--altitudes`` value that
  cannot be read, or one without the other) or an
  :class:`~pilotclone.evaluate.runs.ExpertRequestError` (``--rates`` without ``--mode
  replay``) is an error in how options were spelt: it is raised as Click's bad option value
  (``Invalid value: <message>``), also with exit code 2, which the console script
  (:func:`pilotclone.cli.run_command`) prints as one ``error:`` line like every usage error;
* anything else (a bug) propagates with its traceback.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import NoReturn

import typer

from pilotclone.errors import PilotcloneError

#: Exit code of a command stopped by a user error (Click's code for usage errors).
USER_ERROR_EXIT_CODE = 2
#: What counts as a user error rather than a bug.
USER_ERRORS: tuple[type[BaseException], ...] = (PilotcloneError, ValueError, OSError)


def fail(err: BaseException | str) -> NoReturn:
    """Print ``error: <err>`` to standard error and exit with code 2."""
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(code=USER_ERROR_EXIT_CODE)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn user errors raised inside into a one-line message and exit code 2.

    Use as a decorator under ``@app.command()`` (``@user_errors()``), or as ``with
    user_errors():`` around part of a command.
    """
    try:
        yield
    except USER_ERRORS as e:
        if _is_option_error(e):
            raise typer.BadParameter(str(e)) from None
        fail(e)


def _is_option_error(err: BaseException) -> bool:
    """An error in how options were spelt (reported as Click reports a bad option value)."""
    from pilotclone.evaluate.runs import ExpertRequestError
    from pilotclone.sim.grids import GridSpecError

    return isinstance(err, GridSpecError | ExpertRequestError)
