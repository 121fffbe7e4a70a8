"""``pilotclone demos`` killed (SIGKILL) at every rename and at seeded random times, then rerun:
the dataset a reader accepts is the uninterrupted run's, byte for byte; a data file beside a
manifest it does not belong to is refused, naming both."""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from failinject import (
    DEMOS_ARGS,
    Ref,
    assert_whole,
    demos_has_force,
    finish,
    ok,
    points,
    run,
    start,
)

from pilotclone.data.demos import DemosMismatchError, load_manifest
from pilotclone.errors import PilotcloneError


def _demos(out: Path) -> list[str]:
    return ["cli", "demos", "--out", str(out), *DEMOS_ARGS]


def _force() -> tuple[str, ...]:
    """``--force`` where ``pilotclone demos`` refuses another request's folder without it."""
    return ("--force",) if demos_has_force() else ()


def accepted_is_reference(out: Path, ref: Path) -> bool:
    """What a reader of ``out`` accepts is the reference dataset; False when it refuses."""
    try:
        manifest = load_manifest(out)
    except PilotcloneError:
        return False
    assert (out / "demos" / "demos.parquet").read_bytes() == (
        ref / "demos" / "demos.parquet"
    ).read_bytes()
    assert manifest == load_manifest(ref)
    return True


def test_killed_at_each_rename_in_turn_then_rerun(demos_ref: Ref, tmp_path: Path) -> None:
    assert demos_ref.renames == ["demos.parquet", "manifest.json"]
    out = tmp_path / "run"
    outcomes = []
    for point in points(demos_ref.renames):  # before/after each rename: 4 points, one folder
        r = run(_demos(out), kill_at=point)
        assert r.killed, (point, r.stderr)
        assert_whole(out)
        outcomes.append(accepted_is_reference(out, demos_ref.folder))
    # no manifest until the last rename; after it, the complete dataset
    assert outcomes == [False, False, False, True]
    ok(run(_demos(out)))
    assert accepted_is_reference(out, demos_ref.folder)


def test_killed_between_the_two_renames_over_another_dataset(
    demos_ref: Ref, other_demos_ref: Ref, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(other_demos_ref.folder, out)
    r = run([*_demos(out), *_force()], kill_at="after:demos.parquet:1")
    assert r.killed
    # new data beside the old manifest: refused, naming both files and what to do
    data, manifest = out / "demos" / "demos.parquet", out / "demos" / "manifest.json"
    with pytest.raises(DemosMismatchError) as e:
        load_manifest(out)
    msg = str(e.value)
    assert f"{data} does not belong to {manifest}" in msg and "rerun `pilotclone demos" in msg
    # the commands that read a dataset say so too, as one line, exit code 2
    t = run(["cli", "train", "--data", str(out), "--out", str(tmp_path / "t")])
    assert t.returncode == 2 and "does not belong to" in t.stderr
    assert "Traceback" not in t.stderr and not (tmp_path / "t").exists()
    ok(run([*_demos(out), *_force()]))
    assert accepted_is_reference(out, demos_ref.folder)


def test_killed_at_seeded_random_times_then_rerun(demos_ref: Ref, tmp_path: Path) -> None:
    rng = np.random.default_rng(1212)
    out = tmp_path / "run"
    for delay in rng.uniform(0.2, 1.0, size=3) * demos_ref.seconds:
        r = run(_demos(out), kill_after_s=float(delay))
        assert r.killed or r.returncode == 0, r.stderr
        assert_whole(out)
        accepted_is_reference(out, demos_ref.folder)
    ok(run(_demos(out)))
    assert accepted_is_reference(out, demos_ref.folder)


def _workers(pid: int) -> list[int]:
    """The pool workers among a process' children (Linux /proc)."""
    kids = Path(f"/proc/{pid}/task/{pid}/children")
    out = []
    for c in kids.read_text().split() if kids.exists() else []:
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmd:
            out.append(int(c))
    return out


def _cpu_s(pid: int) -> float:
    """CPU seconds a process has used (Linux /proc; 0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_a_killed_worker_is_reported_and_nothing_is_written(tmp_path: Path) -> None:
    out = tmp_path / "run"
    t0 = time.perf_counter()
    # 651 points, a few seconds of work for each worker: the four of DEMOS_ARGS are done
    # within a tenth of a second of a worker's start-up, and a kill that lands after its
    # chunk was handed back is no kill mid-work (seen once, the run then ended complete)
    grid = ["--speeds", "600:900:10", "--altitudes", "10000:20000:500"]
    proc = start(["cli", "demos", "--out", str(out), *grid, "--workers", "2"])
    # kill a worker that is running its chunk (an out-of-memory kill mid-work), not one still
    # starting its interpreter: a worker killed before it joined the pool can leave
    # ProcessPoolExecutor waiting for it forever (seen once in the full suite)
    while not (workers := [w for w in _workers(proc.pid) if _cpu_s(w) > 1.0]):
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    assert workers, "no working worker process seen"
    os.kill(workers[0], signal.SIGKILL)
    r = finish(proc, t0)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "error: a worker process died (killed, or out of memory)" in r.stderr
    assert not (out / "demos" / "demos.parquet").exists()
