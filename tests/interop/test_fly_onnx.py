"""``pilotclone fly --policy FILE.onnx``: an exported pilot flown in real time on onnxruntime,
with the torch checkpoint's commands within the export's parity tolerance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pilotclone import strictjson
from pilotclone.aircraft import F16
from pilotclone.bench.server import expert_flight, untrained_policy
from pilotclone.cli import app
from pilotclone.interop.realtime import fly_split_s
from pilotclone.policy import PolicyConfig
from pilotclone.policy.checkpoint import save_checkpoint

onnx = pytest.importorskip("pilotclone.policy.onnx")
pytest.importorskip("onnxruntime")

TINY = PolicyConfig(feature_set="dcm24", window=8, hidden=8, pred_hidden=8)


@pytest.fixture(scope="module")
def policy_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny seeded policy as a checkpoint and as its ONNX export."""
    d = tmp_path_factory.mktemp("fly_onnx")
    ck = untrained_policy(TINY, seed=5, flight=expert_flight(F16()))
    pt = save_checkpoint(ck, d / "tiny.pt")
    out = d / "tiny.onnx"
    onnx.export_onnx(ck, out)
    return pt, out


def test_an_exported_pilot_flies_in_real_time_on_the_cli(policy_files, tmp_path: Path) -> None:
    _, path = policy_files
    acmi = tmp_path / "onnx.acmi"
    args = ["fly", "--policy", str(path), "--realtime", "--duration", "1.0", "--json"]
    r = CliRunner().invoke(app, [*args, "--tacview", str(acmi)])
    assert r.exit_code == 0, r.output
    d = strictjson.loads(r.output)
    assert d["pilot"] == "policy" and d["realtime"] is True and d["n_samples"] == 26
    assert isinstance(d["deadline_misses"], int) and d["frames"] == 26
    assert d["wall_s"] >= 1.0  # paced to the wall clock: 25 sample periods of 0.04 s
    assert acmi.stat().st_size > 0


def test_the_exported_pilot_flies_the_checkpoints_commands_within_parity(policy_files) -> None:
    pt, path = policy_files
    a = fly_split_s(policy=pt, duration_s=2.0).trajectory
    b = fly_split_s(policy=path, duration_s=2.0).trajectory
    lim = F16().control_limits
    assert np.ptp(a.commands[0, :, 1]) > 1e-3  # the commands move
    diff = np.abs(lim.normalise(a.commands) - lim.normalise(b.commands)).max()
    assert diff <= onnx.PARITY_ATOL, diff
