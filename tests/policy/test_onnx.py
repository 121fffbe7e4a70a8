"""ONNX export and the onnxruntime pilot: parity with torch, the file's contents, bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper
from typer.testing import CliRunner

from pilotclone.aircraft import F16
from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyConfig, PolicyPilot
from pilotclone.policy.checkpoint import PolicyCheckpoint, save_checkpoint
from pilotclone.policy.loading import learned_pilot, load_policy
from pilotclone.policy.onnx import (
    INPUT_NAME,
    OUTPUT_NAME,
    PARITY_ATOL,
    OnnxPilot,
    OnnxPolicy,
    OnnxPolicyError,
    export_onnx,
    load_onnx_policy,
)
from pilotclone.policy.runtime import WindowedPilot
from pilotclone.sim.rollout import rollout
from pilotclone.strictjson import loads as strict_loads

CFG = PolicyConfig(feature_set="dcm24", window=10, hidden=12, pred_hidden=12)
WEIGHT_GAIN = 4.0
runner = CliRunner()


def _ckpt() -> PolicyCheckpoint:
    """A tiny randomly initialised network with a random (seeded) scaler; its weights are
    scaled up from PyTorch's initialisation, whose commands hardly depend on the window."""
    torch.manual_seed(3)
    feats = feature_names(CFG.feature_set)
    model = CompositeLSTMAutoencoder(len(feats), CFG)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(WEIGHT_GAIN)
    rng = np.random.default_rng(7)
    low = rng.normal(size=len(feats))
    scaler = MinMaxScaler(low, low + rng.uniform(0.5, 4.0, size=len(feats)))
    return PolicyCheckpoint(
        CFG, feats, scaler, model.state_dict(), context={"dt_s": 0.04, "grid": ("a", 1)}
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[PolicyCheckpoint, Path, Path]:
    """The checkpoint, its file and its ONNX export (exported once: the exporter takes
    seconds)."""
    d = tmp_path_factory.mktemp("onnx")
    ck = _ckpt()
    pt = save_checkpoint(ck, d / "policy.pt")
    res = export_onnx(ck, d / "policy.onnx")
    assert res.parity_max_abs_diff <= PARITY_ATOL
    flying = [v for k, v in ck.state_dict.items() if not k.startswith(("decoder", "recon"))]
    assert (
        res.n_parameters
        == sum(v.numel() for v in flying)
        < sum(v.numel() for v in ck.state_dict.values())
    )
    assert sorted(p.name for p in d.iterdir()) == ["policy.onnx", "policy.pt"]  # no temp left
    return ck, pt, Path(res.path)


def _torch(ck: PolicyCheckpoint, w: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return ck.build().act(torch.from_numpy(w)).numpy()


def test_file_records_scaling_signature_and_dynamic_batch(exported) -> None:
    ck, _, path = exported
    proto = onnx.load(path)
    onnx.checker.check_model(proto)
    assert proto.producer_name == "pilotclone"
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["pilotclone"])
    assert meta["kind"] == "pilotclone-onnx-policy" and meta["format_version"] == 1
    assert meta["features"] == list(feature_names("dcm24")) and meta["window"] == 10
    np.testing.assert_array_equal(meta["scaler"]["low"], ck.scaler.low)
    np.testing.assert_array_equal(meta["scaler"]["high"], ck.scaler.high)
    assert meta["control_limits"]["high"] == [1.0, 25.0, 21.5, 30.0]  # F-16 position limits
    (inp,) = proto.graph.input
    dims = [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim]
    assert inp.name == INPUT_NAME and isinstance(dims[0], str) and dims[1:] == [10, 24]
    assert [o.name for o in proto.graph.output] == [OUTPUT_NAME]
    # only the flying path: no decoder, no reconstruction head
    assert not [i.name for i in proto.graph.initializer if "decoder" in i.name or "recon" in i.name]
    pol = load_onnx_policy(path)
    assert pol.context == {"dt_s": 0.04, "grid": ("a", 1)} and pol.opset >= 17
    sess = pol.session(threads=1)
    for b in (1, 3, 64):
        (y,) = sess.run(None, {INPUT_NAME: np.zeros((b, 10, 24), np.float32)})
        assert y.shape == (b, 4)


@pytest.mark.parametrize("batch", [1, 5, 33])
def test_parity_on_random_windows(exported, batch: int) -> None:
    ck, _, path = exported
    rng = np.random.default_rng(batch)
    w = rng.uniform(-0.5, 1.5, size=(batch, 10, 24)).astype(np.float32)
    (got,) = load_onnx_policy(path).session(threads=1).run([OUTPUT_NAME], {INPUT_NAME: w})
    want = _torch(ck, w)
    assert np.abs(got - want).max() <= 1e-5
    # the commands differ between windows: the comparison is not between two constants
    assert batch == 1 or np.ptp(want, axis=0).min() > 1e-2


class _Lockstep:
    """Flies the torch pilot; the onnxruntime pilot sees the same observations every step.
    Records the largest difference of their normalised commands and checks their windows."""

    name = "policy"

    def __init__(self, a: WindowedPilot, b: WindowedPilot, limits) -> None:
        self.a, self.b, self.limits = a, b, limits
        self.worst, self.steps = 0.0, 0

    def reset(self, trims) -> None:
        self.a.reset(trims)
        self.b.reset(trims)

    def act(self, t, x, u):
        ua, ub = self.a.act(t, x, u), self.b.act(t, x, u)
        np.testing.assert_array_equal(self.a.windows, self.b.windows)  # one window logic
        d = np.abs(self.limits.normalise(ua) - self.limits.normalise(ub)).max()
        self.worst, self.steps = max(self.worst, float(d)), self.steps + 1
        return ua

    def __getattr__(self, name):  # reference_rates, phase, ...: the torch pilot's
        return getattr(self.a, name)


def test_parity_along_a_closed_loop_rollout(exported) -> None:
    ck, _, path = exported
    ac = F16()
    trims = ac.trim_batch([650.0, 800.0, 900.0], [12000.0, 15000.0, 19000.0])
    torch_pilot = PolicyPilot.for_aircraft(ck, ac, threads=1)
    onnx_pilot = OnnxPilot.for_aircraft(load_onnx_policy(path), ac, threads=1)
    assert (torch_pilot.backend, onnx_pilot.backend) == ("torch", "onnxruntime")
    twin = _Lockstep(torch_pilot, onnx_pilot, ac.control_limits)
    flown = rollout(ac, twin, trims, n_samples=150)
    assert twin.steps == 150 and twin.worst <= 1e-5
    # the random pilot moves the aircraft: the windows carried changing states
    assert np.ptp(flown.states[:, :, 6:9], axis=1).max() > 0.05
    # each backend flying on its own: the same commands along its own flight
    alone = {}
    for name, p in (("torch", torch_pilot), ("onnx", onnx_pilot)):
        alone[name] = rollout(ac, p, trims, n_samples=150)
    np.testing.assert_array_equal(alone["torch"].commands, flown.commands)
    cn = [ac.control_limits.normalise(alone[k].commands) for k in ("torch", "onnx")]
    assert np.abs(cn[0] - cn[1]).max() <= 1e-5


def test_load_policy_and_learned_pilot_pick_the_backend(exported) -> None:
    _, pt, path = exported
    ac = F16()
    assert isinstance(load_policy(path), OnnxPolicy)
    assert isinstance(load_policy(pt), PolicyCheckpoint)
    assert type(learned_pilot(load_policy(path), ac)) is OnnxPilot
    assert type(learned_pilot(load_policy(pt), ac)) is PolicyPilot
    with pytest.raises(TypeError, match="PolicyCheckpoint or an OnnxPolicy"):
        learned_pilot("policy.pt", ac)


def test_evaluate_flies_the_onnx_policy(exported, tmp_path: Path) -> None:
    _, pt, path = exported
    args = ["evaluate", "--speeds", "750", "--altitudes", "15000", "--json"]
    reps = {}
    for name, p in (("torch", pt), ("onnx", path)):
        r = runner.invoke(app, [*args, "--policy", str(p)])
        assert r.exit_code == 0, r.output
        reps[name] = strict_loads(r.output)
    assert reps["onnx"]["policy"] == str(path)
    g = {k: v["grids"]["custom"] for k, v in reps.items()}
    assert g["onnx"]["n_runs"] == g["torch"]["n_runs"] == 1
    assert g["onnx"]["success_rate"] == g["torch"]["success_rate"]
    a, b = (g[k]["runs"][0]["command_rmse_per_actuator"] for k in ("torch", "onnx"))
    np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-6)


# --- bad input -------------------------------------------------------------------------------


def _rewrite(src: Path, dst: Path, edit) -> Path:
    """Copy an exported model with its pilotclone metadata (or the whole model) edited."""
    proto = onnx.load(src)
    entry = next(p for p in proto.metadata_props if p.key == "pilotclone")
    meta = json.loads(entry.value)
    out = edit(meta, proto)
    entry.value = json.dumps(meta)
    onnx.save(out if out is not None else proto, dst)
    return dst


def _foreign_model(path: Path) -> Path:
    """A valid ONNX model that is not ours: y = a + b."""
    a = helper.make_tensor_value_info("a", TensorProto.FLOAT, [None, 3])
    b = helper.make_tensor_value_info("b", TensorProto.FLOAT, [None, 3])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [None, 3])
    graph = helper.make_graph([helper.make_node("Add", ["a", "b"], ["y"])], "add", [a, b], [y])
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    return path


def _rename_input(meta, proto):
    proto.graph.input[0].name = "x"
    for n in proto.graph.node:
        n.input[:] = ["x" if i == INPUT_NAME else i for i in n.input]


def _fix_batch(meta, proto):
    proto.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 1


def test_bad_onnx_files_are_named(exported, tmp_path: Path) -> None:
    _, pt, good = exported
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(bytes(range(256)) * 4)
    renamed = tmp_path / "ckpt.onnx"
    renamed.write_bytes(pt.read_bytes())
    cases = {
        "missing": (tmp_path / "none.onnx", "no such ONNX policy file"),
        "garbage": (garbage, "not an ONNX model"),
        "foreign": (_foreign_model(tmp_path / "add.onnx"), "without pilotclone metadata"),
        "checkpoint": (renamed, "a policy checkpoint (safetensors or pickle), not an ONNX"),
        "kind": (
            _rewrite(good, tmp_path / "k.onnx", lambda m, p: m.update(kind="other")),
            "not a pilotclone ONNX policy (metadata kind 'other')",
        ),
        "version": (
            _rewrite(good, tmp_path / "v.onnx", lambda m, p: m.update(format_version=99)),
            "ONNX policy format version 99, this pilotclone reads version 1",
        ),
        "schema": (
            _rewrite(good, tmp_path / "s.onnx", lambda m, p: m.update(data_schema_version=-1)),
            "trained on data schema version -1",
        ),
        "features": (
            _rewrite(
                good,
                tmp_path / "f.onnx",
                lambda m, p: m.update(features=[*m["features"][:-1], "mach"]),
            ),
            "'mach']; this pilotclone's 'dcm24' is [",
        ),
        "scaler": (
            _rewrite(good, tmp_path / "sc.onnx", lambda m, p: m["scaler"].update(low=[0.0])),
            "ONNX policy scaler 'low' is not a list of 24 numbers (one per feature)",
        ),
        "config": (
            _rewrite(good, tmp_path / "c.onnx", lambda m, p: m["config"].update(wings=2)),
            "config has options this pilotclone does not know: ['wings']",
        ),
        "input": (
            _rewrite(good, tmp_path / "i.onnx", _rename_input),
            "model inputs ['x'], expected one input 'windows' float32 (batch, 10, 24)",
        ),
        "batch": (
            _rewrite(good, tmp_path / "b.onnx", _fix_batch),
            "'windows' is float [1, 10, 24], the metadata says",
        ),
    }
    for case, (path, msg) in cases.items():
        with pytest.raises(OnnxPolicyError) as e:
            load_onnx_policy(path)
        assert msg in str(e.value), (case, str(e.value))
        assert str(path) in str(e.value)


def test_cli_bad_policy_files(exported, tmp_path: Path) -> None:
    _, pt, good = exported
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"\x00\x01not a model" * 9)
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    with safe_open(pt, framework="pt") as f:
        meta = json.loads(f.metadata()["pilotclone"])
    meta["format_version"] = 99
    unknown = tmp_path / "v99.pt"
    save_file(load_file(pt), unknown, metadata={"pilotclone": json.dumps(meta)})
    cases = [
        (["evaluate", "--policy", str(garbage)], "not an ONNX model"),
        (["evaluate", "--policy", str(unknown)], "checkpoint format version 99"),
        (["export", "--policy", str(unknown), "--onnx", str(tmp_path / "x.onnx")], "version 99"),
        (["export", "--policy", str(good), "--onnx", str(tmp_path / "y.onnx")], "already an ONNX"),
        (["export", "--policy", str(pt), "--onnx", str(tmp_path / "y.bin")], "ends in .onnx"),
    ]
    for args, msg in cases:
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert msg in r.output and "Traceback" not in r.output, (args, r.output)
    assert not (tmp_path / "x.onnx").exists() and not (tmp_path / "y.onnx").exists()
