"""The composite LSTM autoencoder, its checkpoint and the step-wise runtime."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from pilotclone.aircraft import F16
from pilotclone.data.windows import MinMaxScaler, load_runs, split_runs
from pilotclone.learn.bc import WindowSet
from pilotclone.policy import (
    CheckpointError,
    CompositeLSTMAutoencoder,
    PolicyCheckpoint,
    PolicyConfig,
    PolicyPilot,
    load_checkpoint,
)
from pilotclone.policy.checkpoint import save_checkpoint

CFG = PolicyConfig(window=12, hidden=16, pred_hidden=16, max_epochs=2)


def _ckpt(runs, cfg: PolicyConfig = CFG) -> PolicyCheckpoint:
    torch.manual_seed(0)
    model = CompositeLSTMAutoencoder(runs.features.shape[-1], cfg)
    feats = __import__("pilotclone.data.features", fromlist=["x"]).feature_names(cfg.feature_set)
    return PolicyCheckpoint(cfg, feats, MinMaxScaler.fit(runs.features), model.state_dict())


def test_model_shapes_and_output_ranges() -> None:
    m = CompositeLSTMAutoencoder(18, CFG)
    x = torch.rand(5, 12, 18) * 10
    y, rec = m(x)
    assert y.shape == (5, 4) and rec.shape == (5, 12, 18)
    assert torch.all((y[:, 0] >= 0) & (y[:, 0] <= 1))
    assert torch.all(y[:, 1:].abs() <= 1)


def test_transfer_freezes_all_but_last_lstm_and_head() -> None:
    m = CompositeLSTMAutoencoder(18, CFG)
    keep = m.trainable_for_transfer()
    trainable = {n for n, p in m.named_parameters() if p.requires_grad}
    assert trainable == {n for n, p in m.named_parameters() if any(p is k for k in keep)}
    assert all(n.startswith(("predictor.1.", "head.")) for n in trainable)


@pytest.mark.parametrize("feature_set", ["thesis18", "invariant20"])
def test_runtime_equals_training_forward(small_demos: Path, feature_set: str) -> None:
    ac = F16()
    runs = load_runs(small_demos, feature_set, ac.control_limits)
    cfg = PolicyConfig(feature_set=feature_set, window=12, hidden=16, pred_hidden=16)
    ck = _ckpt(runs, cfg)
    model = ck.build()
    ws = WindowSet.build(runs, ck.scaler, cfg.window)
    n_t = runs.features.shape[1]
    import pyarrow.parquet as pq

    tab = pq.read_table(small_demos / "demos" / "demos.parquet").to_pandas()
    tab = tab.sort_values(["run_id", "time_s"])
    cols = ["vt_fps", "alpha_rad", "beta_rad", "phi_rad", "theta_rad", "psi_rad", "p_rps",
            "q_rps", "r_rps", "pn_ft", "pe_ft", "h_ft", "power_pct"]  # fmt: skip
    x = tab[cols].to_numpy().reshape(runs.n_runs, n_t, 13)
    u = tab[["throttle", "elevator_deg", "aileron_deg", "rudder_deg"]].to_numpy()
    u = u.reshape(runs.n_runs, n_t, 4)
    an = tab["an_g"].to_numpy().reshape(runs.n_runs, n_t)
    trims = ac.trim_batch(runs.speeds_fps.tolist(), runs.altitudes_ft.tolist())
    step = {"i": 0}
    pilot = PolicyPilot(ck, ac.control_limits, load_factor_fn=lambda: an[:, step["i"]])
    pilot.reset(trims)
    worst = 0.0
    for i in range(0, 300):
        step["i"] = i
        if i:
            pilot.observe(runs.time_s[i], x[:, i], u[:, i], an[:, i])
        live = pilot.forward_window()
        idx = torch.arange(runs.n_runs) * n_t + i
        xw, _ = ws.batch(idx)
        with torch.inference_mode():
            ref = model.act(xw).numpy()
        worst = max(worst, float(np.abs(live - ref).max()))
    assert worst < 1e-5


def _rewrite_meta(src: Path, dst: Path, edit) -> Path:
    """Copy the safetensors file ``src`` to ``dst`` with its pilotclone JSON edited in place."""
    from safetensors import safe_open
    from safetensors.torch import load_file, save_file

    with safe_open(src, framework="pt") as f:
        meta = json.loads(f.metadata()["pilotclone"])
    edit(meta)
    save_file(load_file(src), dst, metadata={"pilotclone": json.dumps(meta)})
    return dst


def test_checkpoint_round_trip_and_errors(small_demos: Path, tmp_path: Path) -> None:
    runs = load_runs(small_demos, "thesis18", F16().control_limits)
    ck = _ckpt(runs)
    p = save_checkpoint(ck, tmp_path / "c.pt")
    back = load_checkpoint(p)
    assert back.features == ck.features and back.config == ck.config
    # truncated
    bad = tmp_path / "trunc.pt"
    bad.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="truncated or not a pilotclone checkpoint"):
        load_checkpoint(bad)
    # other format version
    v99 = _rewrite_meta(p, tmp_path / "v99.pt", lambda m: m.update(format_version=99))
    with pytest.raises(CheckpointError, match="format version 99, this pilotclone reads version 2"):
        load_checkpoint(v99)
    # other features
    feat = _rewrite_meta(
        p, tmp_path / "feat.pt", lambda m: m.update(features=[*m["features"][:-1], "mach"])
    )
    with pytest.raises(CheckpointError, match=r"trained on features .*'mach'"):
        load_checkpoint(feat)
    with pytest.raises(CheckpointError, match="trained on feature set 'thesis18'"):
        load_checkpoint(p, feature_set="invariant20")
    with pytest.raises(CheckpointError, match=r"without checkpoints/best\.pt"):
        load_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_split_is_by_run_and_seeded() -> None:
    tr, va, te = split_runs(56, seed=3)
    assert (len(tr), len(va), len(te)) == (39, 14, 3)
    assert not (set(tr) & set(va)) and not (set(tr) & set(te)) and not (set(va) & set(te))
    assert sorted([*tr, *va, *te]) == list(range(56))
    assert np.array_equal(split_runs(56, seed=3)[0], tr)
    assert not np.array_equal(split_runs(56, seed=4)[0], tr)
    with pytest.raises(ValueError, match="at least 3 runs"):
        split_runs(2, seed=0)


def test_cli_train_and_evaluate_policy(small_demos: Path, tmp_path: Path) -> None:
    import json

    from typer.testing import CliRunner

    from pilotclone.cli import app

    runner = CliRunner()
    out = tmp_path / "train"
    r = runner.invoke(app, ["train", "--data", str(small_demos), "--out", str(out), "--window",
                            "10", "--hidden", "16", "--max-epochs", "2"])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "test-split MSE per actuator" in r.output
    assert (out / "figures" / "mse_per_actuator.png").stat().st_size > 10_000
    r = runner.invoke(app, ["evaluate", "--policy", str(out), "--speeds", "700", "--altitudes",
                            "15000", "--json", "--save", str(tmp_path / "ev")])  # fmt: skip
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    run = rep["grids"]["custom"]["runs"][0]
    for key in ("success", "position_rmse_ft", "euler_rmse_deg", "rate_rmse_dps",
                "command_rmse", "altitude_loss_difference_ft", "departure_time_s"):  # fmt: skip
        assert key in run
    assert rep["open_loop_test_mse"]["mse"]["elevator"] >= 0
    assert (tmp_path / "ev" / "figures" / "custom_trajectories_3d.png").is_file()
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 100)
    r = runner.invoke(app, ["evaluate", "--policy", str(bad), "--speeds", "700", "--altitudes",
                            "15000"])  # fmt: skip
    assert r.exit_code == 2 and "truncated or not a pilotclone checkpoint" in r.output
