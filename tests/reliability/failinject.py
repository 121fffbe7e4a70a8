"""The reliability suite's tools: start pilotclone as a subprocess, kill it (at a chosen rename
or after a seeded delay), and check what it left behind.

A killed command may leave its temporaries (``.NAME.<random>.tmp``, which no reader opens);
every other file must be whole: readable by the reader of its kind. What a reader accepts must
be what an uninterrupted run writes.
"""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CRASHRUN = Path(__file__).with_name("crashrun.py")
#: one thread everywhere, as the reference runs: the same arithmetic in every process
ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "PYTHONWARNINGS": "ignore",
}
#: temporaries of pilotclone.atomic, and of the figures (evaluate.plots writes its own)
TEMPORARY = re.compile(r"^\..+\.[0-9a-f]{12}\.tmp$|^\..+\.tmp\.png$")
PNG_END = b"IEND\xaeB`\x82"

#: the tiny runs of the suite (a 2 x 2 grid, a tiny network, 2 epochs)
DEMOS_ARGS = ["--speeds", "700,800", "--altitudes", "12000,16000"]
OTHER_DEMOS_ARGS = ["--speeds", "650,750", "--altitudes", "13000,15000"]
TRAIN_ARGS = ["--window", "10", "--hidden", "8", "--max-epochs", "2", "--batch-size", "256"]


@dataclass(frozen=True)
class Ref:
    """An uninterrupted run: its folder, the file names it renamed into place (in order) and
    its wall time."""

    folder: Path
    renames: list[str]
    seconds: float


@dataclass
class Run:
    """How a subprocess ended: its exit code (-9: killed), output and wall time."""

    returncode: int
    stdout: str
    stderr: str
    seconds: float

    @property
    def killed(self) -> bool:
        return self.returncode == -signal.SIGKILL


def start(
    args: list[str],
    *,
    kill_at: str | None = None,
    pause_at: str | None = None,
    renames: Path | None = None,
) -> subprocess.Popen[str]:
    """Start ``crashrun.py ARGS`` (``cli ...`` or ``dagger ...``) with the suite's
    environment."""
    env = {**os.environ, **ENV}
    for var, val in (
        ("PILOTCLONE_KILL_AT", kill_at),
        ("PILOTCLONE_PAUSE_AT", pause_at),
        ("PILOTCLONE_RENAMES", None if renames is None else str(renames)),
    ):
        env.pop(var, None)
        if val is not None:
            env[var] = val
    return subprocess.Popen(
        [sys.executable, str(CRASHRUN), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc: subprocess.Popen[str], t0: float, *, kill_after_s: float | None = None) -> Run:
    """Wait for ``proc``; with ``kill_after_s``, SIGKILL it when it runs longer."""
    try:
        out, err = proc.communicate(timeout=kill_after_s if kill_after_s is not None else 300)
    except subprocess.TimeoutExpired:
        if kill_after_s is None:
            proc.kill()
            proc.communicate()
            raise
        proc.send_signal(signal.SIGKILL)
        out, err = proc.communicate()
    return Run(proc.returncode, out, err, time.perf_counter() - t0)


def run(
    args: list[str],
    *,
    kill_at: str | None = None,
    kill_after_s: float | None = None,
    renames: Path | None = None,
) -> Run:
    """Run ``crashrun.py ARGS`` to its end, or until killed (at the rename ``kill_at``, see
    crashrun.py, or after ``kill_after_s`` seconds)."""
    t0 = time.perf_counter()
    proc = start(args, kill_at=kill_at, renames=renames)
    return finish(proc, t0, kill_after_s=kill_after_s)


def ok(r: Run) -> Run:
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    return r


@functools.cache
def demos_has_force() -> bool:
    """Whether ``pilotclone demos`` has ``--force`` (and so refuses another request's folder
    without it)."""
    return "--force" in ok(run(["cli", "demos", "--help"])).stdout


def renamed(log: Path) -> list[str]:
    """File names of the renames an instrumented run made, in order."""
    return [Path(line).name for line in log.read_text().splitlines()]


def points(names: list[str]) -> list[str]:
    """Every kill point of a run that renamed ``names``: before and after each rename, as
    ``PILOTCLONE_KILL_AT`` values."""
    out = []
    for i, name in enumerate(names):
        k = names[: i + 1].count(name)
        out += [f"before:{name}:{k}", f"after:{name}:{k}"]
    return out


# --- what a folder holds -----------------------------------------------------------------


def assert_whole(folder: Path) -> None:
    """Every file under ``folder`` is a temporary of an atomic write or whole: JSON that
    parses, JSON lines that parse, a Parquet file or checkpoint that its reader accepts, a PNG
    with its end chunk, TOML that parses, HTML with its closing tag (``pilotclone run``'s
    config and report). Anything else is a half-written file a reader could meet."""
    from pilotclone.data.files import read_trajectory_table
    from pilotclone.policy.checkpoint import read_blob

    for p in sorted(folder.rglob("*")):
        if p.is_dir():
            continue
        if p.name.startswith("."):
            assert TEMPORARY.match(p.name), f"{p}: a hidden file that is no atomic temporary"
            continue
        data = p.read_bytes()
        if p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".jsonl":
            for line in data.decode().splitlines():
                json.loads(line)
        elif p.suffix == ".parquet":
            read_trajectory_table(p)
        elif p.suffix == ".pt":
            read_blob(p)
        elif p.suffix == ".png":
            assert data.startswith(b"\x89PNG") and data.endswith(PNG_END), f"{p}: cut PNG"
        elif p.suffix == ".toml":
            tomllib.loads(data.decode())
        elif p.suffix == ".html":
            assert data.rstrip().endswith(b"</html>"), f"{p}: cut HTML"
        else:
            raise AssertionError(f"{p}: a file the suite does not know")


def plain_json(path: Path, out: Path, ref: Path) -> Any:
    """A JSON file less its timings (keys starting ``seconds``), with the folder ``out`` read
    as ``ref``: what an interrupted-and-resumed run must equal an uninterrupted one in."""
    text = path.read_text().replace(str(out), str(ref))

    def drop(o: Any) -> Any:
        if isinstance(o, dict):
            return {k: drop(v) for k, v in o.items() if not k.startswith("seconds")}
        if isinstance(o, list):
            return [drop(v) for v in o]
        return o

    return drop(json.loads(text))


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file's bytes, by its path in ``folder``."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def metrics(folder: Path) -> list[dict[str, Any]]:
    """A training run's metrics less their timing."""
    p = folder / "metrics.jsonl"
    rows = [json.loads(line) for line in p.read_text().splitlines()] if p.is_file() else []
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def same_checkpoint(a: Path, b: Path, *, paths: tuple[str, str] = ("", "")) -> None:
    """Two checkpoints hold the same tensors and the same metadata (with the folder path
    ``paths[0]`` in ``a`` read as ``paths[1]``)."""
    import torch

    from pilotclone.policy.checkpoint import read_blob

    ba, bb = read_blob(a), read_blob(b)
    for k in ("state_dict",):
        assert ba[k].keys() == bb[k].keys()
        for n in ba[k]:
            assert torch.equal(ba[k][n], bb[k][n]), (a, n)
    meta = ("config", "features", "scaler", "training", "train_state", "best_epoch")
    ja = json.dumps({k: ba.get(k) for k in meta}, sort_keys=True)
    jb = json.dumps({k: bb.get(k) for k in meta}, sort_keys=True)
    if paths[0]:
        ja = ja.replace(paths[0], paths[1])
    assert ja == jb, (a, b)
