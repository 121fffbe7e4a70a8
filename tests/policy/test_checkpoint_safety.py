"""Policy files cannot run code: safetensors weights, JSON metadata, pickles refused."""

from __future__ import annotations

import json
import os
import pickle
import shlex
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler
from pilotclone.policy import CheckpointError, CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.checkpoint import (
    PolicyCheckpoint,
    convert_legacy_checkpoint,
    load_checkpoint,
    read_blob,
    save_checkpoint,
)

CFG = PolicyConfig(window=6, hidden=8, pred_hidden=8)


def _ckpt(**kw) -> PolicyCheckpoint:
    torch.manual_seed(1)
    feats = feature_names(CFG.feature_set)
    model = CompositeLSTMAutoencoder(len(feats), CFG)
    rng = np.random.default_rng(0)
    low = rng.normal(size=len(feats))
    scaler = MinMaxScaler(low, low + rng.uniform(0.1, 3.0, size=len(feats)))
    return PolicyCheckpoint(CFG, feats, scaler, model.state_dict(), **kw)


def _meta(path: Path) -> dict:
    with safe_open(path, framework="pt") as f:
        return json.loads(f.metadata()["pilotclone"])


def _rewrite(
    src: Path,
    dst: Path,
    edit: Callable[[dict], object] = lambda m: None,
    tensors: Callable[[dict], object] = lambda t: None,
) -> Path:
    """Copy ``src`` to ``dst`` with its metadata JSON and tensors edited in place."""
    meta, ts = _meta(src), load_file(src)
    edit(meta)
    tensors(ts)
    save_file(ts, dst, metadata={"pilotclone": json.dumps(meta)})
    return dst


# --- a crafted pickle is refused and never run ---------------------------------------------


class _Payload:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {shlex.quote(str(self.marker))}",))


def _write_payload(path: Path, marker: Path, how: str) -> None:
    blob = {"kind": "pilotclone-policy", "schema_version": 1, "config": _Payload(marker)}
    if how == "torch.save":
        torch.save(blob, path)
    elif how == "torch.save-legacy":
        torch.save(blob, path, _use_new_zipfile_serialization=False)
    else:
        path.write_bytes(pickle.dumps(blob, protocol=int(how.removeprefix("pickle-"))))


@pytest.mark.filterwarnings("ignore:Detected pickle protocol:UserWarning")
@pytest.mark.parametrize("how", ["torch.save", "torch.save-legacy", "pickle-2", "pickle-5"])
def test_pickle_payload_is_refused_and_never_executed(tmp_path: Path, how: str) -> None:
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    best = run / "checkpoints" / "best.pt"
    _write_payload(best, marker, how)
    for target in (best, run):  # the file, and the run folder that means it
        with pytest.raises(CheckpointError) as e:
            load_checkpoint(target)
        msg = str(e.value)
        assert str(best) in msg and "pickled checkpoint" in msg and "Retrain" in msg
        assert "convert_legacy_checkpoint" in msg
        with pytest.raises(CheckpointError, match="pickled checkpoint"):
            read_blob(target)
    with pytest.raises(CheckpointError, match="not converted"):
        convert_legacy_checkpoint(best, tmp_path / "converted.pt")
    assert not marker.exists()
    assert not (tmp_path / "converted.pt").exists()
    # control: the payload is live — the loader this format replaced would have run it
    torch.load(best, weights_only=False) if how.startswith("torch") else pickle.loads(
        best.read_bytes()
    )
    assert marker.exists()


def test_pickled_policy_is_refused_by_the_cli(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from pilotclone.cli import app

    marker = tmp_path / "pwned"
    bad = tmp_path / "policy.pt"
    _write_payload(bad, marker, "torch.save")
    r = CliRunner().invoke(app, ["evaluate", "--policy", str(bad), "--speeds", "700",
                                 "--altitudes", "15000"])  # fmt: skip
    assert r.exit_code == 2 and "pickled checkpoint" in r.output
    assert not marker.exists()


# --- damaged metadata: a clear error naming the file and the problem ------------------------


def _drop(key: str) -> Callable[[dict], object]:
    return lambda m: m.pop(key)


def _set(key: str, value) -> Callable[[dict], object]:
    return lambda m: m.update({key: value})


META_CASES = {
    "kind": (_set("kind", "something-else"), "not a pilotclone policy checkpoint"),
    "format": (_drop("format_version"), "format version None, this pilotclone reads version 2"),
    "data schema": (_set("data_schema_version", -1), "trained on data schema version -1"),
    "no scaler": (_drop("scaler"), r"metadata lacks \['scaler'\]"),
    "no config": (_drop("config"), r"metadata lacks \['config'\]"),
    "features type": (_set("features", "vt alpha"), "'features' is a str, expected a list"),
    "feature names": (_set("features", [1, 2]), "'features' is not a list of names"),
    "scaler length": (
        lambda m: m["scaler"].update(low=m["scaler"]["low"][:-1]),
        "scaler 'low' is not a list of 18 numbers",
    ),
    "scaler values": (
        lambda m: m["scaler"].update(high=["x"] * 18),
        "scaler 'high' is not a list of 18 numbers",
    ),
    "context type": (_set("context", []), "'context' is a list, expected a dict"),
    "unknown option": (
        lambda m: m["config"].update(wingspan=30),
        r"config has options this pilotclone does not know: \['wingspan'\]",
    ),
    "invalid config": (lambda m: m["config"].update(window=0), "invalid config in checkpoint"),
    "bad feature set": (
        lambda m: m["config"].update(feature_set=["x"]),
        "this pilotclone's \\['x'\\] is unknown",
    ),
    "other features": (
        lambda m: m.update(features=[*m["features"][:-1], "mach"]),
        r"trained on features .*'mach'",
    ),
    "members type": (_set("members", 0), "'members' is 0, expected an integer >= 1"),
    "members vs weights": (_set("members", 2), "the weights do not fit the config"),
    "weights vs config": (
        lambda m: m["config"].update(hidden=9),
        "the weights do not fit the config",
    ),
    "listed weight missing": (
        lambda m: m["weights"].append("head.extra_bias"),
        r"lists weights the file lacks: \['head.extra_bias'\]",
    ),
    "dangling tensor reference": (
        lambda m: m["extra"].update(x={"__tensor__": "@extra/7"}),
        "refers to tensor '@extra/7', which the file lacks",
    ),
    "bad tensor reference": (
        lambda m: m["extra"].update(x={"__tensor__": "head.bias"}),
        "bad tensor reference 'head.bias'",
    ),
    "reserved extra": (
        lambda m: m["extra"].update(state_dict=1),
        r"extra uses reserved keys \['state_dict'\]",
    ),
}


@pytest.mark.parametrize("case", list(META_CASES))
def test_damaged_metadata_is_named(tmp_path: Path, case: str) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    edit, match = META_CASES[case]
    bad = _rewrite(good, tmp_path / "bad.pt", edit)
    with pytest.raises(CheckpointError, match=match) as e:
        load_checkpoint(bad)
    assert str(bad) in str(e.value)


def test_damaged_tensors_and_raw_metadata_are_named(tmp_path: Path) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    ts = load_file(good)
    cases = {
        "stray": (
            _rewrite(good, tmp_path / "stray.pt", tensors=lambda t: t.update(x=torch.ones(2))),
            r"tensors the metadata does not account for: \['x'\]",
        ),
        "no metadata": (tmp_path / "nometa.pt", "without pilotclone metadata"),
        "other metadata": (tmp_path / "other.pt", "without pilotclone metadata"),
        "corrupt json": (tmp_path / "json.pt", "pilotclone metadata is not valid JSON"),
        "json list": (tmp_path / "list.pt", "pilotclone metadata is not a JSON object"),
        "json too deep": (tmp_path / "deep.pt", "pilotclone metadata is not valid JSON"),
    }
    save_file(ts, cases["no metadata"][0])
    save_file(ts, cases["other metadata"][0], metadata={"format": "pt"})
    save_file(ts, cases["corrupt json"][0], metadata={"pilotclone": '{"kind": "pilotclone-'})
    save_file(ts, cases["json list"][0], metadata={"pilotclone": "[1, 2]"})
    save_file(ts, cases["json too deep"][0], metadata={"pilotclone": "[" * 100_000})
    for name, (path, match) in cases.items():
        with pytest.raises(CheckpointError, match=match) as e:
            load_checkpoint(path)
        assert str(path) in str(e.value), name


def test_truncated_files_are_refused(tmp_path: Path) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    data = good.read_bytes()
    header_end = 8 + int.from_bytes(data[:8], "little")
    for cut in (0, 3, 8, 40, header_end - 1, header_end, header_end + 5, len(data) - 1):
        bad = tmp_path / f"cut{cut}.pt"
        bad.write_bytes(data[:cut])
        with pytest.raises(CheckpointError, match="truncated or not a pilotclone") as e:
            load_checkpoint(bad)
        assert str(bad) in str(e.value)
    huge = tmp_path / "huge.pt"
    huge.write_bytes((2**40).to_bytes(8, "little") + data[8:])
    with pytest.raises(CheckpointError, match="truncated or not a pilotclone"):
        load_checkpoint(huge)
    load_checkpoint(good)


def test_bytes_after_the_checkpoint_are_called_damage_not_truncation(tmp_path: Path) -> None:
    good = save_checkpoint(_ckpt(), tmp_path / "good.pt")
    data = good.read_bytes()
    for extra in (b"x", b"\0" * 4096):
        bad = tmp_path / "appended.pt"
        bad.write_bytes(data + extra)
        with pytest.raises(CheckpointError) as e:
            load_checkpoint(bad)
        msg = str(e.value)
        assert msg.startswith(f"{bad}: damaged: {len(extra)} bytes after the {len(data)} its")
        assert "truncated" not in msg


# --- round trips ---------------------------------------------------------------------------


def test_round_trip_gives_identical_weights_and_forward(tmp_path: Path) -> None:
    context = {"aircraft": "f16", "xcg": 0.35, "sample_period_s": 0.02, "expert": None}
    training = {"epoch": 3, "ratios": (0.1, 1e-300, float("inf")), "ok": True, "ids": [1, 2]}
    ck = _ckpt(context=context, training=training, aircraft="f16")
    p = save_checkpoint(ck, tmp_path / "run" / "checkpoints" / "best.pt", {"best_epoch": 3})
    assert sorted(x.name for x in p.parent.iterdir()) == ["best.pt"]  # no temporary left
    back = load_checkpoint(tmp_path / "run")
    assert back.config == ck.config and back.features == ck.features
    assert back.context == context and back.training == training
    assert isinstance(back.training["ratios"], tuple)
    assert np.array_equal(back.scaler.low, ck.scaler.low)
    assert np.array_equal(back.scaler.high, ck.scaler.high)
    assert list(back.state_dict) == list(ck.state_dict)
    for k, v in ck.state_dict.items():
        assert back.state_dict[k].dtype == v.dtype and torch.equal(back.state_dict[k], v), k
    x = torch.rand(7, CFG.window, len(ck.features))
    with torch.inference_mode():
        y0, r0 = ck.build()(x)
        y1, r1 = back.build()(x)
    assert torch.equal(y0, y1) and torch.equal(r0, r1)
    assert read_blob(p)["best_epoch"] == 3
    # the weights are plain safetensors: any safetensors reader gets the state dict
    assert set(load_file(p)) == set(ck.state_dict)


def test_optimizer_and_rng_state_round_trip_exactly(tmp_path: Path) -> None:
    ck = _ckpt()
    model = ck.build().train()
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    x = torch.rand(4, CFG.window, len(ck.features))
    for _ in range(3):
        opt.zero_grad()
        model(x)[0].sum().backward()
        opt.step()
    gen = torch.Generator().manual_seed(5)
    torch.randperm(10, generator=gen)
    extra = {"optimizer": opt.state_dict(), "generator": gen.get_state(), "state": {"e": 3}}
    ck.state_dict = model.state_dict()
    p = save_checkpoint(ck, tmp_path / "last.pt", extra)
    blob = read_blob(p)
    m2 = CompositeLSTMAutoencoder(len(ck.features), CFG)
    m2.load_state_dict(blob["state_dict"])
    opt2 = torch.optim.Adam(m2.parameters(), lr=1.0)
    opt2.load_state_dict(blob["optimizer"])
    assert opt2.state_dict()["param_groups"] == opt.state_dict()["param_groups"]
    gen2 = torch.Generator()
    gen2.set_state(blob["generator"])
    assert torch.equal(torch.randperm(50, generator=gen), torch.randperm(50, generator=gen2))
    for m, o in ((model, opt), (m2, opt2)):  # one more step each: identical parameters
        o.zero_grad()
        m(x)[0].sum().backward()
        o.step()
    for (n, a), b in zip(model.named_parameters(), m2.parameters()):
        assert torch.equal(a, b), n
    assert blob["state"] == {"e": 3}


def test_save_refuses_what_it_cannot_store_and_leaves_the_old_file(tmp_path: Path) -> None:
    p = save_checkpoint(_ckpt(), tmp_path / "c.pt")
    before = p.read_bytes()
    with pytest.raises(TypeError, match="cannot store a object"):
        save_checkpoint(_ckpt(), p, {"x": object()})
    with pytest.raises(ValueError, match="reserved keys"):
        save_checkpoint(_ckpt(), p, {"config": {}})
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c.pt"]


# --- converting a trusted pickled checkpoint -----------------------------------------------


def _legacy(ck: PolicyCheckpoint, path: Path, **extra) -> Path:
    """A checkpoint as pilotclone wrote it before format 2 (``torch.save`` of a dict)."""
    from pilotclone.data.files import SCHEMA_VERSION

    blob = {
        "kind": "pilotclone-policy",
        "schema_version": 1,
        "data_schema_version": SCHEMA_VERSION,
        "config": ck.config.to_dict(),
        "features": list(ck.features),
        "scaler": ck.scaler.to_dict(),
        "state_dict": ck.state_dict,
        "aircraft": ck.aircraft,
        "training": {"epoch": 2},
        **extra,
    }
    torch.save(blob, path)
    return path


def test_legacy_checkpoint_is_refused_then_converted(tmp_path: Path) -> None:
    ck, rng = _ckpt(), torch.get_rng_state()
    old = _legacy(ck, tmp_path / "best.pt", best_epoch=2, torch_rng=rng)
    with pytest.raises(CheckpointError, match="pickled checkpoint") as e:
        load_checkpoint(old)
    assert str(old) in str(e.value)
    new = convert_legacy_checkpoint(old, tmp_path / "new.pt")
    back = load_checkpoint(new)
    assert back.config == ck.config and back.training == {"epoch": 2}
    for k, v in ck.state_dict.items():
        assert torch.equal(back.state_dict[k], v), k
    blob = read_blob(new)
    assert blob["best_epoch"] == 2 and torch.equal(blob["torch_rng"], rng)
    torch.save({"kind": "other"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not converted: not a pilotclone policy"):
        convert_legacy_checkpoint(tmp_path / "other.pt", tmp_path / "x.pt")
