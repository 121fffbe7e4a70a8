"""A policy's flight context: written by behaviour cloning, checked by every command that
flies a policy (``evaluate``, ``fly``, ``serve``, ``dagger``), overridable, warned for old
files, and not a refusal reason for a robustness disturbance."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pilotclone.aircraft import F16
from pilotclone.cli import app
from pilotclone.learn.bc import train
from pilotclone.policy import PolicyConfig, load_checkpoint
from pilotclone.policy.checkpoint import PolicyCheckpoint, save_checkpoint
from pilotclone.policy.context import (
    FlightContextError,
    FlightContextWarning,
    check_policy_context,
    demos_context,
    same_aircraft,
)
from pilotclone.serve import load_served_policy

runner = CliRunner()
#: A tiny network, one epoch: it flies badly, which the checks do not care about.
TINY = PolicyConfig(window=8, hidden=8, pred_hidden=8, max_epochs=1, patience=5, batch_size=512)
#: One trim point of the thesis envelope (flying it takes seconds).
POINT = ["--speeds", "750", "--altitudes", "15000"]
F16_CONTEXT = {
    "aircraft": "f16",
    "xcg": 0.35,
    "sample_dt_s": 0.04,
    "control_mode": "surface",
    "control_units": ["0..1", "deg", "deg", "deg"],
    "expert": "ndi",
}


@pytest.fixture(scope="module")
def trained(small_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A behaviour-cloned policy (one epoch) of the F-16 demonstrations at xcg 0.35."""
    out = tmp_path_factory.mktemp("bc") / "train"
    train(small_demos, out, TINY, F16().control_limits)
    return out / "checkpoints" / "best.pt"


def _variant(ckpt: Path, tmp_path: Path, name: str, **context: object) -> Path:
    """``ckpt`` saved again with its context changed (``context={}``: none, an old file)."""
    ck = load_checkpoint(ckpt)
    ctx = {} if context.get("context") == {} else {**ck.context, **context}
    return save_checkpoint(replace(ck, context=ctx), tmp_path / f"{name}.pt")


def test_behaviour_cloning_records_the_demonstrations_context(
    trained: Path, small_demos: Path
) -> None:
    spec = json.loads((small_demos / "demos" / "manifest.json").read_text())["spec"]
    assert demos_context(spec) == F16_CONTEXT
    for name in ("best.pt", "last.pt"):  # every checkpoint the run saves
        ck = load_checkpoint(trained.parent / name)
        assert ck.context == F16_CONTEXT and ck.aircraft == "f16"
    assert check_policy_context(load_checkpoint(trained), F16()) == []  # its own: flies quietly


def test_evaluate_refuses_another_xcg_naming_it_and_flies_with_the_override(
    trained: Path,
) -> None:
    r = runner.invoke(app, ["evaluate", "--policy", str(trained), *POINT, "--xcg", "0.3"])
    assert r.exit_code == 2, r.output
    out = " ".join(r.output.split())
    assert "trained -> asked: xcg: 0.35 -> 0.3)" in out and "--allow-context-mismatch" in out
    with pytest.warns(FlightContextWarning, match=r"xcg: 0\.35 -> 0\.3"):
        r = runner.invoke(
            app,
            ["evaluate", "--policy", str(trained), *POINT, "--xcg", "0.3", "--json",
             "--allow-context-mismatch"],
        )  # fmt: skip
    assert r.exit_code == 0, r.output
    report = json.loads(r.output)
    assert report["context_differences"] == ["xcg: 0.35 -> 0.3"]
    assert report["grids"]["custom"]["n_runs"] == 1


def test_evaluate_refuses_a_policy_of_another_aircraft_naming_every_field(
    trained: Path, tmp_path: Path
) -> None:
    # a policy of JSBSim's F-16 (as transfer writes it) asked to fly the native one
    other = _variant(trained, tmp_path, "jsb", aircraft="jsbsim:f16:surface", xcg=None)
    r = runner.invoke(app, ["evaluate", "--policy", str(other), *POINT])
    assert r.exit_code == 2, r.output
    out = " ".join(r.output.split())
    assert "aircraft: 'jsbsim:f16:surface' -> 'f16'; xcg: None -> 0.35" in out
    assert str(other) in out and "--allow-context-mismatch" in out


@pytest.mark.jsbsim
def test_evaluate_refuses_the_native_policy_on_jsbsim(trained: Path) -> None:
    pytest.importorskip("jsbsim")
    r = runner.invoke(
        app, ["evaluate", "--policy", str(trained), *POINT, "--aircraft", "jsbsim:f16:surface"]
    )
    assert r.exit_code == 2, r.output
    assert "aircraft: 'f16' -> 'jsbsim:f16:surface'; xcg: 0.35 -> None" in " ".join(
        r.output.split()
    )


def test_an_old_checkpoint_without_a_context_flies_with_a_warning(
    trained: Path, tmp_path: Path
) -> None:
    old = _variant(trained, tmp_path, "old", context={})
    assert load_checkpoint(old).context == {}
    with pytest.warns(FlightContextWarning, match="records no flight context"):
        r = runner.invoke(app, ["evaluate", "--policy", str(old), *POINT, "--json"])
    assert r.exit_code == 0, r.output
    assert "context_differences" not in json.loads(r.output)


def test_a_cg_disturbance_is_not_a_context_change(trained: Path) -> None:
    """cg-aft flies the plant at xcg 0.38 on purpose; the policy is asked on the nominal
    aircraft (xcg 0.35), its own context: no refusal, no warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", FlightContextWarning)
        r = runner.invoke(
            app, ["evaluate", "--policy", str(trained), *POINT, "--disturbance", "cg-aft",
                  "--json"],
        )  # fmt: skip
    assert r.exit_code == 0, r.output
    report = json.loads(r.output)
    assert report["disturbance"]["names"] == ["cg-aft"] and "context_differences" not in report


def test_fly_refuses_another_sample_period(trained: Path, tmp_path: Path) -> None:
    fast = _variant(trained, tmp_path, "fast", sample_dt_s=0.02)
    r = runner.invoke(app, ["fly", "--policy", str(fast), "--duration", "0.2"])
    assert r.exit_code == 2, r.output
    assert "sample_dt_s: 0.02 -> 0.04" in " ".join(r.output.split())
    with pytest.warns(FlightContextWarning, match="sample_dt_s: 0.02 -> 0.04"):
        r = runner.invoke(
            app,
            ["fly", "--policy", str(fast), "--duration", "0.2", "--allow-context-mismatch"],
        )
    assert r.exit_code == 0, r.output


def test_serve_checks_the_context_before_any_export(trained: Path, tmp_path: Path) -> None:
    with pytest.raises(FlightContextError, match=r"xcg: 0\.35 -> 0\.3\b"):
        load_served_policy(trained, "auto", xcg=0.3)
    with pytest.raises(FlightContextError, match=r"a policy for 'f16', not for 'f99'"):
        load_served_policy(trained, "torch", aircraft="f99", xcg=0.35)
    with pytest.warns(FlightContextWarning, match=r"xcg: 0\.35 -> 0\.3\b"):
        ck = load_served_policy(trained, "torch", xcg=0.3, allow_context_mismatch=True)
    assert isinstance(ck, PolicyCheckpoint)
    r = runner.invoke(
        app, ["serve", "--policy", str(trained), "--backend", "torch", "--xcg", "0.3"]
    )
    assert r.exit_code == 2 and "xcg: 0.35 -> 0.3" in " ".join(r.output.split()), r.output
    # a JSBSim name's case and its default mode are the same aircraft
    assert same_aircraft("jsbsim:A4:surface", "jsbsim:a4:SURFACE")
    assert same_aircraft("jsbsim:f16:stick", "jsbsim:f16")
    assert not same_aircraft("f16", "jsbsim:f16")


def test_dagger_compares_the_expert_too(trained: Path, small_demos: Path, tmp_path: Path) -> None:
    """The loop labels with the NDI expert: a policy of INDI labels is refused there (and only
    there: evaluating it compares no expert)."""
    indi = _variant(trained, tmp_path, "indi", expert="indi")
    args = ["dagger", "--policy", str(indi), "--demos", str(small_demos), "--limit", "26"]
    r = runner.invoke(app, [*args, "--out", str(tmp_path / "d")])
    assert r.exit_code == 2, r.output
    assert "expert: 'indi' -> 'ndi'" in " ".join(r.output.split())
    assert not (tmp_path / "d").exists()  # refused before anything was written
    r = runner.invoke(app, [*args, "--out", str(tmp_path / "d"), "--xcg", "0.3"])
    assert "xcg: 0.35 -> 0.3; expert: 'indi' -> 'ndi'" in " ".join(r.output.split())
    assert check_policy_context(load_checkpoint(indi), F16()) == []  # flying: no expert
