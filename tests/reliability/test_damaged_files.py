"""Truncated and damaged files: the demonstrations (Parquet and manifest), a trajectory or
DAgger round file, policy checkpoints (safetensors + JSON), a training run's JSON files and a
critical-error file. Each is refused with an error that names the file and the problem —
never read as other numbers."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from failinject import TRAIN_ARGS, Ref, run

from pilotclone.aircraft import F16
from pilotclone.data.demos import (
    DemosMismatchError,
    UnsealedDataWarning,
    load_manifest,
    unsealed_allowed,
)
from pilotclone.data.files import DatasetFileError, read_trajectory_table
from pilotclone.data.windows import read_runs
from pilotclone.learn.bc import TrainingError, read_metrics, train
from pilotclone.learn.critical import CriticalErrorFileError, read_critical_error
from pilotclone.learn.dagger import round_complete
from pilotclone.policy import PolicyConfig
from pilotclone.policy.checkpoint import CheckpointError, load_checkpoint, read_blob


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _flip(path: Path, offset: int) -> None:
    b = bytearray(path.read_bytes())
    b[offset] ^= 0x10
    path.write_bytes(bytes(b))


def _data_region(path: Path) -> tuple[int, int]:
    """Byte range of a Parquet file's data pages (between the magic and the footer)."""
    raw = path.read_bytes()
    footer = int.from_bytes(raw[-8:-4], "little")
    return 4, len(raw) - 8 - footer


# --- the demonstrations ------------------------------------------------------------------


def test_truncated_demonstrations_are_refused_naming_both_files(
    demos_ref: Ref, tmp_path: Path
) -> None:
    out = _copy(demos_ref.folder, tmp_path / "d")
    data, man = out / "demos" / "demos.parquet", out / "demos" / "manifest.json"
    raw = data.read_bytes()
    data.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DemosMismatchError) as e:
        load_manifest(out)
    assert f"{data} does not belong to {man}" in str(e.value)
    assert f"records {len(raw)} bytes, the file has {len(raw) // 2} (truncated)" in str(e.value)
    # and as one line from a command that reads it, exit code 2, nothing written
    r = run(["cli", "train", "--data", str(out), "--out", str(tmp_path / "t"), *TRAIN_ARGS])
    assert r.returncode == 2 and "(truncated)" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "t").exists()


def test_damaged_demonstrations_are_refused_by_their_hash(demos_ref: Ref, tmp_path: Path) -> None:
    out = _copy(demos_ref.folder, tmp_path / "d")
    data = out / "demos" / "demos.parquet"
    lo, hi = _data_region(data)
    _flip(data, (lo + hi) // 2)  # same size: only the hash tells
    with pytest.raises(DemosMismatchError, match=r"the manifest records sha256 [0-9a-f]{12}\.\.\."):
        load_manifest(out)


def test_damaged_manifest_is_named(demos_ref: Ref, tmp_path: Path) -> None:
    out = _copy(demos_ref.folder, tmp_path / "d")
    man = out / "demos" / "manifest.json"
    man.write_text(man.read_text()[:100])
    with pytest.raises(DatasetFileError, match=rf"{man}: damaged manifest, not valid JSON"):
        load_manifest(out)


def test_manifest_of_an_earlier_pilotclone(
    demos_ref: Ref, other_demos_ref: Ref, tmp_path: Path
) -> None:
    """A manifest without the data's hash (its seal) is refused, naming --allow-unsealed;
    allowed, it is checked against the data file's own record of its request and row count
    with a warning: its own data is accepted, another dataset's is refused."""
    out = _copy(demos_ref.folder, tmp_path / "d")
    man = out / "demos" / "manifest.json"
    m = json.loads(man.read_text())
    for k in ("data_file", "data_bytes", "data_sha256"):
        m.pop(k)
    man.write_text(json.dumps(m))
    with pytest.raises(DatasetFileError, match=r"an unsealed manifest .*--allow-unsealed"):
        load_manifest(out)
    with unsealed_allowed(), pytest.warns(UnsealedDataWarning, match="cannot be verified"):
        assert load_manifest(out)["n_rows"] == 4 * 705
    shutil.copyfile(
        other_demos_ref.folder / "demos" / "demos.parquet", out / "demos" / "demos.parquet"
    )
    with unsealed_allowed(), pytest.warns(UnsealedDataWarning):
        with pytest.raises(DemosMismatchError, match="rows of request grid 'custom', 4 points"):
            load_manifest(out)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda m: m.update(data_bytes="abc"), r"data_bytes is \"abc\", it should be an integer"),
        (lambda m: m.pop("n_rows"), r"no 'n_rows'"),
        (lambda m: m.pop("runs"), r"no 'runs'"),
        (lambda m: m.pop("schema_version"), r"no 'schema_version'"),
        (lambda m: m.update(schema_version=99), r"schema_version is 99, it should be the schema"),
        (lambda m: m["spec"].update(speeds_fps="fast"), r"spec.speeds_fps is \"fast\""),
        (lambda m: m["spec"].update(speeds_fps=[700, "x"]), r"spec.speeds_fps is \[700, \"x\"\]"),
        (lambda m: m.update(n_runs=3), r"n_runs is 3, it should be the number of runs listed"),
        (lambda m: m["runs"][0].update(success="yes"), r"runs\[0\] is .*true/false success"),
    ],
    ids=[
        "bytes-text",
        "no-rows",
        "no-runs",
        "no-schema",
        "schema-99",
        "speeds-text",
        "speeds-mixed",
        "n-runs",
        "success-text",
    ],
)
def test_every_manifest_key_is_typed_and_checked(demos_ref: Ref, tmp_path: Path, edit, message):
    out = _copy(demos_ref.folder, tmp_path / "d")
    man = out / "demos" / "manifest.json"
    m = json.loads(man.read_text())
    edit(m)
    man.write_text(json.dumps(m))
    with pytest.raises(DatasetFileError, match=rf"{man}: damaged manifest: {message}"):
        load_manifest(out)


def test_runs_the_manifest_records_as_failed_are_failed(demos_ref: Ref, tmp_path: Path) -> None:
    """Marking every run failed in the manifest leaves no successful run to train on."""
    from pilotclone.aircraft import F16
    from pilotclone.data.windows import load_runs

    out = _copy(demos_ref.folder, tmp_path / "d")
    limits = F16().control_limits
    assert load_runs(out, "dcm20", limits).success.all()
    man = out / "demos" / "manifest.json"
    m = json.loads(man.read_text())
    m["failed_runs"] = [r["run_id"] for r in m["runs"]]
    man.write_text(json.dumps(m))
    assert not load_runs(out, "dcm20", limits).success.any()


# --- trajectory and round files ----------------------------------------------------------


def test_truncated_or_damaged_parquet_is_an_error_naming_the_file(
    demos_ref: Ref, tmp_path: Path
) -> None:
    src = demos_ref.folder / "demos" / "demos.parquet"
    good = read_trajectory_table(src)[0]
    p = tmp_path / "t.parquet"
    raw = src.read_bytes()
    for cut in (0, 3, 1000, len(raw) // 2, len(raw) - 1):
        p.write_bytes(raw[:cut])
        with pytest.raises(DatasetFileError, match=rf"{p}: truncated or damaged"):
            read_trajectory_table(p)
    # a flipped bit in the data pages: the page checksums catch it; never other numbers
    lo, hi = _data_region(src)
    caught = 0
    for off in np.random.default_rng(1217).integers(lo, hi, size=40):
        p.write_bytes(raw)
        _flip(p, int(off))
        try:
            table = read_trajectory_table(p)[0]
        except DatasetFileError as e:
            assert str(e).startswith(f"{p}: truncated or damaged"), e
            caught += 1
        else:
            assert table.equals(good)  # a bit of no consequence (e.g. a page's statistics)
    assert caught >= 36


def test_damaged_round_files(dagger_ref: Ref, tmp_path: Path) -> None:
    """A truncated round is an error naming it for its readers; the loop sees the round as
    incomplete (and flies it again on resume) when its data or its manifest is damaged."""
    rounds = _copy(dagger_ref.folder / "rounds", tmp_path / "rounds")
    assert round_complete(rounds, 0)
    data, man = rounds / "round-000.parquet", rounds / "round-000.json"
    raw = data.read_bytes()
    data.write_bytes(raw[: len(raw) - 100])
    with pytest.raises(DatasetFileError, match=rf"{data}: truncated or damaged"):
        read_runs(data, "thesis18", F16().control_limits)
    assert not round_complete(rounds, 0)
    data.write_bytes(raw)
    _flip(data, sum(_data_region(data)) // 2)
    assert not round_complete(rounds, 0)  # the manifest's hash
    data.write_bytes(raw)
    man.write_text(man.read_text()[:-20])
    assert not round_complete(rounds, 0)


# --- checkpoints and the training run folder ---------------------------------------------


def test_truncated_checkpoints_name_the_file_and_the_cut(train_ref: Ref, tmp_path: Path) -> None:
    src = train_ref.folder / "checkpoints" / "best.pt"
    raw = src.read_bytes()
    header = int.from_bytes(raw[:8], "little")
    p = tmp_path / "best.pt"
    for cut in (0, 5, 8, header // 2, header + 8, (header + len(raw)) // 2, len(raw) - 1):
        p.write_bytes(raw[:cut])
        with pytest.raises(CheckpointError) as e:
            load_checkpoint(p)
        msg = str(e.value)
        assert msg.startswith(f"{p}: truncated"), msg
        if cut >= 8:  # how much of the file is there
            assert f"the file has {cut}" in msg, msg
    # a damaged header: named, with what could not be read
    p.write_bytes(raw[:20] + b"\xff" + raw[21:])
    with pytest.raises(CheckpointError, match=rf"{p}: "):
        load_checkpoint(p)
    # from the command line, as one line
    r = run(["cli", "evaluate", "--policy", str(p), "--speeds", "700", "--altitudes", "12000"])
    assert r.returncode == 2 and str(p) in r.stderr and "Traceback" not in r.stderr


def test_damaged_training_run_files_are_named(
    demos_ref: Ref, train_ref: Ref, tmp_path: Path
) -> None:
    cfg = PolicyConfig(window=10, hidden=8, max_epochs=2, batch_size=256)
    lim = F16().control_limits
    out = _copy(train_ref.folder, tmp_path / "t")
    last = out / "checkpoints" / "last.pt"
    last.write_bytes(last.read_bytes()[:-10])
    with pytest.raises(CheckpointError, match=rf"{last}: truncated"):
        train(demos_ref.folder, out, cfg, lim, resume=True)
    shutil.copyfile(train_ref.folder / "checkpoints" / "last.pt", last)
    (out / "split.json").write_text('{"train": [[-1, 0]')
    with pytest.raises(TrainingError, match=rf"{out / 'split.json'}: damaged, not valid JSON"):
        train(demos_ref.folder, out, cfg, lim, resume=True)
    (out / "config.json").write_text("[]")
    with pytest.raises(TrainingError, match=rf"{out / 'config.json'}: damaged, not a JSON object"):
        train(demos_ref.folder, out, cfg, lim, resume=True)
    (out / "metrics.jsonl").write_text('{"epoch": 1}\n{"epoch": 2, "val')
    with pytest.raises(CheckpointError, match=rf"{out / 'metrics.jsonl'}: line 2 is not a JSON"):
        read_metrics(out)
    read_blob(train_ref.folder / "checkpoints" / "last.pt")  # the reference is untouched


def test_damaged_critical_error_file_is_named(tmp_path: Path) -> None:
    p = tmp_path / "critical_error.json"
    doc = {
        "aircraft": "f16",
        "maneuver": "split-s",
        "limit_dps": 26.0,
        "per_phase": {},
        "cases": [],
        "grid": {},
    }
    p.write_text(json.dumps(doc))
    assert read_critical_error(p, aircraft="f16", maneuver="split-s").limit_dps == 26.0
    p.write_text(json.dumps(doc)[:40])
    with pytest.raises(CriticalErrorFileError, match=rf"{p}: not a valid critical-error file"):
        read_critical_error(tmp_path, aircraft="f16", maneuver="split-s")
