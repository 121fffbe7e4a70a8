"""The pipeline suite's tools: ``pilotclone run`` as a subprocess killed at a chosen point
(``killrun.py``), and checks of a run folder: every file whole, and the same results as a
reference run."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from failinject import (
    ENV,
    Run,
    finish,
    metrics,
    plain_json,
    same_checkpoint,
)

KILLRUN = Path(__file__).with_name("killrun.py")
TINY = Path(__file__).with_name("tiny.toml")


def run_args(out: Path, *extra: str) -> list[str]:
    """``pilotclone run`` of the tiny configuration into ``out``."""
    return ["run", "--out", str(out), "--config", str(TINY), *extra]


def run(args: list[str], *, kill_at: str | None = None, renames: Path | None = None) -> Run:
    """``killrun.py ARGS`` to its end, or until killed at ``kill_at`` (``MARKER|WHEN:NAME:K``)."""
    env = {**os.environ, **ENV}
    for var, val in (
        ("PIPELINE_KILL_AT", kill_at),
        ("PILOTCLONE_RENAMES", None if renames is None else str(renames)),
    ):
        env.pop(var, None)
        if val is not None:
            env[var] = val
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, str(KILLRUN), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return finish(proc, t0)


def segments(names: list[str]) -> dict[str, list[str]]:
    """Per stage, the file names a run renamed between the stage's started record and its
    stamp (both left out), in order."""
    out: dict[str, list[str]] = {}
    current = None
    for n in names:
        if n.endswith(".started.json"):
            current = n.removesuffix(".started.json")
            out[current] = []
        elif current is not None and n == f"{current}.stamp.json":
            current = None
        elif current is not None:
            out[current].append(n)
    return out


def middle_point(stage: str, names: list[str]) -> str:
    """A kill point in the middle of ``stage`` (``PIPELINE_KILL_AT``): just after the middle
    rename of its segment ``names``, counted from its started record."""
    i = len(names) // 2
    k = names[: i + 1].count(names[i])
    return f"{stage}.started.json|after:{names[i]}:{k}"


def files(folder: Path) -> list[str]:
    """The files of a run folder, less atomic temporaries, by relative path."""
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*")
        if p.is_file() and not p.name.startswith(".")
    )


#: records that hold times or hashes of files holding times
TIMED = ("stages/", "report.html", "report_figures/")


def assert_same_results(out: Path, ref: Path) -> None:
    """``out`` holds the files ``ref`` holds, with the same content: data files byte for
    byte, JSON less timings (and its folder's path), checkpoints tensor for tensor, training
    metrics less their times; the report and the stages' records (times) only whole."""
    assert files(out) == files(ref)
    for rel in files(ref):
        a, b = out / rel, ref / rel
        if rel.startswith(TIMED) or rel.endswith(".png"):
            continue  # figures: drawn from the data compared here
        if rel.endswith(".json"):
            assert plain_json(a, out, ref) == plain_json(b, ref, ref), rel
        elif rel.endswith(".jsonl"):
            assert metrics(a.parent) == metrics(b.parent), rel
        elif rel.endswith(".pt"):
            same_checkpoint(a, b, paths=(str(out), str(ref)))
        elif rel.endswith(".toml"):
            assert a.read_text() == b.read_text(), rel
        else:
            assert a.read_bytes() == b.read_bytes(), rel


def stamps(out: Path) -> dict[str, float]:
    """Modification time of each stage's stamp."""
    return {p.name: p.stat().st_mtime_ns for p in (out / "stages").glob("*.stamp.json")}
