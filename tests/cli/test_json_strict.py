"""Every ``--json`` output of the command line is strict JSON: missing figures are ``null``.

Each command with a ``--json`` option is run for real and its output parsed with a strict
parser (``json.loads`` whose ``parse_constant`` raises on ``NaN``/``Infinity``). The quick
ones run in the default suite; the benchmarks that take minutes are marked slow. A command
that gains a ``--json`` option without an entry here fails
``test_every_json_command_is_covered``: add it to ``QUICK`` or ``SLOW``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from pilotclone.bench.policy import PolicyBenchResult
from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyCheckpoint, PolicyConfig
from pilotclone.policy.checkpoint import save_checkpoint
from pilotclone.strictjson import StrictJSONError, dumps, loads, to_strict

runner = CliRunner()
#: the commands run here, by their command-line path (``Path`` placeholders: see ``_args``)
QUICK = (
    "trim",
    "evaluate",
    "critical-error",
    "export",
    "bench realtime",
    "fly",
    "export-acmi",
    "bench envs",
    "bench jsbsim",
)
SLOW = (
    "bench sim",
    "bench demos",
    "bench policy",
    "bench dagger",
    "bench server",
    "bench transfer",
    "bench train",
)
#: run elsewhere: tests/executors/test_bench_executors.py (needs Ray, starts its own);
#: tests/learn/test_transfer.py (need JSBSim); tests/policy/test_ensemble.py;
#: tests/evaluate/test_sensitivity.py; each parsed strictly there
ELSEWHERE = ("bench executors", "transfer", "compare-models", "ensemble", "sensitivity")


def _strict(text: str):
    """The parsed output; a NaN or Infinity anywhere fails the test."""

    def refuse(name: str):
        raise AssertionError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _json_commands() -> set[str]:
    """Every command of the CLI with a ``--json`` option."""

    def walk(cmd, path: list[str]):
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                yield from walk(sub, [*path, name])
        elif any("--json" in p.opts for p in cmd.params):
            yield " ".join(path)

    return set(walk(typer.main.get_command(app), []))


def test_every_json_command_is_covered() -> None:
    assert _json_commands() == set(QUICK) | set(SLOW) | set(ELSEWHERE)


# --- the serialiser --------------------------------------------------------------------------


def test_missing_figures_become_null_and_numbers_stay() -> None:
    obj = {
        "nan": math.nan,
        "inf": np.float32(np.inf),
        "ninf": -math.inf,
        "x": np.float64(1.5),
        "n": np.int64(3),
        "ok": np.bool_(True),
        "arr": np.array([1.0, np.nan]),
        "tup": (1, float("nan")),
        "deep": [{"a": [math.inf]}],
    }
    text = dumps(obj)
    assert "NaN" not in text and "Infinity" not in text
    assert _strict(text) == {
        "nan": None,
        "inf": None,
        "ninf": None,
        "x": 1.5,
        "n": 3,
        "ok": True,
        "arr": [1.0, None],
        "tup": [1, None],
        "deep": [{"a": [None]}],
    }
    assert to_strict(0.1) == 0.1 and to_strict("NaN") == "NaN"  # a string stays a string
    with pytest.raises(StrictJSONError, match="the constant NaN"):
        loads('{"a": NaN}')
    with pytest.raises(StrictJSONError, match="the constant -Infinity"):
        loads("[-Infinity]")
    assert loads('{"a": null}') == {"a": None}


def test_bench_policy_without_training_prints_null() -> None:
    """``bench policy --policy CKPT`` trains nothing: its training figures are NaN in the
    result, null in the output (the case the issue names)."""
    r = PolicyBenchResult(0, math.nan, math.nan, False, 0.3, 0.4, 1.8, 2.8, 1.7, 1)
    with pytest.raises(ValueError, match="Out of range float values"):
        json.dumps(r.as_dict(), allow_nan=False)  # what printing it used to do, strictly
    d = _strict(dumps(r.as_dict()))
    assert d["train_seconds_per_epoch"] is None and d["train_seconds_total"] is None
    assert d["latency_b1_p99_ms"] == 0.4


# --- each command ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def policy_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny randomly initialised policy (thesis18 features), saved as a checkpoint."""
    cfg = PolicyConfig(window=8, hidden=8, pred_hidden=8, max_epochs=1)
    torch.manual_seed(5)
    feats = feature_names(cfg.feature_set)
    model = CompositeLSTMAutoencoder(len(feats), cfg)
    rng = np.random.default_rng(5)
    low = rng.normal(size=len(feats))
    scaler = MinMaxScaler(low, low + rng.uniform(0.5, 3.0, size=len(feats)))
    ck = PolicyCheckpoint(cfg, feats, scaler, model.state_dict())
    return save_checkpoint(ck, tmp_path_factory.mktemp("strict") / "policy.pt")


def _run(args: list[str]):
    r = runner.invoke(app, [*args, "--json"])
    assert r.exit_code == 0, (args, r.output)
    return _strict(r.stdout)


def test_trim_evaluate_fly_acmi_and_critical_error(policy_file: Path, tmp_path: Path) -> None:
    pt = ["--speeds", "750", "--altitudes", "15000"]
    assert _run(["trim", "--speed", "502"])["throttle"] > 0
    expert = _run(["evaluate", "--pilot", "expert", *pt])
    assert len(expert["runs"]) == 1 and expert["success_rate"] == 1.0
    # a random policy departs: its report has figures that are missing (null), not NaN
    ev = tmp_path / "ev"
    pol = _run(["evaluate", "--policy", str(policy_file), *pt, "--save", str(ev)])
    run = pol["grids"]["custom"]["runs"][0]
    assert run["success"] is False
    files = [str(ev / "custom_policy.parquet"), str(ev / "custom_expert.parquet")]
    acmi = _run(["export-acmi", *files, "--out", str(tmp_path / "ev.acmi")])
    assert len(acmi["tracks"]) == 2
    assert _run(["fly", "--pilot", "expert", "--duration", "2"])["n_samples"] > 0
    ce = _run(["critical-error", "--out", str(tmp_path / "ce"), *pt, "--iterations", "1"])
    assert "per_phase" in ce and (tmp_path / "ce" / "critical_error.json").is_file()


def test_export_bench_realtime_and_envs(policy_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.onnx"
    d = _run(["export", "--policy", str(policy_file), "--onnx", str(out)])
    assert d["path"] == str(out) and out.is_file() and d["parity_max_abs_diff"] <= 1e-5
    onnx_eval = _run(["evaluate", "--policy", str(out), "--speeds", "750", "--altitudes", "15000"])
    assert onnx_eval["grids"]["custom"]["n_runs"] == 1
    b = _run(["bench", "realtime", "--policy", str(policy_file), "--steps", "20"])
    for backend in ("torch", "onnxruntime"):
        for what in ("step", "forward", "step_cpu"):
            p50, p99, mx = (b[f"{backend}_{what}_{k}_ms"] for k in ("p50", "p99", "max"))
            assert 0 < p50 <= p99 <= mx
    assert b["faster"] in ("torch", "onnxruntime") and b["steps"] == 20
    envs = ["--num-envs", "4", "--sync-steps", "2", "--vector-steps", "3"]
    assert _run(["bench", "envs", *envs])["num_envs"] == 4
    js = _run(["bench", "jsbsim", "--steps", "200"])
    assert js["model"] == "jsbsim:f16" and all(c["adapter_steps_per_s"] > 0 for c in js["cases"])


@pytest.mark.slow
def test_benchmarks(policy_file: Path, small_demos: Path) -> None:
    assert _run(["bench", "sim"])["batch"] == 1024
    assert _run(["bench", "demos"])["runs"] == 56
    p = _run(["bench", "policy", "--policy", str(policy_file)])
    assert p["train_seconds_total"] is None and p["latency_b1_p99_ms"] > 0
    dg = _run(["bench", "dagger", "--policy", str(policy_file), "--demos", str(small_demos)])
    assert dg["runs"] == 56
    assert _run(["bench", "server", "--policy", str(policy_file), "--seconds", "1"])
    tr = _run(["bench", "train", "--data", str(small_demos), "--batches", "2"])
    assert {r["network"] for r in tr["rows"]} == {"lstm-ae", "tcn", "tcn 8/1024"}
    assert all(r["windows_per_s"] > 0 for r in tr["rows"])
    pytest.importorskip("jsbsim")
    assert _run(["bench", "transfer", "--policy", str(policy_file), "--demos", "1"])
