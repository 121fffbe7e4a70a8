"""Input-gradient sensitivities of a learned pilot (``pilotclone sensitivity``): exact against
finite differences, mapped to the right feature names, and refused on the wrong runs."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pilotclone.aircraft import F16
from pilotclone.analysis.sensitivity import COMMANDS, SensitivityError, input_sensitivity
from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler, load_runs, padded
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.checkpoint import PolicyCheckpoint, save_checkpoint
from pilotclone.policy.ensemble import combine
from pilotclone.strictjson import loads as strict_loads

CFG = PolicyConfig(feature_set="dcm20", window=6, hidden=8, pred_hidden=8)
FEATS = feature_names("dcm20")
CONTEXT = {"aircraft": "f16", "xcg": 0.35, "sample_dt_s": 0.04, "expert": "ndi"}
runner = CliRunner()


@pytest.fixture(scope="module")
def runs(small_demos: Path):
    return load_runs(small_demos, "dcm20", F16().control_limits)


def _policy(runs, seed: int = 0, only: int | None = None) -> PolicyCheckpoint:
    """A random network scaled on ``runs``; with ``only``, its encoder reads feature ``only``
    alone (every other input column of the first LSTM zeroed)."""
    torch.manual_seed(seed)
    model = CompositeLSTMAutoencoder(len(FEATS), replace(CFG, seed=seed))
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(3.0)
        if only is not None:
            w = model.encoder.weight_ih_l0
            keep = w[:, only].clone()
            w.zero_()
            w[:, only] = keep
    scaler = MinMaxScaler.fit(runs.features)
    return PolicyCheckpoint(
        replace(CFG, seed=seed), FEATS, scaler, model.state_dict(), context=dict(CONTEXT)
    )


def test_newest_sample_sensitivity_equals_finite_differences(runs) -> None:
    ckpt = _policy(runs)
    one = runs.subset(np.array([3]))
    t = 200  # one window, mid-flight
    one = replace(one, features=one.features[:, : t + 1], time_s=one.time_s[: t + 1],
                  targets=one.targets[:, : t + 1], mask=one.mask[:, : t + 1])  # fmt: skip
    sens = input_sensitivity(ckpt, one, samples=1, skip_s=float(one.time_s[t]))
    assert sens.windows == 1 and sens.runs == 1
    x = padded(ckpt.scaler.transform(one.features), CFG.window)[0, -CFG.window :]
    model = ckpt.build().double()
    h = 1e-6
    for f in range(len(FEATS)):
        xp, xm = x.copy(), x.copy()
        xp[-1, f] += h
        xm[-1, f] -= h
        with torch.no_grad():
            d = model.act(torch.from_numpy(xp[None])) - model.act(torch.from_numpy(xm[None]))
        fd = np.abs(d.numpy()[0] / (2 * h))
        np.testing.assert_allclose(sens.newest[:, f], fd, rtol=1e-3, atol=1e-6)
    assert (sens.window_sum >= sens.newest - 1e-12).all()  # the newest sample is one term


def test_a_pilot_reading_one_feature_is_sensitive_to_that_feature_alone(runs) -> None:
    j = FEATS.index("p_rps")
    sens = input_sensitivity(_policy(runs, only=j), runs, samples=300, seed=1)
    for c in COMMANDS:
        top = sens.ranking(c)
        assert top[0][0] == "p_rps" and top[0][1] > 0.0
        assert all(w == 0.0 for _, w, _ in top[1:])
        assert sens.rank_of(c, "p_rps") == 1
    assert sens.windows == 300 and sens.runs == runs.n_runs


def test_an_ensembles_sensitivity_is_at_most_its_members_mean(runs) -> None:
    members = [_policy(runs, seed=s) for s in (1, 2, 3)]
    ens = combine(members)
    kw = {"samples": 200, "seed": 4}
    e = input_sensitivity(ens, runs, **kw)
    m = np.mean([input_sensitivity(p, runs, **kw).window_sum for p in members], axis=0)
    assert (e.window_sum <= m + 1e-6).all() and (e.window_sum < m - 1e-6).any()


def test_the_draw_is_seeded(runs) -> None:
    p = _policy(runs)
    a, b = (input_sensitivity(p, runs, samples=100, seed=5) for _ in range(2))
    np.testing.assert_array_equal(a.window_sum, b.window_sum)
    c = input_sensitivity(p, runs, samples=100, seed=6)
    assert not np.array_equal(a.window_sum, c.window_sum)


def test_bad_input_is_named(small_demos: Path, runs) -> None:
    p = _policy(runs)
    other = load_runs(small_demos, "thesis18", F16().control_limits)
    with pytest.raises(SensitivityError, match="the runs have features 'thesis18', the policy"):
        input_sensitivity(p, other)
    with pytest.raises(SensitivityError, match=r"no sample at t >= 1000\.0 s"):
        input_sensitivity(p, runs, skip_s=1000.0)
    with pytest.raises(SensitivityError, match="samples and batch must be >= 1"):
        input_sensitivity(p, runs, samples=0)
    sens = input_sensitivity(p, runs, samples=10)
    with pytest.raises(SensitivityError, match="unknown command 'flaps'; valid: throttle"):
        sens.ranking("flaps")
    with pytest.raises(SensitivityError, match="'elevator' is not an input of this dcm20"):
        sens.rank_of("aileron", "elevator")


def test_the_command_prints_strict_json_and_refuses_bad_options(
    tmp_path: Path, small_demos: Path, runs
) -> None:
    ck = save_checkpoint(_policy(runs), tmp_path / "p.pt")
    args = ["sensitivity", "--policy", str(ck), "--data", str(small_demos), "--samples", "50"]
    r = runner.invoke(app, [*args, "--top", "3", "--json"])
    assert r.exit_code == 0, r.output
    rep = strict_loads(r.output)
    assert rep["windows"] == 50 and rep["feature_set"] == "dcm20"
    assert list(rep["commands"]) == list(COMMANDS)
    assert all(len(v) == 3 for v in rep["commands"].values())
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "elevator" in r.output and "summed over the window" in r.output
    r = runner.invoke(app, [*args, "--top", "0"])
    assert r.exit_code == 2 and "--top must be >= 1, got 0" in r.output
