"""Open-loop inputs, the Trajectory contract, and trajectory files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pilotclone.aircraft import F16
from pilotclone.data import read_trajectory_table, write_trajectory
from pilotclone.data.files import DatasetFileError
from pilotclone.errors import UnknownNameError
from pilotclone.sim import OpenLoopInput, Trajectory, fly_open_loop
from pilotclone.sim.openloop import InputFileError


@pytest.fixture(scope="module")
def doublet_traj() -> Trajectory:
    ac = F16()
    trims = ac.trim_grid([600.0, 800.0], [12000.0])
    return fly_open_loop(ac, trims, OpenLoopInput(kind="doublet", amplitude=1.0), duration_s=4.0)


def test_doublet_moves_only_the_elevator_and_pitches(doublet_traj: Trajectory) -> None:
    t = doublet_traj
    assert t.states.shape == (2, 401, 13)
    d = t.commands - t.commands[:, :1]
    np.testing.assert_allclose(d[:, :, [0, 2, 3]], 0.0)
    assert d[:, 150, 1] == pytest.approx([1.0, 1.0])
    assert d[:, 250, 1] == pytest.approx([-1.0, -1.0])
    # +elevator (trailing edge down) pitches the nose down first
    assert np.all(t.state("q")[:, 150] < -1e-3)
    assert np.isfinite(t.states).all()


def test_trajectory_validates_shapes(doublet_traj: Trajectory) -> None:
    t = doublet_traj
    with pytest.raises(ValueError, match=r"states must have shape \(B, 401, 13\)"):
        Trajectory(
            t.time_s,
            t.states[:, :, :12],
            t.commands,
            t.controls,
            t.load_factor,
            t.reference_rates,
            t.pilot,
            t.expert_label,
        )
    with pytest.raises(ValueError, match="strictly increasing"):
        Trajectory(
            t.time_s[::-1],
            t.states,
            t.commands,
            t.controls,
            t.load_factor,
            t.reference_rates,
            t.pilot,
            t.expert_label,
        )
    with pytest.raises(ValueError):
        t.states[0, 0, 0] = 1.0  # frozen arrays


def test_file_reads_back_with_plain_pandas(doublet_traj: Trajectory, tmp_path: Path) -> None:
    p = write_trajectory(doublet_traj, tmp_path / "t.parquet")
    df = pd.read_parquet(p)
    assert len(df) == 2 * 401
    for col in (
        "run_id",
        "time_s",
        "vt_fps",
        "alpha_rad",
        "pd_ft",
        "an_g",
        "throttle",
        "elevator_deg",
        "aileron_deg",
        "rudder_deg",
        "pilot",
    ):
        assert col in df.columns
    np.testing.assert_allclose(df["pd_ft"].to_numpy()[:401], -doublet_traj.state("h")[0])
    # body-axis normal load factor in steady level flight: cos(theta) (about 1 g)
    assert df["an_g"].iloc[0] == pytest.approx(np.cos(df["theta_rad"].iloc[0]), abs=1e-6)
    _, meta = read_trajectory_table(p)
    assert meta["schema_version"] == 2 and meta["meta"]["aircraft"] == "f16"
    assert not list(tmp_path.glob(".*tmp"))  # no temporary left behind


def test_corrupt_file_is_reported(tmp_path: Path) -> None:
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(DatasetFileError, match="not a readable Parquet file"):
        read_trajectory_table(bad)
    with pytest.raises(DatasetFileError, match="no such file"):
        read_trajectory_table(tmp_path / "missing.parquet")


def test_csv_commands(tmp_path: Path) -> None:
    f = tmp_path / "cmd.csv"
    f.write_text(
        "time_s,throttle,elevator_deg,aileron_deg,rudder_deg\n0,0.3,-1,0,0\n2,0.3,-3,0,0\n"
    )
    inp = OpenLoopInput.from_csv(f)
    c = inp.commands(np.array([0.0, 1.0, 5.0]), np.zeros((1, 4)))
    np.testing.assert_allclose(c[0, :, 1], [-1.0, -2.0, -3.0])


@pytest.mark.parametrize(
    ("text", "msg"),
    [
        ("time,throttle\n", "line 1 must be the header"),
        (
            "time_s,throttle,elevator_deg,aileron_deg,rudder_deg\n0,0.3,x,0,0\n",
            "line 2, column elevator_deg: 'x' is not a number",
        ),
        ("time_s,throttle,elevator_deg,aileron_deg,rudder_deg\n0,0.3,1,0\n", "line 2 has 4 fields"),
        (
            "time_s,throttle,elevator_deg,aileron_deg,rudder_deg\n1,0,0,0,0\n0,0,0,0,0\n",
            "line 3, column time_s: times must increase",
        ),
    ],
)
def test_malformed_csv_names_line_and_column(tmp_path: Path, text: str, msg: str) -> None:
    f = tmp_path / "c.csv"
    f.write_text(text)
    with pytest.raises(InputFileError, match=msg):
        OpenLoopInput.from_csv(f)


def test_unknown_input_and_surface() -> None:
    with pytest.raises(UnknownNameError, match="valid: hold, doublet, csv"):
        OpenLoopInput(kind="sine")
    with pytest.raises(UnknownNameError, match="valid: throttle, elevator, aileron, rudder"):
        OpenLoopInput(kind="doublet", surface="flaps")
