"""Run ``pilotclone`` in this process and SIGKILL it at a rename counted from a marker: the
reliability suite's failure injection (``tests/reliability/crashrun.py``), with the count
started where a pipeline stage starts, so that a resumed run is killed at the same point of
its next stage as a fresh one would be.

Usage (the suite starts it as a subprocess)::

    python killrun.py run --out ... [--resume]        # any pilotclone command line

Environment:

* ``PIPELINE_KILL_AT=MARKER|WHEN:NAME:K`` — SIGKILL this process just ``before`` or
  ``after`` the K-th rename (1-based) whose target's file name is ``NAME``, counting only
  renames after the first one whose target is named ``MARKER`` (e.g. ``train.started.json``);
* ``PILOTCLONE_RENAMES=FILE`` — append the target of every rename to ``FILE``, one a line.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path


def _arm() -> None:
    raw = os.environ.get("PIPELINE_KILL_AT")
    log = os.environ.get("PILOTCLONE_RENAMES")
    marker, when, name, k = None, "", "", 0
    if raw:
        marker, point = raw.split("|")
        when, name, kk = point.split(":")
        k = int(kk)
        if when not in ("before", "after"):
            raise SystemExit(f"PIPELINE_KILL_AT: WHEN must be before or after, got {when!r}")
    real = os.replace
    state = {"armed": False, "seen": 0}

    def replace(src, dst, *args, **kwargs):  # type: ignore[no-untyped-def]
        target = Path(dst).name
        hit = False
        if state["armed"] and target == name:
            state["seen"] += 1
            hit = state["seen"] == k
        if hit and when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
        real(src, dst, *args, **kwargs)
        if log:
            with open(log, "a") as fh:
                fh.write(f"{dst}\n")
        if hit and when == "after":
            os.kill(os.getpid(), signal.SIGKILL)
        if raw and target == marker:
            state["armed"] = True

    os.replace = replace


def main(argv: list[str]) -> None:
    _arm()
    from pilotclone.cli import app

    app(args=argv, prog_name="pilotclone")


if __name__ == "__main__":
    main(sys.argv[1:])
