"""``pilotclone run`` killed with SIGKILL in a stage and resumed: no half-written file at any
point, and, resumed with ``--resume``, the same results as an uninterrupted run (the tiny
configuration, ``tiny.toml``). The fast test kills the demonstrations stage; the slow one
kills every stage in turn, in the middle of its renames, in one folder."""

from __future__ import annotations

from pathlib import Path

import pytest
from failinject import assert_whole, ok
from pipetools import (
    assert_same_results,
    middle_point,
    run,
    run_args,
    segments,
    stamps,
)

from pilotclone.pipeline.stages import stage_names


def _reference(tmp: Path, *extra: str) -> tuple[Path, list[str]]:
    out, log = tmp / "ref", tmp / "ref.log"
    ok(run(run_args(out, *extra), renames=log))
    return out, [Path(line).name for line in log.read_text().splitlines()]


def test_killed_in_demos_refused_without_resume_then_resumed(tmp_path: Path) -> None:
    ref, names = _reference(tmp_path, "--until", "demos")
    seg = segments(names)
    assert list(seg) == ["demos"] and seg["demos"].index("demos.parquet") < seg["demos"].index(
        "manifest.json"
    )
    out = tmp_path / "run"
    # the data file without its manifest
    r = run(run_args(out, "--until", "demos"), kill_at="demos.started.json|after:demos.parquet:1")
    assert r.killed, r.stderr
    assert_whole(out)
    assert not (out / "stages" / "demos.stamp.json").exists()
    r = run(run_args(out, "--until", "demos"))
    assert r.returncode == 2 and "stage 'demos' was interrupted" in r.stderr, r.stderr
    assert "--resume" in r.stderr
    ok(run(run_args(out, "--until", "demos", "--resume")))
    assert_whole(out)
    assert_same_results(out, ref)


@pytest.mark.slow
def test_killed_in_each_stage_in_turn_then_resumed(tmp_path: Path) -> None:
    ref, names = _reference(tmp_path)
    seg = segments(names)
    enabled = [s for s in stage_names() if s in seg]
    assert enabled == ["demos", "train", "critical", "dagger", "evaluate", "robustness", "report"]
    out = tmp_path / "run"
    for i, stage in enumerate(enabled):
        assert seg[stage], stage
        point = middle_point(stage, seg[stage])
        r = run(run_args(out, *(["--resume"] if i else [])), kill_at=point)
        assert r.killed, (point, r.returncode, r.stderr)
        assert_whole(out)
        done = {p.removesuffix(".stamp.json") for p in stamps(out)}
        assert done == set(enabled[:i]), (point, done)
    ok(run(run_args(out, "--resume")))
    assert_whole(out)
    assert_same_results(out, ref)
    # and a second run skips every stage, touching nothing
    before = stamps(out)
    r = ok(run(run_args(out)))
    assert stamps(out) == before
    assert "0 stage(s) run" in r.stdout, r.stdout
