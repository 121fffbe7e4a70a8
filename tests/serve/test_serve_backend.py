"""The server's default backend: a checkpoint is exported to ONNX at start (after the
export's parity check) and served on onnxruntime; its replies match torch's within the
export's parity tolerance along a closed-loop flight; torch stays available."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from serve_helpers import CLIENT

from pilotclone.aircraft import F16
from pilotclone.policy import PolicyCheckpoint, PolicyPilot
from pilotclone.serve import PilotServer, RemotePilot, ServerError, load_served_policy, policy_spec
from pilotclone.sim.rollout import rollout

N = 100  # 4 s of the tiny random policy: its commands move

onnx = pytest.importorskip("pilotclone.policy.onnx")
pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def default_policy(policy_file: Path) -> tuple[object, list[str]]:
    """The tiny policy as ``pilotclone serve`` loads it by default, and what it said."""
    said: list[str] = []
    return load_served_policy(policy_file, say=said.append), said


def test_the_default_backend_is_onnxruntime_after_the_exports_parity_check(
    default_policy, policy_file: Path
) -> None:
    policy, said = default_policy
    assert isinstance(policy, onnx.OnnxPolicy)
    assert said[0].startswith(f"exporting {policy_file} to ONNX for onnxruntime")
    assert said[1].startswith("exported: onnxruntime within")
    spec = policy_spec(policy, F16())
    assert "(dcm24, window 8, onnxruntime) on f16" in spec.description
    # torch stays available, stated
    assert isinstance(load_served_policy(policy_file, "torch"), PolicyCheckpoint)


def test_default_backend_replies_match_torch_within_the_parity_tolerance(
    default_policy, tiny_policy, trims
) -> None:
    policy, _ = default_policy
    ac = F16()
    local = rollout(ac, PolicyPilot.for_aircraft(tiny_policy, ac), trims[:1], n_samples=N)
    with PilotServer(policy_spec(policy, ac), port=0) as server:
        remote = RemotePilot.for_aircraft(ac, *server.address, **CLIENT)
        try:
            flown = rollout(ac, remote, trims[:1], n_samples=N)
        finally:
            remote.close()
        c = server.counters()
    assert c["steps"] == N and sum(v for k, v in c.items() if k.startswith("error_")) == 0
    assert np.ptp(local.commands[0, :, 1]) > 1e-3  # the commands move
    lim = ac.control_limits
    diff = np.abs(lim.normalise(flown.commands) - lim.normalise(local.commands)).max()
    assert diff <= onnx.PARITY_ATOL, diff


def test_without_onnxruntime_auto_serves_torch_and_onnxruntime_is_an_error(
    policy_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime fails
    said: list[str] = []
    assert isinstance(load_served_policy(policy_file, say=said.append), PolicyCheckpoint)
    assert said and "onnxruntime is not installed" in said[0] and "on torch" in said[0]
    with pytest.raises(ServerError, match="--backend onnxruntime needs onnx and onnxruntime"):
        load_served_policy(policy_file, "onnxruntime")


def test_auto_serves_a_stepped_network_on_torch(tmp_path: Path) -> None:
    """A network that runs one sample at a time (the tcn) is served on torch under auto,
    saying why; the thesis network (the module's other tests) goes to onnxruntime."""
    import torch

    from pilotclone.data.features import feature_names
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.policy import PolicyConfig
    from pilotclone.policy.checkpoint import save_checkpoint
    from pilotclone.policy.model import build_model

    torch.manual_seed(0)
    cfg = PolicyConfig(network="tcn", feature_set="dcm20", hidden=8, pred_hidden=8)
    names = feature_names("dcm20")
    ckpt = PolicyCheckpoint(
        cfg,
        names,
        MinMaxScaler(np.zeros(len(names)), np.ones(len(names))),
        build_model(len(names), cfg).state_dict(),
        aircraft="f16",
    )
    path = save_checkpoint(ckpt, tmp_path / "tcn.pt")
    said: list[str] = []
    served = load_served_policy(path, "auto", say=said.append)
    assert isinstance(served, PolicyCheckpoint)
    assert "serving" in said[-1] and "on torch" in said[-1] and "stepped" in said[-1]
