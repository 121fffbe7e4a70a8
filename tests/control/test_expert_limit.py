"""An expert's load-factor limit (``ndi:max-g=G``): its name, its flights, and that every
stage that flies or labels with the expert uses the same one."""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace

import pyarrow.parquet as pq
import pytest

from pilotclone.aircraft import F16
from pilotclone.data.demos import DemoSpec, generate_demos
from pilotclone.errors import UnknownNameError
from pilotclone.evaluate.closed_loop import expert_reference, reference_expert
from pilotclone.learn.critical import CriticalErrorFileError, read_critical_error
from pilotclone.pipeline.config import ConfigError, DemosSection
from pilotclone.sim.experts import (
    ExpertError,
    check_expert,
    expert_controller,
    expert_kind,
    parse_expert,
)


def test_names_are_canonical_and_the_default_limit_is_dropped() -> None:
    assert check_expert("ndi") == "ndi"
    assert check_expert(" NDI:max-g=8.0 ") == "ndi:max-g=8"
    assert check_expert("indi:max-g=8.25") == "indi:max-g=8.25"
    assert check_expert("ndi:max-g=8.5") == "ndi"  # the controller's default
    assert parse_expert("indi:max-g=7").max_g == 7.0 and expert_kind("indi:max-g=7") == "indi"
    assert expert_controller(F16(), "ndi:max-g=7.5").config.n_max_g == 7.5
    assert expert_controller(F16(), "ndi").config.n_max_g == 8.5


@pytest.mark.parametrize(
    ("name", "error", "says"),
    [
        ("pid", UnknownNameError, "unknown expert 'pid'; valid: ndi, indi"),
        ("ndi:maxg=8", ExpertError, "unknown option 'maxg=8'; an expert is written NAME"),
        ("ndi:max-g=", ExpertError, "max-g must be a number of g, got ''"),
        ("ndi:max-g=lots", ExpertError, "max-g must be a number of g, got 'lots'"),
        ("ndi:max-g=9.5", ExpertError, "max-g 9.5 is outside 2..9 g"),
        ("ndi:max-g=1", ExpertError, "max-g 1 is outside 2..9 g"),
        ("ndi:max-g=nan", ExpertError, "outside 2..9 g"),
    ],
)
def test_a_bad_expert_name_is_refused_with_what_is_valid(name, error, says) -> None:
    with pytest.raises(error, match=re.escape(says)):
        check_expert(name)


def test_the_limit_holds_in_the_pull_through() -> None:
    """At 850 ft/s / 12,000 ft the default expert pulls against its 8.5-g protection; with
    ``max-g=8`` it holds 8 g (within 0.06 g) and still flies the Split-S."""
    ac = F16()
    trims = [ac.trim(850.0, 12000.0)]
    n = {}
    for name in ("ndi", "ndi:max-g=8"):
        flown = expert_reference(ac, trims, expert=name)
        n[name] = float(flown.load_factor.max())
    assert 8.4 < n["ndi"] <= 8.56
    assert 7.9 < n["ndi:max-g=8"] <= 8.06


def test_demonstrations_record_the_expert_and_fly_it() -> None:
    res = generate_demos(DemoSpec((850.0,), (12000.0,), expert="ndi:max-g=8.0"))
    assert res.spec.expert == "ndi:max-g=8"
    assert res.success_rate == 1.0 and res.runs[0]["expert"] == "ndi:max-g=8"
    assert 7.9 < max(res.table.column("an_g").to_pylist()) <= 8.06


def test_a_policy_is_compared_with_the_expert_it_learned() -> None:
    f16, jsb = F16(), SimpleNamespace(name="jsbsim:f16")  # no equations of motion
    ck = SimpleNamespace(context={"expert": "ndi:max-g=8"}, aircraft="f16")
    assert reference_expert(ck, f16) == "ndi:max-g=8"
    assert reference_expert(ck, jsb) == "indi"  # NDI cannot fly it: the aircraft's own
    assert reference_expert(SimpleNamespace(context={}, aircraft="f16"), f16) == "ndi"
    odd = SimpleNamespace(context={"expert": "pid"}, aircraft="f16")
    assert reference_expert(odd, f16) == "ndi"


def test_a_critical_error_file_of_another_expert_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "critical_error.json"
    base = {"aircraft": "f16", "maneuver": "split-s", "limit_dps": 20.0, "per_phase": {},
            "cases": [], "grid": {}}  # fmt: skip
    f.write_text(json.dumps(base))  # written before the expert was recorded: NDI's
    assert read_critical_error(f, aircraft="f16", maneuver="split-s", expert="ndi").expert == "ndi"
    said = re.escape("expert 'ndi', this run's expert is 'ndi:max-g=8'")
    with pytest.raises(CriticalErrorFileError, match=said):
        read_critical_error(f, aircraft="f16", maneuver="split-s", expert="ndi:max-g=8.0")
    f.write_text(json.dumps({**base, "expert": "ndi:max-g=8"}))
    ce = read_critical_error(f, aircraft="f16", maneuver="split-s", expert="NDI:max-g=8")
    assert ce.to_dict()["expert"] == "ndi:max-g=8"


def test_the_pipeline_checks_the_expert_it_is_given() -> None:
    assert DemosSection(expert="ndi:max-g=8").expert == "ndi:max-g=8"
    with pytest.raises(ConfigError, match=re.escape("demos.expert: expert 'ndi:max-g=12'")):
        DemosSection(expert="ndi:max-g=12")
    with pytest.raises(ConfigError, match=re.escape("demos.expert: unknown expert 'pid'")):
        DemosSection(expert="pid")


def test_demo_files_name_the_expert(tmp_path: Path) -> None:
    from pilotclone.data.demos import write_demos

    write_demos(generate_demos(DemoSpec((700.0,), (15000.0,), expert="ndi:max-g=8")), tmp_path)
    man = json.loads((tmp_path / "demos" / "manifest.json").read_text())
    assert man["spec"]["expert"] == "ndi:max-g=8"
    assert pq.read_metadata(tmp_path / "demos" / "demos.parquet").num_rows > 0


# --- the expert that fly, the pilot server and the environments fly ---------------------------


def test_fly_flies_the_expert_it_is_named() -> None:
    from pilotclone.interop.realtime import FlightRequestError, fly_split_s

    rep = fly_split_s(speed_fps=850.0, altitude_ft=12000.0, expert="NDI:max-g=8.0")
    assert rep.success and rep.pilot == "expert (ndi:max-g=8)"
    assert 7.9 < float(rep.trajectory.load_factor.max()) <= 8.06
    with pytest.raises(FlightRequestError, match="leave --expert out with --policy"):
        fly_split_s(policy="any.pt", expert="ndi:max-g=8")
    with pytest.raises(ExpertError, match=re.escape("max-g 12 is outside 2..9 g")):
        fly_split_s(expert="ndi:max-g=12")


def test_the_pilot_server_serves_the_expert_it_is_named() -> None:
    from pilotclone.serve.server import expert_spec

    spec = expert_spec(F16(), "ndi:max-g=8")
    assert spec.description.startswith("NDI expert (max-g=8), guided Split-S")
    assert spec.make(lambda: None).controller.config.n_max_g == 8.0
    assert expert_spec(F16()).description.startswith("NDI expert, guided Split-S")


def test_the_environment_flies_the_expert_it_is_named(tmp_path: Path) -> None:
    import numpy as np

    from pilotclone.data.features import feature_names, scaler_ranges
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.envs import EnvError, SplitSEnv, SplitSVectorEnv
    from pilotclone.policy import CompositeLSTMAutoencoder, PolicyCheckpoint, PolicyConfig
    from pilotclone.policy.checkpoint import save_checkpoint

    env = SplitSEnv(expert="ndi:max-g=8.0")
    env.reset(seed=0, options={"speed_fps": 800.0, "altitude_ft": 15000.0})
    assert env.core.expert_name == "ndi:max-g=8"
    assert env.core.expert.controller.config.n_max_g == 8.0
    assert SplitSVectorEnv(2).core.expert_name == "ndi"
    with pytest.raises(EnvError, match=re.escape("expert 'indi': the environment's reward")):
        SplitSEnv(expert="indi")
    with pytest.raises(EnvError, match=re.escape("max-g 12 is outside 2..9 g")):
        SplitSEnv(expert="ndi:max-g=12")
    # a policy's environment scores it against the expert it learned from
    cfg = PolicyConfig(feature_set="dcm24", window=4, hidden=8, pred_hidden=8)
    rng = np.random.default_rng(0)
    scaler = MinMaxScaler.fit(rng.normal(size=(50, 24)), fixed=scaler_ranges("dcm24"))
    state = CompositeLSTMAutoencoder(24, cfg).state_dict()
    for expert, seen in (("ndi:max-g=8", "ndi:max-g=8"), ("indi", None)):
        ck = PolicyCheckpoint(
            cfg, feature_names("dcm24"), scaler, state, context={"expert": expert}
        )
        path = save_checkpoint(ck, tmp_path / f"{expert.replace(':', '_')}.safetensors")
        if seen is not None:
            assert SplitSEnv(checkpoint=path).core.expert_name == seen
            assert SplitSEnv(checkpoint=path, expert="ndi").core.expert_name == "ndi"
        else:
            with pytest.raises(EnvError, match="give expert='ndi' to score this policy"):
                SplitSEnv(checkpoint=path)
            assert SplitSEnv(checkpoint=path, expert="ndi").core.expert_name == "ndi"
