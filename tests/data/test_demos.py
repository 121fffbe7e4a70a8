"""The demonstration dataset: schema, counts, plain-pandas read-back, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pilotclone.data.demos import DemoSpec, generate_demos, load_manifest, write_demos
from pilotclone.errors import TrimError, UnknownNameError
from pilotclone.sim.grids import grid_axes, grid_points, parse_values

REQUIRED = (
    "run_id",
    "time_s",
    "vt_fps",
    "alpha_rad",
    "beta_rad",
    "phi_rad",
    "theta_rad",
    "psi_rad",
    "p_rps",
    "q_rps",
    "r_rps",
    "pn_ft",
    "pe_ft",
    "pd_ft",
    "an_g",
    "throttle",
    "elevator_deg",
    "aileron_deg",
    "rudder_deg",
    "cmd_elevator_deg",
    "p_ref_rps",
    "q_ref_rps",
    "r_ref_rps",
    "phase",
    "success",
    "trim_speed_fps",
    "trim_altitude_ft",
)


@pytest.fixture(scope="module")
def thesis56(tmp_path_factory: pytest.TempPathFactory) -> Path:
    s, a = grid_points(*grid_axes("thesis56"))
    res = generate_demos(DemoSpec(tuple(s), tuple(a), grid="thesis56"))
    out = tmp_path_factory.mktemp("run")
    write_demos(res, out)
    return out


def test_thesis56_schema_and_counts(thesis56: Path) -> None:
    df = pd.read_parquet(thesis56 / "demos" / "demos.parquet")  # plain pandas, no pilotclone
    assert len(df) == 56 * 705 == 39480
    for c in REQUIRED:
        assert c in df.columns, c
    assert df.groupby("run_id").size().eq(705).all()
    assert df["success"].all()  # the expert flies every thesis point
    t = df[df.run_id == 0]["time_s"].to_numpy()
    assert t[-1] == pytest.approx(704 * 0.04)
    # at the start every run is trimmed level flight: an = cos(theta), reference rates zero
    first = df[df.time_s == 0]
    np.testing.assert_allclose(first["an_g"], np.cos(first["theta_rad"]), atol=1e-6)
    assert (first[["p_ref_rps", "q_ref_rps", "r_ref_rps"]].abs().to_numpy() < 1e-12).all()
    m = load_manifest(thesis56)
    assert m["n_runs"] == 56 and m["n_rows"] == 39480 and m["failed_runs"] == []
    meta = json.loads(pq.read_schema(thesis56 / "demos" / "demos.parquet").metadata[b"pilotclone"])
    assert meta["schema_version"] == 2


def test_interrupted_write_leaves_previous_dataset(thesis56: Path, monkeypatch) -> None:
    before = (thesis56 / "demos" / "demos.parquet").read_bytes()
    res = generate_demos(DemoSpec((700.0,), (12000.0,)))

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("pilotclone.data.files.pq.write_table", boom)
    with pytest.raises(KeyboardInterrupt):
        write_demos(res, thesis56)
    assert (thesis56 / "demos" / "demos.parquet").read_bytes() == before
    assert not [p for p in (thesis56 / "demos").iterdir() if p.name.startswith(".")]


def test_untrimmable_points_are_named_and_skipped_or_fatal() -> None:
    spec = DemoSpec((700.0, 1300.0, 120.0), (12000.0, 10000.0, 0.0))
    res = generate_demos(spec)
    assert res.n_runs == 1
    errs = " ".join(s["error"] for s in res.skipped)
    assert "1300 ft/s, 10000 ft: Mach 1.207" in errs
    assert "120 ft/s, 0 ft" in errs and "did not converge" in errs
    with pytest.raises(TrimError, match="1300 ft/s"):
        generate_demos(spec, strict=True)


def test_failed_expert_runs_are_kept_and_flagged(tmp_path: Path) -> None:
    res = generate_demos(DemoSpec((750.0, 900.0), (15000.0, 10000.0), mode="replay"))
    write_demos(res, tmp_path)
    df = pd.read_parquet(tmp_path / "demos" / "demos.parquet")
    ok = df.groupby("run_id")["success"].first()
    assert ok.to_dict() == {0: True, 1: False}
    assert load_manifest(tmp_path)["failed_runs"] == [1]


def test_bad_names_and_ranges() -> None:
    with pytest.raises(UnknownNameError, match="valid: split-s"):
        DemoSpec((700.0,), (1e4,), maneuver="loop")
    with pytest.raises(UnknownNameError, match="valid: guided, replay"):
        DemoSpec((700.0,), (1e4,), mode="open")
    with pytest.raises(UnknownNameError, match="valid: thesis56, thesis147"):
        grid_axes("thesis999")
    assert grid_axes("thesis147")[1].size == 21
    np.testing.assert_allclose(parse_values("600:900:150", "s"), [600, 750, 900])
    with pytest.raises(ValueError, match="start:stop:step"):
        parse_values("600:900:-50", "--speeds")
