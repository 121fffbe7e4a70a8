"""The causal temporal convolution network (``network = "tcn"``): its windows, its chunked
training, its step-wise runtime, its checkpoint and ONNX paths, and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pilotclone.aircraft import F16
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler, load_runs
from pilotclone.learn.bc import TrainingError, WindowSet, batch_errors, batches, train
from pilotclone.policy import (
    CheckpointError,
    PolicyCheckpoint,
    PolicyConfig,
    PolicyPilot,
    load_checkpoint,
)
from pilotclone.policy.checkpoint import save_checkpoint
from pilotclone.policy.model import CausalTCN, build_model, tcn_dilations

CFG = PolicyConfig(network="tcn", window=12, hidden=16, pred_hidden=16, max_epochs=2, chunk=8)


@pytest.mark.parametrize("window", [1, 2, 3, 12, 50, 64, 705])
def test_receptive_field_is_exactly_the_window(window: int) -> None:
    d = tcn_dilations(window)
    assert 1 + sum(d) == window
    # the output at the last sample depends on exactly the window's samples
    cfg = PolicyConfig(network="tcn", window=window, hidden=4, pred_hidden=4)
    m = CausalTCN(3, cfg)
    x = torch.rand(1, window + 5, 3, requires_grad=True)
    m.act(x).sum().backward()
    touched = (x.grad.abs().sum(dim=-1) > 0).squeeze(0)
    assert touched.tolist() == [False] * 5 + [True] * window


def test_sequence_equals_windows_one_by_one() -> None:
    torch.manual_seed(0)
    m = build_model(18, CFG)
    x = torch.rand(3, 40, 18)
    seq = m.sequence(x)
    one = torch.stack([m.act(x[:, j : j + 12]) for j in range(29)], dim=1)
    assert seq.shape == (3, 29, 4)
    assert torch.allclose(seq, one, atol=1e-6)
    assert torch.all((seq[..., 0] >= 0) & (seq[..., 0] <= 1)) and torch.all(seq[..., 1:].abs() <= 1)


@pytest.mark.parametrize(
    "sizes",
    [{}, {"pred_hidden": 96}, {"pred_hidden": 32, "pred_layers": 1}],
    ids=["default", "wider-head", "narrower-head"],
)
def test_stream_equals_the_windowed_forward(sizes) -> None:
    torch.manual_seed(1)
    m = build_model(20, PolicyConfig(network="tcn", feature_set="dcm20", **sizes))
    m.eval()
    x = torch.rand(4, 200, 20)
    st = m.stream(x[:, :50])
    worst = float((torch.from_numpy(st.commands()) - m.act(x[:, :50]).detach()).abs().max())
    for t in range(50, 200):
        st.push(x[:, t].numpy())
        ref = m.act(x[:, t - 49 : t + 1]).detach()
        worst = max(worst, float((torch.from_numpy(st.commands()) - ref).abs().max()))
    assert worst < 1e-5


def test_chunks_cover_every_target_window_once(small_demos: Path) -> None:
    runs = load_runs(small_demos, "thesis18", F16().control_limits)
    mask = runs.mask.copy()
    mask[:, ::3] = False  # a sparse aggregate: not every sample is a target
    runs = type(runs)(**{**runs.__dict__, "mask": mask})
    ws = WindowSet.build(runs, MinMaxScaler.fit(runs.features), CFG.window)
    model = build_model(runs.features.shape[-1], CFG)
    gen = torch.Generator().manual_seed(0)
    seen = []
    with torch.no_grad():
        for x, idx, tid in batches(model, ws, CFG, gen):
            assert idx is None and x.shape[1] == CFG.chunk + CFG.window - 1
            sq, _, got = batch_errors(model, ws, x, idx, tid)
            seen.append(got)
            # each chunk's outputs are the windows' own: the windowed forward of the same rows
            ref, _ = ws.batch(got[:5])
            pred = model.act(ref)
            assert torch.allclose(sq[:5], (pred - ws.targets[got[:5]]) ** 2, atol=1e-6)
    seen = torch.cat(seen)
    assert len(seen) == len(ws) == int(mask.sum())
    assert torch.equal(torch.sort(seen).values, torch.arange(len(ws)))


def test_train_records_the_network_and_flies(small_demos: Path, tmp_path: Path) -> None:
    ac = F16()
    res = train(small_demos, tmp_path / "run", CFG, ac.control_limits)
    assert res.epochs == 2
    ck = load_checkpoint(tmp_path / "run")
    assert ck.config.network == "tcn" and isinstance(ck.build(), CausalTCN)
    # the step-wise pilot equals the windowed forward of its own windows
    pilot = PolicyPilot.for_aircraft(ck, ac)
    trims = ac.trim_batch([700.0, 800.0], [15000.0, 15000.0])
    ac.reset(np.stack([t.state for t in trims]), np.stack([t.controls for t in trims]))
    pilot.reset(trims)
    model = ck.build()
    u = pilot.act(0.0, ac.state, np.stack([t.controls for t in trims]))
    for k in range(1, 60):
        ac.step(u, 0.04)
        u = pilot.act(0.04 * k, ac.state, ac.controls)
        with torch.inference_mode():
            ref = model.act(torch.from_numpy(pilot.windows)).numpy()
        got = pilot.forward_window()
        assert np.abs(got - ref).max() < 1e-5
    # a warm start of the other network is refused, naming both
    with pytest.raises(TrainingError, match="network 'tcn' vs 'lstm-ae'"):
        train(
            small_demos,
            tmp_path / "warm",
            PolicyConfig(window=12, hidden=16, pred_hidden=16, max_epochs=1),
            ac.control_limits,
            init=ck,
        )


def test_unknown_network_and_mismatched_weights(small_demos: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown network 'gru'; valid: lstm-ae, tcn"):
        PolicyConfig(network="gru")
    with pytest.raises(ValueError, match="chunk must be an integer >= 1"):
        PolicyConfig(network="tcn", chunk=0)
    feats = feature_names("thesis18")
    torch.manual_seed(0)
    lstm = build_model(len(feats), PolicyConfig(window=12, hidden=16, pred_hidden=16))
    scaler = MinMaxScaler(np.zeros(len(feats)), np.ones(len(feats)))
    # the weights of an LSTM autoencoder under a config that says tcn
    ck = PolicyCheckpoint(CFG, feats, scaler, lstm.state_dict())
    p = save_checkpoint(ck, tmp_path / "c.pt")
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(p)
    msg = str(e.value)
    assert "\n" not in msg
    assert "weights of network 'lstm-ae'" in msg and "config says 'tcn'" in msg


def test_onnx_export_of_the_tcn(tmp_path: Path) -> None:
    from pilotclone.policy.onnx import PARITY_ATOL, OnnxPilot, export_onnx, load_onnx_policy

    feats = feature_names("thesis18")
    torch.manual_seed(2)
    model = build_model(len(feats), CFG)
    ck = PolicyCheckpoint(
        CFG, feats, MinMaxScaler(np.zeros(len(feats)), np.ones(len(feats))), model.state_dict()
    )
    res = export_onnx(ck, tmp_path / "p.onnx")
    assert res.parity_max_abs_diff <= PARITY_ATOL
    pol = load_onnx_policy(tmp_path / "p.onnx")
    assert pol.config.network == "tcn"
    ac = F16()
    trims = ac.trim_batch([750.0], [15000.0])
    onnx_pilot = OnnxPilot.for_aircraft(pol, ac)
    torch_pilot = PolicyPilot.for_aircraft(ck, ac)
    ac.reset(np.stack([t.state for t in trims]), np.stack([t.controls for t in trims]))
    onnx_pilot.reset(trims)
    torch_pilot.reset(trims)
    u = torch_pilot.act(0.0, ac.state, np.stack([t.controls for t in trims]))
    for k in range(1, 40):
        ac.step(u, 0.04)
        u = torch_pilot.act(0.04 * k, ac.state, ac.controls)
        v = onnx_pilot.act(0.04 * k, ac.state, ac.controls)
        assert np.abs(u - v).max() < 1e-3


@pytest.mark.parametrize("network", ["lstm-ae", "tcn"])
def test_a_window_budget_draws_that_many_newest_first(small_demos: Path, network: str) -> None:
    runs = load_runs(small_demos, "thesis18", F16().control_limits)
    # the demonstrations and one "round" (the same runs again as round 0)
    again = type(runs)(**{**runs.__dict__, "rounds": np.zeros(runs.n_runs, dtype=np.int32)})
    both = type(runs).concat([runs, again])
    ws = WindowSet.build(both, MinMaxScaler.fit(both.features), 12)
    budget = len(ws) // 4
    cfg = PolicyConfig(
        network=network, window=12, hidden=8, pred_hidden=8, chunk=8, epoch_windows=budget,
        newest_weight=4.0,
    )  # fmt: skip
    model = build_model(both.features.shape[-1], cfg)
    drawn = []
    with torch.no_grad():
        for x, idx, tid in batches(model, ws, cfg, torch.Generator().manual_seed(0)):
            drawn.append(batch_errors(model, ws, x, idx, tid)[2])
    drawn = torch.cat(drawn)
    assert abs(len(drawn) - budget) <= 0.05 * budget
    assert len(torch.unique(drawn)) == len(drawn)  # without replacement
    newest = float((ws.rounds[drawn] == 0).float().mean())
    assert newest > 0.7  # 4:1 weights over equal halves: about 80 % from the newest round
    # without a generator (evaluation) every window, in order
    with torch.no_grad():
        every = torch.cat([batch_errors(model, ws, *b)[2] for b in batches(model, ws, cfg, None)])
    assert torch.equal(torch.sort(every).values, torch.arange(len(ws)))


def test_window_budget_errors() -> None:
    from pilotclone.learn.dagger import DaggerConfig, DaggerError

    for bad in (0, -5):
        with pytest.raises(ValueError, match=r"epoch_windows .* must be an integer >= 1"):
            PolicyConfig(epoch_windows=bad)
        with pytest.raises(DaggerError, match="window_budget must be an integer >= 1"):
            DaggerConfig(window_budget=bad)


def _untrained_checkpoint(path: Path) -> Path:
    """A ``tcn`` checkpoint of untrained weights and a unit scaler, saved at ``path``."""
    feats = feature_names("thesis18")
    ck = PolicyCheckpoint(
        CFG,
        feats,
        MinMaxScaler(np.zeros(len(feats)), np.ones(len(feats))),
        build_model(len(feats), CFG).state_dict(),
    )
    return save_checkpoint(ck, path)


@pytest.mark.parametrize("opset", [3, 17, 10_000])
def test_export_refuses_an_opset_it_cannot_write(tmp_path: Path, opset: int) -> None:
    """``export --opset 3`` printed the exporter's traceback, exited 0 and wrote opset 18."""
    from typer.testing import CliRunner

    from pilotclone.cli import app

    _untrained_checkpoint(tmp_path / "c.pt")
    r = CliRunner().invoke(
        app, ["export", "--policy", str(tmp_path / "c.pt"), "--onnx", str(tmp_path / "p.onnx"),
              "--opset", str(opset)],
    )  # fmt: skip
    assert r.exit_code == 2, r.output
    assert r.output.startswith(f"error: opset {opset} cannot be exported; valid: 18..")
    assert r.output.count("\n") == 1
    assert not (tmp_path / "p.onnx").exists()


def test_export_into_a_missing_folder_says_it_created_it(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from pilotclone.cli import app

    _untrained_checkpoint(tmp_path / "c.pt")
    target = tmp_path / "new" / "deeper" / "p.onnx"
    r = CliRunner().invoke(
        app, ["export", "--policy", str(tmp_path / "c.pt"), "--onnx", str(target)]
    )
    assert r.exit_code == 0, r.output
    assert r.output.startswith(f"created the folder {tmp_path / 'new'}\n")
    assert target.is_file()
    again = CliRunner().invoke(
        app, ["export", "--policy", str(tmp_path / "c.pt"), "--onnx", str(target)]
    )
    assert again.exit_code == 0 and "created the folder" not in again.output


def test_weight_averaging_resumes_where_it_stopped(small_demos: Path, tmp_path: Path) -> None:
    """With ``ema`` the kept weights are the average, and a resumed run ends where an
    uninterrupted one ends (the raw weights and the average both travel in last.pt)."""
    import dataclasses

    ac = F16()
    cfg = dataclasses.replace(CFG, max_epochs=3, ema=0.9)
    train(small_demos, tmp_path / "whole", cfg, ac.control_limits)
    train(small_demos, tmp_path / "cut", cfg, ac.control_limits, stop_after_epochs=1)
    train(small_demos, tmp_path / "cut", cfg, ac.control_limits, resume=True)
    a = load_checkpoint(tmp_path / "whole" / "checkpoints" / "last.pt").state_dict
    b = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt").state_dict
    assert all(torch.equal(a[k], b[k]) for k in a)
    # the average is not the raw weights
    plain = dataclasses.replace(cfg, ema=0.0)
    train(small_demos, tmp_path / "plain", plain, ac.control_limits)
    c = load_checkpoint(tmp_path / "plain" / "checkpoints" / "last.pt").state_dict
    assert not all(torch.equal(a[k], c[k]) for k in a)
    with pytest.raises(ValueError, match=r"ema must lie in \[0, 1\)"):
        PolicyConfig(ema=1.0)


def test_transfer_of_the_tcn_opens_its_last_block_and_head(small_demos: Path) -> None:
    from pilotclone.learn.transfer import fine_tune

    feats = feature_names("thesis18")
    torch.manual_seed(4)
    runs = load_runs(small_demos, "thesis18", F16().control_limits)
    src = PolicyCheckpoint(
        CFG, feats, MinMaxScaler.fit(runs.features), build_model(len(feats), CFG).state_dict()
    )
    res = fine_tune(src, runs, mode="transfer", lr=1e-3, epochs=2)
    last = len(tcn_dilations(CFG.window)) - 1
    dense = {f"dense.{i}.{w}" for i in range(CFG.pred_layers) for w in ("weight", "bias")}
    open_ = {f"convs.{last}.weight", f"convs.{last}.bias", f"mixes.{last}.weight",
             f"mixes.{last}.bias", "head.weight", "head.bias", *dense}  # fmt: skip
    assert set(res.trainable) == open_
    after = res.checkpoint.state_dict
    for k, before in src.state_dict.items():
        assert torch.equal(before, after[k]) == (k not in open_), k
