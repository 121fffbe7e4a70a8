"""A tiny end-to-end run of the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from pilotclone.cli import app

runner = CliRunner()


def test_trim_json_has_the_published_trim() -> None:
    r = runner.invoke(
        app,
        [
            "trim",
            "--aircraft",
            "f16",
            "--speed",
            "502",
            "--altitude",
            "0",
            "--xcg",
            "0.35",
            "--json",
        ],
    )
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    for key in (
        "throttle",
        "elevator_deg",
        "aileron_deg",
        "rudder_deg",
        "alpha_rad",
        "beta_rad",
        "residual",
    ):
        assert key in d
    assert d["throttle"] == pytest.approx(0.1385, abs=5e-5)
    assert d["alpha_rad"] == pytest.approx(0.03691, abs=5e-6)


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--aircraft", "f99"], "unknown aircraft 'f99'; valid: f16"),
        (["--altitude", "60000"], "outside the engine data range 0..50000 ft"),
        (["--speed", "1500", "--altitude", "1000"], "outside the data range 0..1"),
    ],
)
def test_trim_bad_input(args: list[str], msg: str) -> None:
    r = runner.invoke(app, ["trim", *args])
    assert r.exit_code == 2
    assert msg in r.output


def test_simulate_writes_parquet_and_figure(tmp_path: Path) -> None:
    r = runner.invoke(
        app,
        [
            "simulate",
            "--out",
            str(tmp_path),
            "--speeds",
            "600,700",
            "--altitudes",
            "15000",
            "--input",
            "doublet",
            "--surface",
            "aileron",
            "--duration",
            "3",
        ],
    )
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(tmp_path / "trajectory.parquet")
    assert df["run_id"].nunique() == 2 and len(df) == 2 * 301
    assert df["aileron_deg"].abs().max() > 1.0
    assert (tmp_path / "states_controls.png").stat().st_size > 10_000


def test_simulate_bad_range_and_csv(tmp_path: Path) -> None:
    r = runner.invoke(app, ["simulate", "--out", str(tmp_path), "--speeds", "900:600:50"])
    assert r.exit_code == 2 and "start:stop:step" in r.output
    f = tmp_path / "c.csv"
    f.write_text("time_s,throttle,elevator_deg,aileron_deg,rudder_deg\n0,0.3,nope,0,0\n")
    r = runner.invoke(
        app, ["simulate", "--out", str(tmp_path / "o"), "--input", "csv", "--commands", str(f)]
    )
    assert r.exit_code == 2 and "line 2, column elevator_deg" in r.output
    assert not (tmp_path / "o" / "trajectory.parquet").exists()


def test_demos_plot_and_evaluate(tmp_path: Path) -> None:
    r = runner.invoke(
        app, ["demos", "--out", str(tmp_path), "--speeds", "650,850", "--altitudes", "12000"]
    )
    assert r.exit_code == 0, r.output
    assert "expert succeeded in 2/2 runs" in r.output
    assert len(pd.read_parquet(tmp_path / "demos" / "demos.parquet")) == 2 * 705
    r = runner.invoke(app, ["plot", "demos", str(tmp_path)])
    assert r.exit_code == 0, r.output
    for name in (
        "fig3_2_actuator_commands",
        "fig3_3_angular_rates",
        "fig3_4_split_s_commands",
        "trajectories_3d",
    ):
        assert (tmp_path / "figures" / f"{name}.png").stat().st_size > 10_000
    r = runner.invoke(
        app,
        [
            "evaluate",
            "--pilot",
            "expert",
            "--aircraft",
            "f16",
            "--speeds",
            "625,875",
            "--altitudes",
            "11000,19000",
            "--json",
            "--save",
            str(tmp_path / "ev"),
        ],
    )
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["success_rate"] == 1.0 and len(rep["runs"]) == 4
    assert rep["runs"][0]["criteria"]["max_load_factor_g"]["value"] <= 9.0
    assert (tmp_path / "ev" / "demos" / "demos.parquet").is_file()


def test_evaluate_expert_on_seeded_random_points() -> None:
    from pilotclone.sim.grids import resolve_points

    r = runner.invoke(app, ["evaluate", "--grid", "random:2:7", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    pts = resolve_points("random:2:7")
    flown = [(run["speed_fps"], run["altitude_ft"]) for run in rep["runs"]]
    assert flown == list(zip(pts.speeds_fps, pts.altitudes_ft, strict=True))
    assert rep["success_rate"] == 1.0


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--maneuver", "loop"], "unknown maneuver 'loop'; valid: split-s"),
        (["--mode", "repla"], "unknown mode 'repla'; valid: guided, replay"),
        (["--grid", "big"], "unknown grid 'big'; valid: thesis56, thesis147"),
    ],
)
def test_demos_bad_names(tmp_path: Path, args: list[str], msg: str) -> None:
    r = runner.invoke(app, ["demos", "--out", str(tmp_path), *args])
    assert r.exit_code == 2 and msg in r.output
    assert not (tmp_path / "demos").exists()


def test_demos_bad_rate_csv_names_line_and_column(tmp_path: Path) -> None:
    f = tmp_path / "rates.csv"
    f.write_text("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n0.04,1,x,0\n")
    r = runner.invoke(app, ["demos", "--out", str(tmp_path), "--mode", "replay", "--rates", str(f)])
    assert r.exit_code == 2 and "line 3, column q_dps" in r.output


def test_plot_demos_without_dataset(tmp_path: Path) -> None:
    r = runner.invoke(app, ["plot", "demos", str(tmp_path)])
    assert r.exit_code == 2 and "no complete demonstration dataset" in r.output


def test_train_option_defaults_are_the_policy_config_defaults() -> None:
    # the CLI spells its defaults out (so `pilotclone --help` needs no torch import); they must
    # not drift from PolicyConfig's
    import inspect

    from pilotclone.cli.train import train
    from pilotclone.policy import PolicyConfig

    cfg = PolicyConfig()
    params = inspect.signature(train).parameters
    names = {"features": "feature_set"}
    for opt in ("features", "window", "hidden", "pred_layers", "max_epochs", "patience",
                "batch_size", "lr", "seed", "include_failed"):  # fmt: skip
        assert params[opt].default == getattr(cfg, names.get(opt, opt)), opt


def test_evaluate_expert_prints_the_summary() -> None:
    import re

    r = runner.invoke(app, ["evaluate", "--speeds", "700", "--altitudes", "15000"])
    assert r.exit_code == 0, r.output
    # (rich's progress bar leaves an empty line when the output is not a terminal)
    head, run = r.output.strip("\n").splitlines()
    assert re.fullmatch(r"expert split-s \(guided\): success rate (0|100)% over 1 runs", head)
    assert re.fullmatch(r"  (ok  |FAIL)    700 ft/s   15000 ft(  failed: .+)?", run), run
