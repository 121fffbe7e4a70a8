"""Several policies flown as one (``pilotclone ensemble``): the mean of the members' commands,
on every path that flies a checkpoint, and the refusals of policies that cannot be combined."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler
from pilotclone.learn.bc import TrainingError, _check_init
from pilotclone.learn.transfer import TransferConfig, TransferError, run_transfer
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.checkpoint import (
    CONTENT_HASH_KEY,
    CheckpointError,
    PolicyCheckpoint,
    UnsealedCheckpointWarning,
    load_checkpoint,
    save_checkpoint,
)
from pilotclone.policy.context import FlightContextWarning
from pilotclone.policy.ensemble import EnsembleError, combine, write_ensemble
from pilotclone.policy.model import PolicyEnsemble
from pilotclone.policy.onnx import PARITY_ATOL, export_onnx, load_onnx_policy
from pilotclone.strictjson import loads as strict_loads

CFG = PolicyConfig(feature_set="dcm20", window=8, hidden=10, pred_hidden=10)
FEATS = feature_names(CFG.feature_set)
CONTEXT = {"aircraft": "f16", "xcg": 0.35, "sample_dt_s": 0.04, "expert": "ndi"}
runner = CliRunner()


def _scaler() -> MinMaxScaler:
    rng = np.random.default_rng(7)
    low = rng.normal(size=len(FEATS))
    return MinMaxScaler(low, low + rng.uniform(0.5, 4.0, size=len(FEATS)))


def _member(seed: int, **kw) -> PolicyCheckpoint:
    """A small random network (weights scaled up so that its commands depend on the window)."""
    torch.manual_seed(seed)
    model = CompositeLSTMAutoencoder(len(FEATS), replace(CFG, seed=seed))
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(3.0)
    fields = {"context": dict(CONTEXT), "scaler": _scaler(), **kw}
    return PolicyCheckpoint(
        replace(CFG, seed=seed), FEATS, fields.pop("scaler"), model.state_dict(), **fields
    )


def _windows(batch: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.2, 1.2, size=(batch, CFG.window, len(FEATS))).astype(np.float32)


def _act(ck: PolicyCheckpoint, w: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return ck.build().act(torch.from_numpy(w)).numpy()


@pytest.fixture()
def files(tmp_path: Path) -> list[Path]:
    return [save_checkpoint(_member(s), tmp_path / f"m{s}.pt") for s in (1, 2, 3)]


def test_commands_are_the_members_mean(files: list[Path], tmp_path: Path) -> None:
    members = [load_checkpoint(f) for f in files]
    ens = write_ensemble(files, tmp_path / "ens.pt")
    back = load_checkpoint(tmp_path / "ens.pt")
    assert back.members == ens.members == 3 and isinstance(back.build(), PolicyEnsemble)
    w = _windows(16)
    each = np.stack([_act(m, w) for m in members])
    np.testing.assert_allclose(_act(back, w), each.mean(axis=0), rtol=0, atol=1e-6)
    # the members really differ (so the mean is not any one of them)
    assert np.abs(each[0] - each[1]).max() > 1e-2
    rec = back.training["ensemble"]["members"]
    assert [m["seed"] for m in rec] == [1, 2, 3]
    assert [m["source"] for m in rec] == [str(f) for f in files]
    assert all(len(m["sha256"]) == 64 for m in rec)
    assert back.context == CONTEXT and back.scaler.to_dict() == members[0].scaler.to_dict()


def test_onnx_export_of_an_ensemble_flies_the_mean(files: list[Path], tmp_path: Path) -> None:
    ens = write_ensemble(files, tmp_path / "ens.pt")
    res = export_onnx(ens, tmp_path / "ens.onnx")
    assert res.parity_max_abs_diff <= PARITY_ATOL
    one = sum(p.numel() for p in CompositeLSTMAutoencoder(len(FEATS), CFG).flying_parameters())
    assert res.n_parameters == 3 * one
    sess = load_onnx_policy(tmp_path / "ens.onnx").session()
    w = _windows(5, seed=1)
    got = sess.run(None, {sess.get_inputs()[0].name: w})[0]
    np.testing.assert_allclose(got, _act(ens, w), atol=PARITY_ATOL)


def test_file_without_members_key_is_one_network(files: list[Path], tmp_path: Path) -> None:
    """Files written before ensembles have no ``members``: they hold one network."""
    with safe_open(files[0], framework="pt") as f:
        meta = json.loads(f.metadata()["pilotclone"])
    meta.pop("members")
    meta.pop(CONTENT_HASH_KEY)
    save_file(load_file(files[0]), tmp_path / "old.pt", metadata={"pilotclone": json.dumps(meta)})
    with pytest.warns(UnsealedCheckpointWarning):
        old = load_checkpoint(tmp_path / "old.pt")
    assert old.members == 1
    np.testing.assert_array_equal(
        _act(old, _windows(3)), _act(load_checkpoint(files[0]), _windows(3))
    )


def _other_scaler() -> MinMaxScaler:
    sc = _scaler()
    high = sc.high.copy()
    high[FEATS.index("an_g")] += 1.0
    return MinMaxScaler(sc.low, high)


@pytest.mark.parametrize(
    ("other", "match"),
    [
        (
            lambda: _member(9, scaler=_other_scaler()),
            "scaled otherwise than .* feature 'an_g' high",
        ),
        (lambda: _member(9, aircraft="jsbsim:f16"), "trained on aircraft 'jsbsim:f16'"),
        (
            lambda: _member(9, context={**CONTEXT, "xcg": 0.30}),
            r"another flight context .* xcg: 0.35 -> 0.3",
        ),
        (lambda: combine([_member(4), _member(5)]), "already an ensemble of 2 networks"),
    ],
)
def test_policies_that_differ_are_refused(other, match: str) -> None:
    with pytest.raises(EnsembleError, match=match):
        combine([_member(1), other()])


def test_a_member_without_a_context_is_combined_with_a_warning() -> None:
    with pytest.warns(FlightContextWarning, match="member 2: records no flight context"):
        ens = combine([_member(1), _member(2, context={})])
    assert ens.context == CONTEXT
    assert combine([_member(1, context={}), _member(2, context={})]).context == {}


def test_other_network_and_counts_are_refused() -> None:
    torch.manual_seed(0)
    cfg = replace(CFG, hidden=12)
    wide = PolicyCheckpoint(
        cfg, FEATS, _scaler(), CompositeLSTMAutoencoder(len(FEATS), cfg).state_dict()
    )
    with pytest.raises(EnsembleError, match="another network than member 1: hidden 10 vs 12"):
        combine([_member(1), wide])
    with pytest.raises(EnsembleError, match="needs 2 to 32 policies, got 1"):
        combine([_member(1)])


def test_files_that_cannot_be_an_ensemble_are_refused(files: list[Path], tmp_path: Path) -> None:
    with pytest.raises(EnsembleError, match="the same policy given twice"):
        write_ensemble([files[0], files[1], files[0]], tmp_path / "e.pt")
    with pytest.raises(EnsembleError, match="is one of the members"):
        write_ensemble(files, files[2])
    with pytest.raises(EnsembleError, match="export it after"):
        write_ensemble(files, tmp_path / "e.onnx")
    before = files[2].read_bytes()
    bad = tmp_path / "bad.pt"
    bad.write_bytes(before[:100])
    with pytest.raises(CheckpointError, match=r"bad\.pt"):
        write_ensemble([files[0], bad], tmp_path / "e.pt")
    assert not (tmp_path / "e.pt").exists() and files[2].read_bytes() == before


def test_ensembles_are_not_warm_started_or_transferred(files: list[Path], tmp_path: Path) -> None:
    ens = write_ensemble(files, tmp_path / "ens.pt")
    with pytest.raises(TrainingError, match="cannot warm-start from an ensemble of 3"):
        _check_init(ens, CFG)
    with pytest.raises(TransferError, match="an ensemble of 3 networks; transfer fine-tunes one"):
        run_transfer(tmp_path / "ens.pt", tmp_path / "tr", TransferConfig())
    assert not (tmp_path / "tr").exists()


def test_cli_writes_and_evaluate_flies_the_ensemble(files: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "ens.pt"
    r = runner.invoke(app, ["ensemble", *map(str, files), "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = strict_loads(r.stdout)
    assert d["members"] == 3 and d["out"] == str(out) and len(d["sources"]) == 3
    r = runner.invoke(
        app,
        ["evaluate", "--policy", str(out), "--speeds", "750", "--altitudes", "15000", "--json"],
    )
    assert r.exit_code == 0, r.output
    (grid,) = strict_loads(r.stdout)["grids"].values()
    assert grid["n_runs"] == 1 and grid["pilot"] == "policy"
    r = runner.invoke(app, ["ensemble", str(files[0]), "--out", str(tmp_path / "x.pt")])
    assert r.exit_code == 2 and "needs 2 to 32 policies, got 1" in r.output
    assert not (tmp_path / "x.pt").exists()


def _loop(root: Path, seeds: list[int], *, rows: list[int] | None = None) -> Path:
    """A DAgger loop folder as `pilotclone dagger` lays it out: one member per iteration."""
    root.mkdir()
    (root / "dagger.json").write_text("{}")
    for k, s in enumerate(seeds, start=1):
        save_checkpoint(_member(s), root / f"iter-{k}" / "train" / "checkpoints" / "best.pt")
    its = [0, *range(1, len(seeds) + 1)] if rows is None else rows
    (root / "summary.json").write_text(json.dumps([{"iteration": k} for k in its]))
    return root


def test_a_loops_iterations_fly_as_one(files: list[Path], tmp_path: Path) -> None:
    from pilotclone.policy.ensemble import loop_iterations

    loop = _loop(tmp_path / "loop", [4, 5, 6])
    assert [p.parts[-4] for p in loop_iterations(loop)] == ["iter-1", "iter-2", "iter-3"]
    r = runner.invoke(
        app, ["ensemble", str(loop), str(files[0]), "--iterations", "--out",
              str(tmp_path / "snap.pt"), "--json"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert strict_loads(r.stdout)["members"] == 4
    w = _windows(5)
    mean = np.mean([_act(_member(s), w) for s in (4, 5, 6, 1)], axis=0)
    np.testing.assert_allclose(_act(load_checkpoint(tmp_path / "snap.pt"), w), mean, atol=1e-6)
    # an iteration not yet in summary.json (an interrupted retraining) is not a member
    part = _loop(tmp_path / "part", [4, 5, 6], rows=[0, 1, 2])
    assert len(loop_iterations(part)) == 2


def test_iterations_of_what_is_not_a_complete_loop_are_refused(
    files: list[Path], tmp_path: Path
) -> None:
    from pilotclone.policy.ensemble import loop_iterations

    with pytest.raises(EnsembleError, match="not a DAgger loop folder"):
        loop_iterations(tmp_path)
    with pytest.raises(EnsembleError, match="needs at least one DAgger loop folder"):
        write_ensemble(files, tmp_path / "e.pt", iterations=True)
    empty = _loop(tmp_path / "empty", [], rows=[0])
    with pytest.raises(EnsembleError, match="no complete iteration"):
        loop_iterations(empty)
    gone = _loop(tmp_path / "gone", [4, 5])
    (gone / "iter-2" / "train" / "checkpoints" / "best.pt").unlink()
    with pytest.raises(EnsembleError, match=r"iteration 2 is listed in summary\.json but"):
        write_ensemble([gone], tmp_path / "e.pt", iterations=True)
    assert not (tmp_path / "e.pt").exists()
