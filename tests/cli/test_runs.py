"""Flights over trim points as the commands do them (``pilotclone.evaluate.runs``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pilotclone.errors import UnknownNameError
from pilotclone.evaluate.runs import (
    DEFAULT_POLICY_GRIDS,
    ExpertRequestError,
    expert_demo_spec,
    fly_expert,
    policy_point_sets,
)
from pilotclone.maneuvers.replay import RateProfileError
from pilotclone.sim.grids import GridSpecError, TrimPoints, resolve_points

ONE = TrimPoints([700.0], [15000.0], "custom")


def test_policy_point_sets() -> None:
    sets = policy_point_sets()
    assert [p.name for p in sets] == list(DEFAULT_POLICY_GRIDS) == ["thesis56", "heldout72"]
    assert [len(p.speeds_fps) for p in sets] == [56, 72]
    assert [p.name for p in policy_point_sets("thesis147")] == ["thesis147"]
    assert policy_point_sets(None, "700", "15000") == [ONE]
    with pytest.raises(GridSpecError, match="give both"):
        policy_point_sets(None, "700", None)


def test_expert_demo_spec_records_the_request(tmp_path: Path) -> None:
    rates = tmp_path / "r.csv"
    rates.write_text("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n1,0,0,0\n")
    spec = expert_demo_spec(resolve_points("thesis56"), xcg=0.3, mode="replay", rates=rates)
    assert spec.grid == "thesis56" and len(spec.speeds_fps) == 56 and spec.xcg == 0.3
    assert spec.mode == "replay" and spec.rates_csv == str(rates)
    assert expert_demo_spec(ONE).rates_csv is None


def test_expert_demo_spec_checks_in_order(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,p_dps,q_dps,r_dps\n0,0,x,0\n")
    good = tmp_path / "good.csv"
    good.write_text("time_s,p_dps,q_dps,r_dps\n0,0,0,0\n1,0,0,0\n")
    # the aircraft first, then the profile, then whether the profile fits the mode, then names
    with pytest.raises(UnknownNameError, match="unknown aircraft 'f99'"):
        expert_demo_spec(ONE, aircraft="f99", rates=bad, maneuver="loop")
    with pytest.raises(RateProfileError, match="line 2, column q_dps"):
        expert_demo_spec(ONE, rates=bad)
    with pytest.raises(ExpertRequestError, match="use it with --mode replay"):
        expert_demo_spec(ONE, rates=good, maneuver="loop")
    with pytest.raises(UnknownNameError, match="unknown maneuver 'loop'; valid: split-s"):
        expert_demo_spec(ONE, maneuver="loop")
    with pytest.raises(UnknownNameError, match="unknown mode 'repla'; valid: guided, replay"):
        expert_demo_spec(ONE, mode="repla")


def test_fly_expert_one_point() -> None:
    calls: list[tuple[int, int]] = []
    res = fly_expert(ONE, progress=lambda done, total: calls.append((done, total)))
    assert res.spec.grid == "custom" and res.n_runs == 1 and not res.skipped
    assert (res.runs[0]["speed_fps"], res.runs[0]["altitude_ft"]) == (700.0, 15000.0)
    assert res.table.num_rows == res.spec.n_samples
    assert calls == [(1, 1)]


def test_a_grid_with_speeds_and_altitudes_is_refused(tmp_path: Path) -> None:
    """``demos --grid heldout72 --speeds 700 --altitudes 15000`` flew one run, silently."""
    msg = "--grid heldout72 and --speeds/--altitudes name two sets of trim points; give one"
    with pytest.raises(GridSpecError, match=msg):
        resolve_points("heldout72", "700", "15000")
    with pytest.raises(GridSpecError, match="name two sets"):
        resolve_points("thesis56", "700", None)
    from typer.testing import CliRunner

    from pilotclone.cli import app

    r = CliRunner().invoke(
        app, ["demos", "--out", str(tmp_path / "d"), "--grid", "heldout72", "--speeds", "700",
              "--altitudes", "15000"],
    )  # fmt: skip
    # a GridSpecError reads as click's bad option value (tests/cli/test_cli_errors.py)
    assert r.exit_code == 2 and "Invalid value: --grid heldout72" in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "d").exists()
