"""Runs side by side and runs into occupied folders: two runs into different folders at once
write what each writes alone; a run into a folder that holds another run's data refuses,
names the folder and how to go on, and leaves the folder as it was."""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path

import pytest
from failinject import (
    DEMOS_ARGS,
    TRAIN_ARGS,
    Ref,
    demos_has_force,
    finish,
    metrics,
    ok,
    run,
    same_checkpoint,
    snapshot,
    start,
)

from pilotclone.aircraft import F16
from pilotclone.atomic import folder_lock
from pilotclone.data.demos import (
    DemoResult,
    DemosFolderError,
    DemoSpec,
    check_demos_folder,
    load_manifest,
    write_demos,
)
from pilotclone.learn.bc import TrainingError, train
from pilotclone.learn.dagger import DaggerConfig, DaggerError, run_dagger
from pilotclone.policy import PolicyConfig


def test_runs_into_different_folders_at_once_do_not_interfere(
    demos_ref: Ref, train_ref: Ref, tmp_path: Path
) -> None:
    demos = [tmp_path / "d1", tmp_path / "d2"]
    trains = [tmp_path / "t1", tmp_path / "t2"]
    t0 = time.perf_counter()
    procs = [start(["cli", "demos", "--out", str(d), *DEMOS_ARGS]) for d in demos]
    procs += [
        start(["cli", "train", "--data", str(demos_ref.folder), "--out", str(t), *TRAIN_ARGS])
        for t in trains
    ]
    for p in procs:
        ok(finish(p, t0))
    ref_data = (demos_ref.folder / "demos" / "demos.parquet").read_bytes()
    for d in demos:
        assert (d / "demos" / "demos.parquet").read_bytes() == ref_data
        assert load_manifest(d) == load_manifest(demos_ref.folder)
    for t in trains:
        for name in ("best.pt", "last.pt"):
            same_checkpoint(t / "checkpoints" / name, train_ref.folder / "checkpoints" / name)
        assert metrics(t) == metrics(train_ref.folder)


# --- occupied folders --------------------------------------------------------------------


def test_training_into_another_runs_folder_is_refused(
    demos_ref: Ref, train_ref: Ref, tmp_path: Path
) -> None:
    out = tmp_path / "t"
    shutil.copytree(train_ref.folder, out)
    before = snapshot(out)
    args = ["cli", "train", "--data", str(demos_ref.folder), "--out", str(out)]
    other = [*args, "--window", "10", "--hidden", "16", "--max-epochs", "2"]
    for cmd, says in ((other, "choose another --out"), ([*other, "--resume"], "config")):
        r = run(cmd)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert f"error: {out}:" in r.stderr and "config" in r.stderr and says in r.stderr
    assert snapshot(out) == before
    # a folder of a run that never finished an epoch, of another config: refused too
    (out / "checkpoints" / "last.pt").unlink()
    (out / "checkpoints" / "best.pt").unlink()
    cfg = PolicyConfig(window=10, hidden=16, max_epochs=2, batch_size=256)
    with pytest.raises(TrainingError, match=rf"{out}: holds a training run of another config"):
        train(demos_ref.folder, out, cfg, F16().control_limits)


def test_training_into_a_loop_or_policy_folder_is_refused(
    demos_ref: Ref, train_ref: Ref, tmp_path: Path
) -> None:
    cfg = PolicyConfig(window=10, hidden=8, max_epochs=2, batch_size=256)
    lim = F16().control_limits
    loop = tmp_path / "loop"
    loop.mkdir()
    (loop / "dagger.json").write_text("{}")
    with pytest.raises(TrainingError, match=rf"{loop}: holds a DAgger loop"):
        train(demos_ref.folder, loop, cfg, lim)
    policy = tmp_path / "policy"
    (policy / "checkpoints").mkdir(parents=True)
    shutil.copyfile(
        train_ref.folder / "checkpoints" / "best.pt", policy / "checkpoints" / "best.pt"
    )
    with pytest.raises(TrainingError, match=rf"{policy}: holds checkpoints/best.pt but no config"):
        train(demos_ref.folder, policy, cfg, lim)


def test_a_loop_into_another_runs_folder_is_refused(
    demos_ref: Ref, train_ref: Ref, dagger_ref: Ref, tmp_path: Path
) -> None:
    from crashrun import TINY_DAGGER

    cfg = DaggerConfig(**TINY_DAGGER)
    out = tmp_path / "t"
    shutil.copytree(train_ref.folder, out)
    with pytest.raises(DaggerError, match=rf"{out}: exists and is not a DAgger loop folder"):
        run_dagger(train_ref.folder, demos_ref.folder, out, cfg)
    loop = tmp_path / "loop"
    shutil.copytree(dagger_ref.folder, loop)
    before = snapshot(loop)
    with pytest.raises(DaggerError, match=rf"{loop}: already holds a DAgger loop"):
        run_dagger(train_ref.folder, demos_ref.folder, loop, cfg)
    other = DaggerConfig(**{**TINY_DAGGER, "limit_dps": 30.0})
    with pytest.raises(
        DaggerError, match=r"another request than the loop started with \(limit_dps: .* -> 30.0\)"
    ):
        run_dagger(train_ref.folder, demos_ref.folder, loop, other, resume=True)
    assert snapshot(loop) == before


def test_demonstrations_into_another_requests_folder_are_refused(
    demos_ref: Ref, other_demos_ref: Ref, tmp_path: Path
) -> None:
    out = tmp_path / "d"
    shutil.copytree(demos_ref.folder, out)
    before = snapshot(out)
    spec = DemoSpec(**{**load_manifest(other_demos_ref.folder)["spec"]})
    same = DemoSpec(**{**load_manifest(demos_ref.folder)["spec"]})
    check_demos_folder(out, same)  # the same request may be written again (a rerun)
    check_demos_folder(out, spec, force=True)
    with pytest.raises(DemosFolderError) as e:
        check_demos_folder(out, spec)
    msg = str(e.value)
    assert msg.startswith(f"{out / 'demos'}: holds the demonstrations of another request")
    assert "differing: altitudes_ft, speeds_fps" in msg and "another --out" in msg
    import pyarrow.parquet as pq

    other = pq.read_table(other_demos_ref.folder / "demos" / "demos.parquet")
    res = DemoResult(spec, other, load_manifest(other_demos_ref.folder)["runs"])
    with pytest.raises(DemosFolderError):
        write_demos(res, out, refuse_other=True)
    assert snapshot(out) == before


@pytest.mark.skipif(
    not demos_has_force(),
    reason="pilotclone demos has no --force yet (cli/demos.py: check_demos_folder, refuse_other)",
)
def test_demos_command_refuses_another_requests_folder(demos_ref: Ref, tmp_path: Path) -> None:
    out = tmp_path / "d"
    shutil.copytree(demos_ref.folder, out)
    before = snapshot(out)
    r = run(["cli", "demos", "--out", str(out), "--speeds", "650", "--altitudes", "13000"])
    assert r.returncode == 2 and "holds the demonstrations of another request" in r.stderr
    assert snapshot(out) == before


def test_a_second_writer_waits_for_the_folder(demos_ref: Ref, tmp_path: Path) -> None:
    """write_demos holds the folder's lock from its check to its second rename."""
    spec = DemoSpec(**{**load_manifest(demos_ref.folder)["spec"]})
    import pyarrow.parquet as pq

    res = DemoResult(
        spec,
        pq.read_table(demos_ref.folder / "demos" / "demos.parquet"),
        load_manifest(demos_ref.folder)["runs"],
    )
    done = threading.Event()

    def writer() -> None:
        write_demos(res, tmp_path)
        done.set()

    with folder_lock(tmp_path / "demos"):
        t = threading.Thread(target=writer)
        t.start()
        assert not done.wait(0.5)  # blocked while another holds the folder
        assert not (tmp_path / "demos" / "manifest.json").exists()
    t.join(30)
    assert done.is_set() and load_manifest(tmp_path)["n_rows"] == 4 * 705
