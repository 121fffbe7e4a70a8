"""Behaviour cloning: loss goes down, resume is exact, failed runs are left out."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from pilotclone.aircraft import F16
from pilotclone.learn.bc import TrainingError, read_metrics, train
from pilotclone.policy import PolicyConfig, load_checkpoint
from pilotclone.policy.checkpoint import read_blob

CFG = PolicyConfig(window=10, hidden=16, pred_hidden=16, max_epochs=4, patience=10,
                   batch_size=128, lr=3e-3)  # fmt: skip


def test_training_lowers_validation_loss(small_demos: Path, tmp_path: Path) -> None:
    res = train(small_demos, tmp_path / "r", CFG, F16().control_limits)
    assert res.best_val_loss < 0.5 * res.initial_val_loss
    m = read_metrics(tmp_path / "r")
    assert [r["epoch"] for r in m] == [1, 2, 3, 4]
    assert set(m[0]["val_mse"]) == {"throttle", "elevator", "aileron", "rudder"}
    split = json.loads((tmp_path / "r" / "split.json").read_text())
    keys = {k: {tuple(r) for r in split[k]} for k in ("train", "validation", "test")}
    assert not keys["train"] & (keys["validation"] | keys["test"])
    assert load_checkpoint(tmp_path / "r").config == CFG  # the run folder means its best
    last = load_checkpoint(tmp_path / "r" / "checkpoints" / "last.pt")  # last.pt flies too
    assert last.training["epoch"] == 4
    for name in ("best.pt", "last.pt"):  # safetensors: an 8-byte header length, then JSON
        head = (tmp_path / "r" / "checkpoints" / name).read_bytes()[:9]
        assert head[8:9] == b"{" and int.from_bytes(head[:8], "little") < 1_000_000, name
    assert json.loads((tmp_path / "r" / "test_metrics.json").read_text())["mse"]["elevator"] > 0


def test_resume_ends_where_uninterrupted_run_ends(small_demos: Path, tmp_path: Path) -> None:
    lim = F16().control_limits
    train(small_demos, tmp_path / "a", CFG, lim)
    train(small_demos, tmp_path / "b", CFG, lim, stop_after_epochs=2)
    assert len(read_metrics(tmp_path / "b")) == 2
    train(small_demos, tmp_path / "b", CFG, lim, resume=True)
    a = read_blob(tmp_path / "a" / "checkpoints" / "last.pt")
    b = read_blob(tmp_path / "b" / "checkpoints" / "last.pt")
    assert a["train_state"] == b["train_state"]
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k
    for k in ("generator", "torch_rng"):
        assert a[k].dtype == torch.uint8 and torch.equal(a[k], b[k]), k
    sa, sb = a["optimizer"]["state"], b["optimizer"]["state"]
    assert sa.keys() == sb.keys() and all(isinstance(i, int) for i in sa)
    for i in sa:
        for k in sa[i]:
            assert torch.equal(sa[i][k], sb[i][k]), (i, k)
    assert read_metrics(tmp_path / "a") == [
        {**r, "seconds": m["seconds"]}
        for r, m in zip(read_metrics(tmp_path / "b"), read_metrics(tmp_path / "a"))
    ]


def test_resume_and_overwrite_are_guarded(small_demos: Path, tmp_path: Path) -> None:
    lim = F16().control_limits
    with pytest.raises(TrainingError, match="nothing to resume"):
        train(small_demos, tmp_path / "x", CFG, lim, resume=True)
    train(small_demos, tmp_path / "y", CFG, lim, stop_after_epochs=1)
    with pytest.raises(TrainingError, match="already holds a training run"):
        train(small_demos, tmp_path / "y", CFG, lim)
    with pytest.raises(TrainingError, match="different config"):
        train(small_demos, tmp_path / "y", PolicyConfig(window=10, hidden=8), lim, resume=True)


def test_failed_runs_are_left_out_and_counted(failing_demos: Path, tmp_path: Path) -> None:
    res = train(failing_demos, tmp_path / "f", CFG, F16().control_limits, stop_after_epochs=1)
    assert res.excluded_failed == 1
    split = json.loads((tmp_path / "f" / "split.json").read_text())
    assert split["excluded_failed"] == 1 and [-1, 3] not in split["train"] + split["validation"]


def test_a_score_chooses_best_pt_and_survives_resume(small_demos: Path, tmp_path: Path) -> None:
    """``score`` (the DAgger loop's closed-loop selection) keeps the highest-scoring epoch,
    not the lowest validation loss; an interrupted run resumes with the same choice."""
    lim = F16().control_limits

    # a score that prefers the second epoch, whatever the validation loss says
    def score(ck):
        return -abs(ck.training["epoch"] - 2)

    res = train(small_demos, tmp_path / "a", CFG, lim, score=score)
    assert res.best_epoch == 2
    assert load_checkpoint(tmp_path / "a").training["epoch"] == 2
    assert [m["score"] for m in read_metrics(tmp_path / "a")] == [-1, 0, -1, -2]
    train(small_demos, tmp_path / "b", CFG, lim, score=score, stop_after_epochs=3)
    res_b = train(small_demos, tmp_path / "b", CFG, lim, score=score, resume=True)
    assert res_b.best_epoch == 2 and load_checkpoint(tmp_path / "b").training["epoch"] == 2


def test_the_limit_weight_weighs_the_elevator_above_the_load_factor(small_demos: Path) -> None:
    """Only the elevator's targets whose newest sample flies above ``limit_weight_from_g``
    weigh more; the loss is then the weighted mean, the reported MSE the plain one."""
    import dataclasses

    import numpy as np

    from pilotclone.data.features import feature_names
    from pilotclone.data.windows import ACTUATORS, MinMaxScaler, load_runs
    from pilotclone.learn.bc import WindowSet, batch_errors, batch_loss, evaluate_windows
    from pilotclone.policy.model import CompositeLSTMAutoencoder

    cfg = dataclasses.replace(CFG, feature_set="dcm20", limit_weight=3.0, limit_weight_from_g=2.0)
    runs = load_runs(small_demos, "dcm20", F16().control_limits)
    an = runs.features[..., feature_names("dcm20").index("an_g")][runs.mask]
    above = an > 2.0
    assert 0 < above.sum() < above.size  # the pull-through is above 2 g, the rest below
    scaler = MinMaxScaler.fit(runs.features[runs.mask])
    ws = WindowSet.build(runs, scaler, cfg.window, cfg)
    w = ws.weights.numpy()
    e = ACTUATORS.index("elevator")
    np.testing.assert_array_equal(w[:, e], np.where(above, 4.0, 1.0))
    assert (np.delete(w, e, axis=1) == 1.0).all()
    assert WindowSet.build(runs, scaler, cfg.window).weights is None  # no config: none
    assert WindowSet.build(runs, scaler, cfg.window, CFG).weights is None  # weight 0: none

    torch.manual_seed(0)
    model = CompositeLSTMAutoencoder(runs.features.shape[-1], cfg)
    idx = torch.arange(len(ws))
    x, y = ws.batch(idx)
    loss, per_act, _ = batch_loss(model, ws, cfg, x, idx, None)
    _, recon, _ = batch_errors(model, ws, x, idx, None)
    with torch.no_grad():
        sq = ((model(x)[0] - y) ** 2).double().numpy()
    fit = sq.mean(axis=0)
    fit[e] = (w[:, e] * sq[:, e]).sum() / w[:, e].sum()
    loss, recon = float(loss.detach()), float(recon.detach())
    assert loss == pytest.approx(fit.mean() + cfg.recon_weight * recon, rel=1e-5)
    np.testing.assert_allclose(per_act.detach().numpy(), sq.mean(axis=0), rtol=1e-5)
    ev = evaluate_windows(model, ws, cfg)
    assert ev["loss"] == pytest.approx(loss, rel=1e-4)
    assert ev["mse"]["elevator"] == pytest.approx(sq[:, e].mean(), rel=1e-4)


def test_bad_limit_weights_are_refused() -> None:
    with pytest.raises(ValueError, match="limit_weight must be a finite number >= 0"):
        PolicyConfig(limit_weight=-1.0)
    with pytest.raises(ValueError, match="limit_weight must be a finite number >= 0"):
        PolicyConfig(limit_weight=float("nan"))
    with pytest.raises(ValueError, match=r"limit_weight_from_g must lie in \(1, 20\) g"):
        PolicyConfig(limit_weight_from_g=0.5)


def test_a_run_recorded_before_a_config_key_existed_resumes(small_demos: Path, tmp_path) -> None:
    """A run folder whose config.json lacks a key added since (here the limit weight) means
    that key's default: it resumes; another value of the key is another config."""
    import dataclasses

    lim = F16().control_limits
    out = tmp_path / "r"
    train(small_demos, out, CFG, lim, stop_after_epochs=1)
    meta = json.loads((out / "config.json").read_text())
    for k in ("limit_weight", "limit_weight_from_g"):
        del meta["config"][k]
    (out / "config.json").write_text(json.dumps(meta))
    with pytest.raises(TrainingError, match=r"different config \(limit_weight: 0.0 -> 2.0\)"):
        train(small_demos, out, dataclasses.replace(CFG, limit_weight=2.0), lim, resume=True)
    train(small_demos, out, CFG, lim, resume=True)
    assert len(read_metrics(out)) == CFG.max_epochs
