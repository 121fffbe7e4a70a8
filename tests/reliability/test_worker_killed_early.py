"""A local worker process SIGKILLed as early as possible — the moment it appears, while its
interpreter starts — or at seeded moments of its start and its chunk: the pool reports it
within a bounded time (never waits forever), naming the worker, its chunk and the signal;
``pilotclone demos --workers 2`` then exits with one error line and the dataset already in
its folder stays whole and accepted."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from failinject import DEMOS_ARGS, Ref, finish, start

from pilotclone.data.demos import load_manifest
from pilotclone.executors import LocalExecutor, WorkerDiedError

pytestmark = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")

#: how long a killed worker may take to be reported (it is reported at once; without the
#: watch on the workers the pool could wait forever)
BOUND_S = 60.0


def _spawned_children(pid: int) -> list[int]:
    """The spawned multiprocessing workers among the children of ``pid`` (of any of its
    threads)."""
    out = []
    for kids in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            listed = kids.read_text().split()
        except OSError:
            continue
        for c in listed:
            try:
                if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes():
                    out.append(int(c))
            except OSError:
                continue
    return out


def _kill_first_worker(pid: int, delay_s: float, stop: threading.Event, seen: list[int]) -> None:
    """Poll ``pid``'s children every 0.5 ms; SIGKILL the first worker ``delay_s`` after it
    appears."""
    while not stop.is_set():
        kids = _spawned_children(pid)
        if kids:
            if delay_s:
                time.sleep(delay_s)
            os.kill(kids[0], signal.SIGKILL)
            seen.append(kids[0])
            return
        time.sleep(0.0005)


def _map_with_a_killed_worker(ex: LocalExecutor, delay_s: float) -> tuple[BaseException, float]:
    """Run four 0.3 s chunks on ``ex`` while a worker is killed; the error raised and the
    time it took. Fails the test (instead of hanging it) when nothing is raised in time."""
    stop, seen = threading.Event(), []
    killer = threading.Thread(
        target=_kill_first_worker, args=(os.getpid(), delay_s, stop, seen), daemon=True
    )
    box: dict[str, object] = {}

    def work() -> None:
        try:
            box["result"] = ex.map_chunks(time.sleep, [0.3, 0.3, 0.3, 0.3])
        except BaseException as e:
            box["error"] = e

    runner = threading.Thread(target=work, daemon=True)
    t0 = time.perf_counter()
    killer.start()
    runner.start()
    runner.join(BOUND_S)
    stop.set()
    took = time.perf_counter() - t0
    assert not runner.is_alive(), f"map_chunks still waiting {BOUND_S:.0f} s after the kill"
    assert seen, "no worker was seen to kill"
    assert "error" in box, f"a killed worker gave no error (result {box.get('result')!r})"
    return box["error"], took  # type: ignore[return-value]


def test_a_worker_killed_at_once_or_while_starting_is_reported_in_bounded_time() -> None:
    rng = np.random.default_rng(1210)
    # at once (three times), then seeded moments of its start and of its first chunk
    delays = [0.0, 0.0, 0.0, *rng.uniform(0.0, 0.8, size=3).round(3)]
    for delay in delays:
        with LocalExecutor(2) as ex:  # no worker yet: the first one seen is a starting one
            err, took = _map_with_a_killed_worker(ex, float(delay))
            assert isinstance(err, WorkerDiedError), (delay, repr(err))
            msg = str(err)
            assert "was killed by SIGKILL" in msg and "of 2 (pid" in msg, msg
            # killed before its first chunk was sent to it, or with its chunk
            assert "while it waited for a chunk" in msg or (
                "while running chunk " in msg and " of 4 " in msg
            ), msg
            assert took < BOUND_S
            # the executor is usable again: a fresh pool, the right results in order
            assert ex.map_chunks(abs, [-3, 2, -1]) == [3, 2, 1]


def test_demos_with_a_worker_killed_at_once_leaves_the_dataset_in_place(
    demos_ref: Ref, tmp_path: Path
) -> None:
    import shutil

    out = tmp_path / "run"
    shutil.copytree(demos_ref.folder, out)
    before = {p: p.read_bytes() for p in sorted((out / "demos").iterdir())}
    for _ in range(2):
        t0 = time.perf_counter()
        proc = start(["cli", "demos", "--out", str(out), *DEMOS_ARGS, "--workers", "2"])
        stop, seen = threading.Event(), []
        _kill_first_worker(proc.pid, 0.0, stop, seen)  # the moment the first one appears
        r = finish(proc, t0)
        assert seen, "no worker process seen"
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert "error: a worker process died (killed, or out of memory)" in r.stderr
        assert r.seconds < BOUND_S
        # what was there is untouched, and a reader still accepts it
        assert {p: p.read_bytes() for p in sorted((out / "demos").iterdir())} == before
        assert load_manifest(out) == load_manifest(demos_ref.folder)
