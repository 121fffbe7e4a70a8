"""``pilotclone fly``: pacing to the wall clock, deadline misses, FlightGear and Tacview out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pilotclone import strictjson
from pilotclone.aircraft import F16
from pilotclone.cli import app
from pilotclone.data.features import feature_names
from pilotclone.data.windows import MinMaxScaler, load_runs
from pilotclone.interop.acmi import read_acmi
from pilotclone.interop.flightgear import FDMListener
from pilotclone.interop.geodetic import GeoOrigin, geodetic_to_local
from pilotclone.interop.realtime import FlightRequestError, FramePacer, fly_split_s
from pilotclone.policy import CompositeLSTMAutoencoder, PolicyCheckpoint, PolicyConfig
from pilotclone.policy.checkpoint import save_checkpoint

runner = CliRunner()


class FakeClock:
    """A wall clock that moves only when the flight works or waits."""

    def __init__(self) -> None:
        self.now = 0.0
        self.waits: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.waits.append(s)
        self.now += s


@pytest.mark.parametrize(
    ("work_s", "misses", "late_s"),
    # a 0.5-s period and work in eighths of a second keep the arithmetic exact
    [
        # frame 3 takes 0.875 s: ready 0.375 s after it was due; frame 4 is due just in time
        ([0.125, 0.125, 0.875, 0.125, 0.125], 1, 0.375),
        # frame 3 takes 1.125 s: frame 4 is still late (the schedule does not drift)
        ([0.125, 0.125, 1.125, 0.125, 0.125], 2, 0.625),
        ([0.125] * 5, 0, 0.0),
    ],
)
def test_pacer_counts_misses_against_a_fixed_schedule(
    work_s: list[float], misses: int, late_s: float
) -> None:
    clock = FakeClock()
    pacer = FramePacer(0.5, realtime=True, clock=clock, sleep=clock.sleep)
    pacer.tick(0)
    for i, w in enumerate(work_s, start=1):
        clock.now += w
        pacer.tick(i)
    assert pacer.misses == misses
    assert pacer.max_lateness_s == late_s
    assert pacer.frame_s == work_s  # the waits are not in the frame times
    assert clock.now == 2.5  # sample 5 went out when it was due
    st = pacer.stats()
    assert st["frames"] == 6 and st["deadline_misses"] == misses


def test_pacer_without_realtime_never_waits() -> None:
    clock = FakeClock()
    pacer = FramePacer(0.04, realtime=False, clock=clock, sleep=clock.sleep)
    for i in range(4):
        clock.now += 0.1
        pacer.tick(i)
    assert clock.waits == [] and pacer.misses == 0
    st = pacer.stats()
    assert st["deadline_misses"] is None and st["max_lateness_ms"] is None
    assert st["frame_ms_max"] == pytest.approx(100.0)


def test_one_second_in_real_time_counts_misses_and_writes_the_flight(tmp_path: Path) -> None:
    acmi = tmp_path / "fly.acmi"
    rep = fly_split_s(duration_s=1.0, realtime=True, tacview=acmi)
    d = rep.to_dict()
    assert d["n_samples"] == 26 and d["frames"] == 26
    assert isinstance(d["deadline_misses"], int) and d["deadline_misses"] >= 0
    # sample 25 is not sent before it is due, 25 periods after sample 0
    assert d["wall_s"] >= 1.0 - 1e-9
    assert d["success"] is False and "finished" in d["failed"]  # 1 s is no Split-S
    rec = read_acmi(acmi)
    obj = rec.objects["1"]
    assert obj.properties["Pilot"] == "expert" and obj.properties["CallSign"] == "750/15000"
    s = obj.array()
    x = rep.trajectory.states[0]
    north, east, h = geodetic_to_local(s[:, 2], s[:, 1], s[:, 3], GeoOrigin())
    np.testing.assert_allclose(north, x[:, 9], atol=0.1)
    np.testing.assert_allclose(east, x[:, 10], atol=0.1)
    np.testing.assert_allclose(h, x[:, 11], atol=0.05)


def test_cli_fly_json_and_flightgear_stream(tmp_path: Path) -> None:
    with FDMListener() as rx:
        r = runner.invoke(
            app,
            [
                "fly",
                "--pilot",
                "expert",
                "--speed",
                "800",
                "--altitude",
                "12000",
                "--realtime",
                "--duration",
                "1",
                "--flightgear",
                f"127.0.0.1:{rx.port}",
                "--json",
            ],
        )
        assert r.exit_code == 0, r.output
        d = strictjson.loads(r.output)
        got = [rx.receive(timeout_s=1.0) for _ in range(26)]
    assert d["realtime"] is True and isinstance(d["deadline_misses"], int)
    assert d["flightgear"]["sent"] == 26 and d["flightgear"]["refused"] == 0
    assert d["speed_fps"] == 800.0 and d["altitude_ft"] == 12000.0
    alt_ft = np.array([p["altitude"] for p in got]) / 0.3048
    assert alt_ft[0] == pytest.approx(12000.0, abs=1e-6)


@pytest.fixture(scope="module")
def tiny_policy(small_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained network with a scaler fitted to real demonstrations: a policy file."""
    cfg = PolicyConfig(window=12, hidden=16, pred_hidden=16, max_epochs=1)
    runs = load_runs(small_demos, cfg.feature_set, F16().control_limits)
    torch.manual_seed(0)
    model = CompositeLSTMAutoencoder(runs.features.shape[-1], cfg)
    ck = PolicyCheckpoint(
        cfg, feature_names(cfg.feature_set), MinMaxScaler.fit(runs.features), model.state_dict()
    )
    return save_checkpoint(ck, tmp_path_factory.mktemp("policy") / "tiny.pt")


def test_cli_fly_a_policy_to_tacview(tiny_policy: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.acmi"
    r = runner.invoke(
        app, ["fly", "--policy", str(tiny_policy), "--duration", "0.4", "--tacview", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert "Split-S, policy, f16 at 750 ft/s, 15000 ft: 11 samples" in r.output
    assert f"Tacview: {out}" in r.output
    rec = read_acmi(out)
    assert rec.objects["1"].properties["Pilot"] == "policy"
    assert "policy" in rec.globals["Title"]


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--duration", "0"], "--duration 0 s: must be a positive number"),
        (["--pilot", "ace"], "unknown pilot 'ace'; valid: expert, or --policy CKPT"),
        (["--flightgear", "localhost"], "expected HOST:PORT with a port 1..65535"),
        (["--flightgear", "255.255.255.255:5550"], "cannot send to 255.255.255.255:5550"),
        (["--speed", "5000"], "outside the data range"),
        (["--aircraft", "f99"], "unknown aircraft 'f99'; valid: f16"),
        (["--origin", "91,0"], "must be within -89..89 deg"),
        (["--policy", "missing.pt"], "no such checkpoint"),
        (["--expert", "pid"], "unknown expert 'pid'; valid: ndi, indi"),
        (["--expert", "ndi:max-g=10"], "max-g 10 is outside 2..9 g"),
        (["--policy", "p.pt", "--expert", "ndi:max-g=8"], "--expert chooses the expert flown"),
    ],
)
def test_cli_fly_bad_input(args: list[str], msg: str) -> None:
    r = runner.invoke(app, ["fly", "--duration", "0.2", *args])
    assert r.exit_code == 2, r.output
    assert msg in r.output


def test_tacview_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(FlightRequestError, match="is a folder; give a file name such as"):
        fly_split_s(duration_s=0.2, tacview=tmp_path)
