"""One bit flipped in a policy file's weights (a checkpoint, an exported ONNX model) is
refused on load, naming the file and that its content hash does not match; without the hash
(a file written before pilotclone recorded one) the same flip loads other weights, with a
warning that it cannot be checked."""

from __future__ import annotations

import json
import warnings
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
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.checkpoint import (
    CONTENT_HASH_KEY,
    CheckpointContentError,
    PolicyCheckpoint,
    UnsealedCheckpointWarning,
    load_checkpoint,
    read_blob,
    save_checkpoint,
)

CFG = PolicyConfig(window=6, hidden=8, pred_hidden=8)


def _ckpt() -> PolicyCheckpoint:
    torch.manual_seed(12)
    feats = feature_names(CFG.feature_set)
    model = CompositeLSTMAutoencoder(len(feats), CFG)
    rng = np.random.default_rng(12)
    low = rng.normal(size=len(feats))
    scaler = MinMaxScaler(low, low + rng.uniform(0.1, 3.0, size=len(feats)))
    return PolicyCheckpoint(CFG, feats, scaler, model.state_dict())


def _flip(src: Path, dst: Path, offset: int, bit: int = 3) -> Path:
    data = bytearray(src.read_bytes())
    data[offset] ^= 1 << bit
    dst.write_bytes(bytes(data))
    return dst


def _weights_start(path: Path) -> int:
    return 8 + int.from_bytes(path.read_bytes()[:8], "little")


def test_a_bit_flipped_in_the_middle_of_the_weights_is_refused(tmp_path: Path) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    start, end = _weights_start(good), good.stat().st_size
    bad = _flip(good, tmp_path / "bad.pt", (start + end) // 2)
    for load in (load_checkpoint, read_blob):
        with pytest.raises(CheckpointContentError) as e:
            load(bad)
        msg = str(e.value)
        assert msg.startswith(f"{bad}: its content hash does not match"), msg
        assert "changed or damaged after it was written" in msg
    # the good file loads, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_checkpoint(good)
    # the command line says it as one line, exit code 2
    r = CliRunner().invoke(
        app, ["evaluate", "--policy", str(bad), "--speeds", "700", "--altitudes", "12000"]
    )
    assert r.exit_code == 2, r.output
    assert "content hash does not match" in r.output and "Traceback" not in r.output


def test_every_seeded_flip_in_the_weights_or_the_metadata_is_refused(tmp_path: Path) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    start, end = _weights_start(good), good.stat().st_size
    rng = np.random.default_rng(1212)
    offsets = rng.integers(start, end, size=20)
    for k, off in enumerate(offsets):
        bad = _flip(good, tmp_path / f"w{k}.pt", int(off), int(rng.integers(0, 8)))
        with pytest.raises(CheckpointContentError, match="content hash does not match"):
            load_checkpoint(bad)
    # a digit of the scaler in the metadata JSON, one bit away from another digit
    raw = good.read_bytes()
    meta = json.loads(safe_open(good, framework="pt").metadata()["pilotclone"])
    digits = repr(meta["scaler"]["low"][0])
    at = raw.index(digits.encode()) + len(digits) - 1
    assert chr(raw[at]).isdigit()
    bad = _flip(good, tmp_path / "meta.pt", at, 0)  # '4' <-> '5', '2' <-> '3', ...
    with pytest.raises(CheckpointContentError, match="content hash does not match"):
        load_checkpoint(bad)


def test_a_checkpoint_without_the_hash_loads_with_a_warning_and_its_flip_goes_through(
    tmp_path: Path,
) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    meta = json.loads(safe_open(good, framework="pt").metadata()["pilotclone"])
    del meta[CONTENT_HASH_KEY]
    old = tmp_path / "old.pt"  # as pilotclone wrote it before it recorded the hash
    save_file(load_file(good), old, metadata={"pilotclone": json.dumps(meta)})
    with pytest.warns(UnsealedCheckpointWarning, match=f"{old}: a checkpoint without a content"):
        ck = load_checkpoint(old)
    ref = load_checkpoint(good).state_dict
    assert all(torch.equal(ck.state_dict[n], ref[n]) for n in ref)
    start, end = _weights_start(old), old.stat().st_size
    flipped = _flip(old, tmp_path / "oldbad.pt", (start + end) // 2, 6)
    with pytest.warns(UnsealedCheckpointWarning):
        ck = load_checkpoint(flipped)  # what the hash is for: other weights, undetected
    assert not all(torch.equal(ck.state_dict[n], ref[n]) for n in ref)
    # saving it again seals it
    resealed = save_checkpoint(load_checkpoint(good), tmp_path / "resealed.pt")
    assert CONTENT_HASH_KEY in read_blob(resealed)


# --- exported ONNX models -------------------------------------------------------------------


@pytest.fixture(scope="module")
def onnx_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("onnxruntime")
    from pilotclone.policy.onnx import export_onnx

    out = tmp_path_factory.mktemp("onnx") / "policy.onnx"
    export_onnx(_ckpt(), out)
    return out


def _largest_weight(path: Path) -> tuple[int, int]:
    """Where the largest initializer's raw bytes lie in the file: (start, length)."""
    import onnx

    proto = onnx.load_model_from_string(path.read_bytes())
    init = max(proto.graph.initializer, key=lambda t: len(t.raw_data))
    assert len(init.raw_data) >= 64, init.name
    at = path.read_bytes().index(init.raw_data)
    return at, len(init.raw_data)


def test_a_bit_flipped_in_an_exported_models_weights_is_refused(
    onnx_file: Path, tmp_path: Path
) -> None:
    from pilotclone.policy.onnx import OnnxPolicyError, load_onnx_policy

    with warnings.catch_warnings():
        warnings.simplefilter("error", UnsealedCheckpointWarning)
        load_onnx_policy(onnx_file)
    at, n = _largest_weight(onnx_file)
    bad = _flip(onnx_file, tmp_path / "bad.onnx", at + n // 2)
    with pytest.raises(OnnxPolicyError) as e:
        load_onnx_policy(bad)
    msg = str(e.value)
    assert msg.startswith(f"{bad}: its content hash does not match"), msg


def test_an_exported_model_without_the_hash_loads_with_a_warning(
    onnx_file: Path, tmp_path: Path
) -> None:
    import onnx

    from pilotclone.policy.onnx import METADATA_KEY, load_onnx_policy

    proto = onnx.load_model_from_string(onnx_file.read_bytes())
    entry = next(p for p in proto.metadata_props if p.key == METADATA_KEY)
    meta = json.loads(entry.value)
    del meta[CONTENT_HASH_KEY]
    entry.value = json.dumps(meta)
    old = tmp_path / "old.onnx"
    old.write_bytes(proto.SerializeToString())
    with pytest.warns(UnsealedCheckpointWarning, match=f"{old}: an ONNX policy without"):
        load_onnx_policy(old)
