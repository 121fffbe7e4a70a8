"""``pilotclone convert-checkpoint OLD NEW``: a trusted pickled policy file to the current
format; the loader's refusal of a pickled file names the command, and the named command runs."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.files import SCHEMA_VERSION
from pilotclone.data.windows import MinMaxScaler
from pilotclone.policy import CheckpointError, CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.checkpoint import FORMAT_VERSION, load_checkpoint

runner = CliRunner()
CFG = PolicyConfig(window=6, hidden=8, pred_hidden=8)


def _legacy(path: Path) -> dict[str, torch.Tensor]:
    """A checkpoint as pilotclone wrote it before format 2 (``torch.save`` of a dict)."""
    torch.manual_seed(2)
    feats = feature_names(CFG.feature_set)
    state = CompositeLSTMAutoencoder(len(feats), CFG).state_dict()
    low = np.zeros(len(feats))
    torch.save(
        {
            "kind": "pilotclone-policy",
            "schema_version": 1,
            "data_schema_version": SCHEMA_VERSION,
            "config": CFG.to_dict(),
            "features": list(feats),
            "scaler": MinMaxScaler(low, low + 1.0).to_dict(),
            "state_dict": state,
            "aircraft": "f16",
            "training": {"epoch": 3},
        },
        path,
    )
    return state


def test_the_refusal_names_the_command_and_the_command_converts(tmp_path: Path) -> None:
    old = tmp_path / "run dir" / "best.pt"  # a space: the suggested line must quote the path
    old.parent.mkdir()
    state = _legacy(old)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(old)
    m = re.search(r"`(pilotclone convert-checkpoint [^`]+)`", str(e.value))
    assert m, str(e.value)
    argv = shlex.split(m.group(1))
    assert argv[:3] == ["pilotclone", "convert-checkpoint", str(old)] and argv[3] == "NEW.pt"
    new = tmp_path / "new.pt"
    r = runner.invoke(app, [*argv[1:3], str(new)])
    assert r.exit_code == 0, r.output
    assert r.output == f"{old} -> {new} (checkpoint format {FORMAT_VERSION})\n"
    back = load_checkpoint(new)
    assert back.config == CFG and back.training == {"epoch": 3}
    for k, v in state.items():
        assert torch.equal(back.state_dict[k], v), k


def test_converting_what_is_not_a_pickled_checkpoint_is_one_line(tmp_path: Path) -> None:
    other = tmp_path / "other.pt"
    torch.save({"kind": "other"}, other)
    r = runner.invoke(app, ["convert-checkpoint", str(other), str(tmp_path / "x.pt")])
    assert r.exit_code == 2
    assert r.output == f"error: {other}: not converted: not a pilotclone policy checkpoint\n"
    assert not (tmp_path / "x.pt").exists()
    r = runner.invoke(app, ["convert-checkpoint", str(tmp_path / "missing.pt"), "x.pt"])
    assert r.exit_code == 2 and r.output.count("\n") == 1
    assert "not converted: not a readable pickled checkpoint" in r.output


def test_both_paths_are_required() -> None:
    r = runner.invoke(app, ["convert-checkpoint", "old.pt"])
    assert r.exit_code == 2 and "Missing argument" in r.output


def test_garbage_and_current_files_are_one_line_errors(tmp_path: Path) -> None:
    """A garbage file gave a KeyError traceback; a file already in the current format a
    multi-line torch message suggesting ``weights_only=False``."""
    import zipfile

    from pilotclone.policy import PolicyCheckpoint
    from pilotclone.policy.checkpoint import save_checkpoint

    junk = tmp_path / "junk.pt"
    junk.write_bytes(bytes(range(256)) * 4)
    zipped = tmp_path / "zipped.pt"
    with zipfile.ZipFile(zipped, "w") as z:
        z.writestr("archive/version", "3\n")
    feats = feature_names("thesis18")
    cfg = PolicyConfig(window=4, hidden=4, pred_hidden=4)
    torch.manual_seed(0)
    ck = PolicyCheckpoint(
        cfg,
        feats,
        MinMaxScaler(np.zeros(len(feats)), np.ones(len(feats))),
        CompositeLSTMAutoencoder(len(feats), cfg).state_dict(),
    )
    current = save_checkpoint(ck, tmp_path / "current.pt")
    for src, says in (
        (junk, "not a readable pickled checkpoint"),
        (zipped, "not a readable pickled checkpoint"),
        (current, "already a safetensors checkpoint (format 2); load it as it is"),
    ):
        r = runner.invoke(app, ["convert-checkpoint", str(src), str(tmp_path / "out.pt")])
        assert r.exit_code == 2, r.output
        assert r.output.startswith("error: ") and says in r.output
        assert r.output.count("\n") == 1 and "weights_only" not in r.output
        assert not (tmp_path / "out.pt").exists()
