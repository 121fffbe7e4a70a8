"""The DAgger loop (one iteration on a 2 x 2 grid, one epoch; ``crashrun.py dagger``, the
loop ``pilotclone dagger`` runs) killed with SIGKILL at chosen renames and at a seeded random
time, then resumed: the same rounds byte for byte, the same retrained policy, evaluations,
summary and final policy as the uninterrupted loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from failinject import (
    Ref,
    assert_whole,
    metrics,
    ok,
    plain_json,
    points,
    run,
    same_checkpoint,
)

from pilotclone.learn.dagger import round_complete


def _dagger(out: Path, policy: Path, demos: Path) -> list[str]:
    args = ["dagger", str(out), str(policy), str(demos)]
    return [*args, "--resume"] if (out / "dagger.json").is_file() else args


def check_left_over(out: Path, ref: Path) -> None:
    assert_whole(out)
    if round_complete(out / "rounds", 0):  # a complete round is the reference's
        name = "round-000.parquet"
        assert (out / "rounds" / name).read_bytes() == (ref / "rounds" / name).read_bytes()
    m = metrics(out / "iter-1" / "train")
    assert m == metrics(ref / "iter-1" / "train")[: len(m)]
    if (out / "final.json").is_file():
        same_checkpoint(
            out / "checkpoints" / "best.pt",
            ref / "checkpoints" / "best.pt",
            paths=(str(out), str(ref)),
        )


def check_same_loop(out: Path, ref: Path) -> None:
    for name in ("round-000.parquet",):
        assert (out / "rounds" / name).read_bytes() == (ref / "rounds" / name).read_bytes()
    for rel in (
        "dagger.json",
        "rounds/round-000.json",
        "iter-0/evaluation.json",
        "iter-1/evaluation.json",
        "iter-1/train/config.json",
        "iter-1/train/test_metrics.json",
        "summary.json",
        "final.json",
    ):
        assert plain_json(out / rel, out, ref) == plain_json(ref / rel, ref, ref), rel
    train = ("iter-1/train/checkpoints/best.pt", "iter-1/train/checkpoints/last.pt")
    for rel in (*train, "checkpoints/best.pt"):
        same_checkpoint(out / rel, ref / rel, paths=(str(out), str(ref)))
    assert metrics(out / "iter-1" / "train") == metrics(ref / "iter-1" / "train")


def test_killed_at_renames_then_resumed(
    demos_ref: Ref, train_ref: Ref, dagger_ref: Ref, tmp_path: Path
) -> None:
    names = dagger_ref.renames
    assert names[0] == "dagger.json" and names[-1] == "final.json"
    assert names.index("round-000.parquet") + 1 == names.index("round-000.json")
    # the round's data without its manifest; the retraining started and one epoch in; the
    # final policy copied without final.json; and one seeded random point
    chosen = ["after:round-000.parquet:1", "after:best.pt:1", "after:best.pt:2"]
    rest = [p for p in points(names) if p not in chosen]
    chosen.append(rest[int(np.random.default_rng(1215).integers(len(rest)))])
    out = tmp_path / "loop"
    for point in chosen:
        r = run(_dagger(out, train_ref.folder, demos_ref.folder), kill_at=point)
        assert r.killed or r.returncode == 0, (point, r.stderr)
        check_left_over(out, dagger_ref.folder)
    ok(run(_dagger(out, train_ref.folder, demos_ref.folder)))
    check_same_loop(out, dagger_ref.folder)


@pytest.mark.slow
def test_killed_at_seeded_random_times_then_resumed(
    demos_ref: Ref, train_ref: Ref, dagger_ref: Ref, tmp_path: Path
) -> None:
    rng = np.random.default_rng(1216)
    out = tmp_path / "loop"
    for delay in rng.uniform(0.3, 1.0, size=3) * dagger_ref.seconds:
        r = run(_dagger(out, train_ref.folder, demos_ref.folder), kill_after_s=float(delay))
        assert r.killed or r.returncode == 0, r.stderr
        check_left_over(out, dagger_ref.folder)
    ok(run(_dagger(out, train_ref.folder, demos_ref.folder)))
    check_same_loop(out, dagger_ref.folder)
