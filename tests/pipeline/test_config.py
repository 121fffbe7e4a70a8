"""The pipeline's configuration: profiles, TOML round trip, and every kind of bad input named
with what is valid, through the library and through ``pilotclone run`` (which then writes
nothing)."""

from __future__ import annotations

import re
import tomllib
from dataclasses import fields, replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.pipeline.config import (
    SECTIONS,
    ConfigError,
    PipelineConfig,
    from_dict,
    key_table,
    load_config,
    parse_override,
    to_toml,
)
from pilotclone.pipeline.runner import PipelineError, check_run_folder
from pilotclone.pipeline.stages import STAGES

DOCS = Path(__file__).parents[2] / "docs" / "pipeline.md"


def test_quick_is_the_default_loop() -> None:
    """docs/results.md "The default loop": the tcn profile's loop (the 8-g expert's thesis56
    demonstrations, the causal convolution on dcm20, four limit+dart iterations with
    averaged weights at the 26-deg/s gate, 200,000 windows a retraining epoch with the newest
    round's weighing twice) with the critical error from 600/750/900 x
    10,000/15,000/20,000 ft, two worker processes, the light robustness table."""
    c, t = load_config("quick"), load_config("tcn")
    assert c.demos == replace(t.demos, workers=2) and c.train == t.train
    assert (c.train.network, c.train.features) == ("tcn", "dcm20")
    assert c.critical == replace(t.critical, grid="600,750,900@10000,15000,20000", workers=2)
    assert c.dagger == t.dagger
    assert (c.dagger.method, c.dagger.iterations, c.dagger.limit_dps) == ("limit+dart", 4, 26.0)
    assert (c.dagger.window_budget, c.dagger.newest_weight) == (200_000, 2.0)
    assert c.evaluate.grids == ("thesis56", "heldout72") and c.baselines.methods == ()
    assert c.ensemble.members == 1  # a single network


def test_thesis_profile_is_the_thesis_setup() -> None:
    from pilotclone.pipeline.config import grid_points_of
    from pilotclone.sim.rollout import N_SAMPLES

    c = load_config("thesis")
    assert len(grid_points_of(c.demos.grid).speeds_fps) == 56 and N_SAMPLES == 705
    assert (c.train.window, c.dagger.iterations) == (50, 3)
    assert c.baselines.methods == ("dagger", "dart")


def test_ensemble_profile_is_the_measured_ensemble() -> None:
    # README "Ensembles of loops": five offset loops of the thesis' setup, seeds 0-4
    c, t = load_config("ensemble"), load_config("thesis")
    assert (c.ensemble.members, c.dagger.offsets) == (5, 1)
    assert (c.train, c.demos, c.critical) == (t.train, t.demos, t.critical)
    assert c.dagger == replace(t.dagger, offsets=1)
    assert "ensemble" in c.robustness.pilots and c.baselines.methods == ()


def test_dart_profile_is_the_measured_dart_loop() -> None:
    # README "DART with two offset starts": the thesis' setup, the loop DART with offsets 2
    c, t = load_config("dart"), load_config("thesis")
    assert (c.train, c.demos, c.critical) == (t.train, t.demos, t.critical)
    assert c.dagger == replace(t.dagger, method="dart", offsets=2)
    assert c.ensemble.members == 1 and c.baselines.methods == ()


def test_limit_dart_profile_is_the_measured_loop() -> None:
    # README "Limit-DAgger and DART on an 8-g expert": the thesis' setup on the 8-g expert's
    # demonstrations, the loop limit+dart with offsets 2 at the 26-deg/s gate
    c, t = load_config("limit-dart"), load_config("thesis")
    assert (c.train, c.critical) == (t.train, t.critical)
    assert c.demos == replace(t.demos, expert="ndi:max-g=8")
    assert c.dagger == replace(t.dagger, method="limit+dart", offsets=2, limit_dps=26.0)
    assert c.ensemble.members == 1 and c.baselines.methods == ()


def test_tcn_profile_is_the_measured_loop() -> None:
    # docs/results.md "Networks": the limit-dart loop with the causal convolution (chunks of
    # 8, 1,024 windows a batch), averaged weights in its retrainings and a window budget
    c, ld = load_config("tcn"), load_config("limit-dart")
    assert c.demos == ld.demos and c.critical == ld.critical
    assert c.train == replace(ld.train, network="tcn", chunk=8, batch_size=1024, max_epochs=60,
                              patience=10)  # fmt: skip
    assert c.dagger == replace(
        ld.dagger, ema=0.995, iterations=4, window_budget=200_000, newest_weight=2.0
    )


def test_robust_profile_is_the_measured_loop() -> None:
    # README "Rounds in turbulence: the robust pilot": the limit-dart loop on the 7.5-g INDI
    # expert with its rounds in moderate turbulence, two iterations, three members as one
    c, ld = load_config("robust"), load_config("limit-dart")
    assert c.demos == replace(ld.demos, expert="indi:max-g=7.5")
    assert (c.train, c.critical, c.transfer) == (ld.train, ld.critical, ld.transfer)
    assert c.dagger == replace(ld.dagger, turbulence="turbulence-moderate", iterations=2)
    assert c.ensemble.members == 3 and c.robustness.pilots == ("ensemble", "dagger")
    assert c.robustness.disturbances == ("offsets", "turbulence-moderate")


@pytest.mark.parametrize(
    "profile", ["quick", "thesis", "ensemble", "dart", "limit-dart", "robust", "tcn"]
)
def test_toml_round_trip(profile: str, tiny: Path) -> None:
    for cfg in (load_config(profile), load_config(profile, tiny)):
        text = to_toml(cfg, "header\nline two")
        assert text.startswith("# header\n# line two\n")
        assert from_dict(tomllib.loads(text)) == cfg
        # every key is written
        doc = tomllib.loads(text)
        assert set(doc) == set(SECTIONS)
        for name, cls in SECTIONS.items():
            assert set(doc[name]) == {f.name for f in fields(cls)}


def test_overrides_and_config_file(tmp_path: Path, tiny: Path) -> None:
    assert parse_override("train.features=thesis18") == {"train": {"features": "thesis18"}}
    assert parse_override("dagger.iterations=5") == {"dagger": {"iterations": 5}}
    assert parse_override('evaluate.grids=["heldout72"]') == {"evaluate": {"grids": ["heldout72"]}}
    c = load_config("quick", tiny, ["train.max_epochs=3", "dagger.seed=4"])
    assert (c.train.max_epochs, c.train.window, c.dagger.seed) == (3, 10, 4)
    assert c.demos.grid == "700,800@12000,16000"
    with pytest.raises(ConfigError, match=r"expected SECTION\.KEY=VALUE"):
        parse_override("iterations=3")


@pytest.mark.parametrize(
    ("doc", "pattern"),
    [
        # unknown key: names it and the valid keys of its table
        ({"train": {"epochs": 3}}, r"unknown key 'train\.epochs'; valid keys of \[train\]: "
         r"features, window, hidden, .*max_epochs"),
        ({"trian": {"window": 3}}, r"unknown table \[trian\]; valid tables: aircraft, demos, "
         r"train"),
        ({"window": 3}, r"unknown key 'window' at the top level; .*\[train\]"),
        # wrong type: names the expected type
        ({"train": {"window": "50"}}, r"train\.window: expected an integer, got a string"),
        ({"train": {"window": 50.0}}, r"train\.window: expected an integer, got a float"),
        ({"train": {"include_failed": 1}}, r"train\.include_failed: expected true or false"),
        ({"train": {"lr": "fast"}}, r"train\.lr: expected a number, got a string"),
        ({"evaluate": {"grids": "heldout72"}},
         r"evaluate\.grids: expected an array of strings, got a string"),
        ({"robustness": {"seeds": [0, "1"]}},
         r"robustness\.seeds\[1\]: expected an array of integers"),
        ({"train": 3}, r"\[train\]: expected a table"),
        # out of range: names the valid range
        ({"train": {"window": 0}}, r"train\.window: 0 is out of range; valid range \[1, 705\]"),
        ({"train": {"lr": 0.0}}, r"train\.lr: 0\.0 is out of range; valid range \(0\.0, 1\.0\]"),
        ({"dagger": {"hand_back": 1.0}}, r"dagger\.hand_back: .* valid range \[0\.0, 1\.0\)"),
        ({"aircraft": {"xcg": 1.5}}, r"aircraft\.xcg: 1\.5 is out of range; valid range \(0"),
        ({"robustness": {"seeds": [-1]}}, r"robustness\.seeds\[0\]: -1 is out of range"),
        ({"train": {"lr": float("nan")}}, r"train\.lr: must be finite"),
        # unknown names: the valid ones
        ({"dagger": {"method": "bc"}}, r"dagger\.method: unknown value 'bc'; valid: limit, "
         r"dagger, dart"),
        ({"baselines": {"methods": ["dagger", "limit"]}},
         r"baselines\.methods\[1\]: unknown value 'limit'; valid: dagger, dart"),
    ],
)  # fmt: skip
def test_bad_values_are_named(doc: dict, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        from_dict(doc)


@pytest.mark.parametrize(
    ("override", "pattern"),
    [
        ("train.features=dcm99", r"train\.features: unknown feature set 'dcm99'; valid: "
         r"thesis18,.*dcm20"),
        ("demos.grid=thesis57", r"demos\.grid: 'thesis57' is not a grid: unknown grid "
         r"'thesis57'; valid: thesis56"),
        ("critical.grid=600,x@10000", r"critical\.grid: .* SPEEDS@ALTITUDES"),
        ('robustness.disturbances=["wind"]', r"robustness\.disturbances\[0\]: unknown "
         r"disturbance 'wind'; valid: offsets"),
        ("aircraft.name=f17", r"aircraft\.name / aircraft\.xcg: unknown aircraft 'f17'"),
        ('evaluate.grids=["heldout72", "heldout72"]', r"evaluate\.grids: heldout72 given twice"),
        ('evaluate.grids=["700@12000", "800@12000"]', r"evaluate\.grids: at most one"),
        ("evaluate.grids=[]", r"evaluate\.grids: give at least one grid"),
        ('transfer.targets=["jsbsim:nosuch"]', r"transfer\.targets\[0\]: unknown JSBSim "
         r"aircraft 'nosuch'; valid: .*f16"),
        ('transfer.targets=["f17"]', r"transfer\.targets\[0\]: unknown aircraft 'f17'"),
        ('transfer.variants=["a", "z"]', r"transfer\.variants\[1\]: unknown value 'z'; "
         r"valid: a, b, c, d, e"),
        ("transfer.variants=[]", r"transfer: targets need at least one variant"),
        ("transfer.demos=0", r"transfer\.demos: 0 is out of range"),
        ('robustness.pilots=["ensemble"]', r"robustness\.pilots: 'ensemble' flies the "
         r"\[ensemble\] stage's pilot, which needs ensemble\.members >= 2 \(got 1\)"),
        ("demos.grid=random:0", r"demos\.grid: 'random:0' is not a grid: grid 'random:0': "
         r"expected random:N\[:SEED\]"),
    ],
)  # fmt: skip
def test_bad_names_are_named(override: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_config("quick", None, [override])


def test_bad_profile_file_and_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"unknown profile 'fast'; valid: quick, thesis, ensem"):
        load_config("fast")
    with pytest.raises(ConfigError, match=r"--config .*nope\.toml: no such file"):
        load_config("quick", tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[train\nwindow = 3\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_config("quick", bad)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "train.epochs=3"], "unknown key 'train.epochs'; valid keys of [train]"),
        (["--set", "train.window=big"], "train.window: expected an integer, got a string"),
        (["--set", "dagger.iterations=0"], "dagger.iterations: 0 is out of range; valid range "
         "[1, 100]"),
        (["--config", "missing.toml"], "--config missing.toml: no such file"),
        (["--profile", "slow"], "unknown profile 'slow'; valid: quick, thesis, ensemble, dart, "
         "limit-dart, robust, tcn"),
        (["--until", "training"], "--until 'training': unknown stage; valid: demos, train"),
        (["--executor", "slurm"], "unknown executor 'slurm'; valid: local, ray"),
        (["--workers", "0"], "workers must be an integer >= 1, got 0"),
        (["--ray-address", "auto"], "--ray-address goes with --executor ray, not --executor "
         "local"),
    ],
)  # fmt: skip
def test_cli_refuses_bad_config_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "runs" / "x"
    r = CliRunner().invoke(app, ["run", "--out", str(out), *args])
    assert r.exit_code == 2, r.output
    assert f"error: {message}" in r.output, r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "runs").exists()  # nothing written before the config is valid


def test_show_config_prints_the_resolved_toml(tmp_path: Path, tiny: Path) -> None:
    r = CliRunner().invoke(
        app,
        ["run", "--out", str(tmp_path / "x"), "--config", str(tiny), "--set",
         "train.features=thesis18", "--show-config"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    cfg = from_dict(tomllib.loads(r.output))
    assert cfg == load_config("quick", tiny, ["train.features=thesis18"])
    assert "--set train.features=thesis18" in r.output.splitlines()[0]
    assert not (tmp_path / "x").exists()


def test_a_folder_of_something_else_is_refused(tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("data")
    with pytest.raises(PipelineError, match=r"holds files that `pilotclone run` did not write"):
        check_run_folder(tmp_path)
    check_run_folder(tmp_path / "new")  # a new folder is fine
    r = CliRunner().invoke(app, ["run", "--out", str(tmp_path), "--until", "demos"])
    assert r.exit_code == 2 and "did not write" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_every_section_is_read_by_a_stage_and_documented() -> None:
    read = {s for st in STAGES for s in st.sections}
    assert read == set(SECTIONS)
    assert {f.name for f in fields(PipelineConfig)} == set(SECTIONS)
    text = DOCS.read_text()
    for key, default, valid, help_ in key_table():
        row = f"| `{key}` | `{default}` | {valid or '-'} | {help_} |"
        assert row in text, row
    for st in STAGES:
        assert re.search(rf"^\| `{st.name}` \|", text, re.M), st.name
