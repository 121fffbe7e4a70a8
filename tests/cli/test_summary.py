"""Evaluation reports and their text summaries (``pilotclone.evaluate.summary``)."""

from __future__ import annotations

import json

import pyarrow as pa

from pilotclone.data.demos import DemoResult, DemoSpec
from pilotclone.evaluate import (
    expert_report,
    format_expert_summary,
    format_mse,
    format_policy_summary,
)

CRIT = {"max_load_factor_g": {"value": 9.4, "limit": 9.0, "ok": False}}


def _result() -> DemoResult:
    spec = DemoSpec((650.0, 850.0), (12000.0, 19000.0), mode="replay", grid="custom")
    runs = [
        {"run_id": 0, "speed_fps": 650.0, "altitude_ft": 12000.0, "success": True,
         "failed": [], "criteria": {}, "smoothness": {"x": 1.0}},
        {"run_id": 1, "speed_fps": 850.0, "altitude_ft": 19000.0, "success": False,
         "failed": ["max_load_factor_g", "final_heading"], "criteria": CRIT,
         "smoothness": {"x": 2.0}},
    ]  # fmt: skip
    skipped = [{"speed_fps": 2000.0, "altitude_ft": 1.0, "error": "cannot trim"}]
    return DemoResult(spec, pa.table({"run_id": [0, 1]}), runs, skipped)


def test_format_mse() -> None:
    assert format_mse({"throttle": 1.2e-4, "elevator": 0.0034}) == (
        "throttle 0.00012, elevator 0.00340"
    )
    assert format_mse({}) == ""


def test_expert_report_keeps_the_verdicts_and_what_was_flown() -> None:
    rep = expert_report(_result())
    assert rep == {
        "pilot": "expert",
        "aircraft": "f16",
        "maneuver": "split-s",
        "mode": "replay",
        "success_rate": 0.5,
        "skipped_points": [{"speed_fps": 2000.0, "altitude_ft": 1.0, "error": "cannot trim"}],
        "runs": [
            {"speed_fps": 650.0, "altitude_ft": 12000.0, "success": True, "failed": [],
             "criteria": {}},
            {"speed_fps": 850.0, "altitude_ft": 19000.0, "success": False,
             "failed": ["max_load_factor_g", "final_heading"], "criteria": CRIT},
        ],
    }  # fmt: skip
    json.dumps(rep)  # what --json prints


def test_expert_summary_text() -> None:
    assert format_expert_summary(expert_report(_result())).splitlines() == [
        "expert split-s (replay): success rate 50% over 2 runs",
        "  ok      650 ft/s   12000 ft",
        "  FAIL    850 ft/s   19000 ft  failed: max_load_factor_g, final_heading",
    ]


def _grid(**kw) -> dict:
    r = {
        "n_runs": 56,
        "success_rate": 0.875,
        "expert_success_rate": 1.0,
        "departed_runs": 3,
        "median_departure_time_s": 12.34,
        "median_position_rmse_ft": 1234.56,
        "median_attitude_rmse_deg": 7.25,
        "median_rate_rmse_dps": 3.14159,
        "median_command_rmse": 0.12345,
    }
    return {**r, **kw}


HEADER = (
    "grid       runs policy ok expert ok departed at (s) pos RMSE ft att RMSE deg "
    "rate RMSE dps cmd RMSE   (medians over runs)"
)


def test_policy_summary_table() -> None:
    report = {
        "open_loop_test_mse": {"mse": {"throttle": 1e-5, "elevator": 2.5e-3}},
        "grids": {
            "thesis56": _grid(),
            "heldout72": _grid(
                n_runs=72,
                success_rate=0.5,
                departed_runs=0,
                median_departure_time_s=None,
                median_position_rmse_ft=None,
                median_attitude_rmse_deg=None,
                median_rate_rmse_dps=None,
                median_command_rmse=None,
            ),
        },
    }
    lines = format_policy_summary(report).splitlines()
    assert lines == [
        "open-loop test-split MSE: throttle 0.00001, elevator 0.00250",
        HEADER,
        "thesis56     56       88%      100%        3   12.3        1235          7.2           "
        "3.1    0.123",
        "heldout72    72       50%      100%        0      -           -            -             "
        "-        -",
    ]
    # every row lines up with the column titles
    width = len(HEADER) - len("   (medians over runs)")
    assert all(len(row) == width for row in lines[2:])


def test_policy_summary_without_open_loop_mse() -> None:
    lines = format_policy_summary({"open_loop_test_mse": None, "grids": {}}).splitlines()
    assert lines == [HEADER]
