"""INDI expert: rate tracking with the desired dynamics, identification against the model's
own control effectiveness, the Split-S by the verdict, the effectiveness table's files and
cache, the command line, and bad input. The JSBSim tests are marked ``jsbsim``."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pilotclone.aircraft import F16, get_aircraft
from pilotclone.cli import app
from pilotclone.control import NDIConfig, NDIRateController
from pilotclone.control.identify import (
    EffectivenessSchedule,
    IdentificationConfig,
    INDIError,
    MissingStepError,
    identify_points,
    identify_schedule,
    load_or_identify,
)
from pilotclone.control.indi import INDIConfig, INDIRateController, solve_unpinned
from pilotclone.data.demos import DemoSpec, generate_demos
from pilotclone.evaluate.closed_loop import evaluate_pilot
from pilotclone.maneuvers import SplitS, assess_split_s
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.rollout import rollout

runner = CliRunner()
#: the corners of thesis56: the slowest, highest and the fastest, lowest points
CORNERS = ((600.0, 10000.0), (600.0, 20000.0), (900.0, 10000.0), (900.0, 20000.0))


@pytest.fixture(scope="module")
def f16() -> F16:
    return F16()


@pytest.fixture(scope="module")
def schedule(f16: F16) -> EffectivenessSchedule:
    return identify_schedule(f16)


def _model_effectiveness(ac: F16, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float]:
    """The native F-16's own G (finite differences of its equations, as the NDI expert takes
    them; allowed here, in a test, as the truth) and load-factor slope in alpha, g/rad."""
    h, h_a = 0.5, math.radians(0.5)
    xs, us = np.tile(x, (5, 1)), np.tile(u, (5, 1))
    for j in range(3):
        us[j + 1, 1 + j] += h
    xs[4, 1] += h_a
    xd, nz = ac.derivatives_and_load_factor(xs, us)
    g = np.stack([(xd[j + 1, 6:9] - xd[0, 6:9]) / h for j in range(3)], axis=1)
    return g, float((nz[4] - nz[0]) / h_a)


def _step_response(ac: F16, ctl: object, axis: int, value: float) -> np.ndarray:
    """Rate on ``axis`` every 0.01 s for 3 s after a step reference, the controller acting
    every 0.04 s and its command held over four RK4 steps (as in a rollout)."""
    tp = ac.trim(750.0, 15000.0)
    ac.reset(tp.state[None], tp.controls[None])
    getattr(ctl, "reset", lambda b: None)(1)
    ref = np.zeros((1, 3))
    ref[0, axis] = value
    out = [float(ac.state[0, 6 + axis])]
    for _ in range(75):
        x = np.array(ac.state)
        cmd = ctl.command(x, np.array(ac.controls), ref, x[:, 0], tp.controls[:1])  # type: ignore[attr-defined]
        for _ in range(4):
            out.append(float(ac.step(cmd, 0.01)[0, 6 + axis]))
    return np.array(out)


@pytest.mark.parametrize(("axis", "deg_s"), [(0, 30.0), (1, 5.0)])
def test_rate_step_follows_the_desired_first_order_dynamics(
    f16: F16, schedule: EffectivenessSchedule, axis: int, deg_s: float
) -> None:
    value = math.radians(deg_s)
    k = NDIConfig().bandwidth_rps[axis]
    r = _step_response(f16, INDIRateController(f16, schedule), axis, value)
    t = np.arange(r.size) * 0.01
    t10, t63 = t[np.argmax(r >= 0.1 * value)], t[np.argmax(r >= (1 - math.exp(-1)) * value)]
    # a first-order lag behind a dead time d: t10 = d + 0.105 / k, t63 = d + 1 / k
    tau = (t63 - t10) / (1.0 - 0.1054)
    assert tau == pytest.approx(1.0 / k, rel=0.2)
    assert t10 < 0.1  # dead time: sample hold, measurement and the 0.05-s actuator
    assert r.max() < 1.03 * value
    assert r[-1] == pytest.approx(value, rel=0.02)  # no steady error
    # and it flies the step as the model-based NDI expert does, within 8 % of the step
    ndi = _step_response(f16, NDIRateController(f16), axis, value)
    assert np.max(np.abs(r - ndi)) < 0.08 * value


@pytest.mark.parametrize(("vt", "h"), [(600.0, 20000.0), (750.0, 15000.0), (900.0, 10000.0)])
def test_identification_recovers_the_models_own_effectiveness(
    f16: F16, vt: float, h: float
) -> None:
    tp = f16.trim(vt, h)
    g, n_alpha, rms = identify_points(f16, [tp])
    truth, n_alpha_truth = _model_effectiveness(f16, tp.state[None], tp.controls[None])
    # every surface's column within 2 % (measured: 1.5 % at most, elevator at 900 ft/s)
    err = np.linalg.norm(g[0] - truth, axis=0) / np.linalg.norm(truth, axis=0)
    assert np.all(err < 0.02), err
    # the large entries keep their signs: elevator pitches, aileron and rudder roll and yaw
    assert np.array_equal(np.sign(g[0][[1, 0, 2], [0, 1, 2]]), np.sign(truth[[1, 0, 2], [0, 1, 2]]))
    assert n_alpha[0] == pytest.approx(n_alpha_truth, rel=0.08)  # measured: 7 % at 900 ft/s
    assert np.all(rms[0] < 0.01)  # rad/s^2: the linear fit explains the response


def test_schedule_interpolates_scales_and_round_trips(
    schedule: EffectivenessSchedule, f16: F16, tmp_path: Path
) -> None:
    assert schedule.identified.all()  # the native F-16 trims over the whole default grid
    i, j = 4, 3  # 700 ft/s, 15,000 ft
    v, h = schedule.speeds_fps[i], schedule.altitudes_ft[j]
    g, _, _ = identify_points(f16, [f16.trim(v, h)])
    # the same experiment (the trim alone differs within its tolerance)
    np.testing.assert_allclose(schedule.at([v], [h])[0], g[0], rtol=1e-6, atol=1e-9)
    # halfway between two speeds: the mean of G / V^2 there, times V^2
    mid = 0.5 * (schedule.speeds_fps[i] + schedule.speeds_fps[i + 1])
    want = 0.5 * (schedule.g_per_v2[i, j] + schedule.g_per_v2[i + 1, j]) * mid**2
    np.testing.assert_allclose(schedule.at([mid], [h])[0], want, rtol=1e-12)
    # beyond the grid's speeds the effectiveness grows with the dynamic pressure
    top = schedule.speeds_fps[-1]
    np.testing.assert_allclose(
        schedule.at([1.2 * top], [h])[0], 1.44 * schedule.at([top], [h])[0], rtol=1e-12
    )
    path = schedule.save(tmp_path / "f16.json")
    again = EffectivenessSchedule.load(path)
    np.testing.assert_array_equal(again.g_per_v2, schedule.g_per_v2)
    np.testing.assert_array_equal(again.n_alpha_per_v2, schedule.n_alpha_per_v2)
    assert again.aircraft == "f16" and again.xcg == 0.35 and again.config == schedule.config


def test_load_or_identify_keeps_the_table_in_the_cache(f16: F16, tmp_path: Path) -> None:
    grid = ((500.0, 700.0, 900.0), (5000.0, 15000.0))
    first = load_or_identify(f16, *grid, cache_dir=tmp_path)
    (path,) = tmp_path.glob("f16-*.json")
    stamp = path.stat().st_mtime_ns
    second = load_or_identify(f16, *grid, cache_dir=tmp_path)  # read back, not identified
    assert path.stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(first.g_per_v2, second.g_per_v2)
    # another experiment or grid is another table
    load_or_identify(f16, *grid, IdentificationConfig(amplitude_fraction=0.01), cache_dir=tmp_path)
    assert len(list(tmp_path.glob("f16-*.json"))) == 2
    # a damaged cache file is identified again and replaced
    path.write_text("{not json")
    third = load_or_identify(f16, *grid, cache_dir=tmp_path)
    np.testing.assert_array_equal(third.g_per_v2, first.g_per_v2)
    assert json.loads(path.read_text())["format"] == "pilotclone-indi-effectiveness"


def test_indi_split_s_passes_the_verdict_from_the_corners_of_the_envelope(
    f16: F16, schedule: EffectivenessSchedule
) -> None:
    trims = f16.trim_batch([v for v, _ in CORNERS], [h for _, h in CORNERS])
    pilot = ExpertPilot(INDIRateController(f16, schedule), SplitS())
    ev, flown, _ = evaluate_pilot(pilot, f16, trims)
    failed = {(r.speed_fps, r.altitude_ft): r.verdict.failed() for r in ev.runs if not r.success}
    assert ev.n_success == len(CORNERS), failed
    # the envelope protection holds, from measured states only
    assert np.nanmax(flown.load_factor) < 8.8
    assert np.degrees(np.nanmax(flown.states[..., 1])) < 30.5
    # the pull-through's elevator is as smooth as the NDI expert's (residual < 1 deg)
    assert max(r.smoothness["elevator_residual_deg"] for r in ev.runs) < 1.0
    # a new flight forgets the last one's samples: the same flight again, bit for bit
    again = rollout(f16, pilot, trims, maneuver="split-s")
    np.testing.assert_array_equal(again.states, flown.states)


def test_estimated_load_factor_follows_the_aircrafts(
    f16: F16, schedule: EffectivenessSchedule
) -> None:
    tp = f16.trim(900.0, 10000.0)
    ctl = INDIRateController(f16, schedule)
    traj = rollout(f16, ExpertPilot(ctl, SplitS()), [tp], n_samples=300)
    est = []
    pilot = ExpertPilot(INDIRateController(f16, schedule), SplitS())
    pilot.reset([tp])
    for i in range(300):
        pilot.act(i * 0.04, traj.states[:, i], traj.controls[:, i])
        est.append(pilot.controller.load_factor[0])  # type: ignore[attr-defined]
    err = np.abs(np.array(est) - traj.load_factor[0])
    assert traj.load_factor.max() > 8.0  # the pull reaches the g limit
    assert np.max(err) < 0.35  # g (measured over thesis56: 0.26 at most, 0.03 RMS)
    near = traj.load_factor[0] > 7.5
    assert np.max(err[near]) < 0.15  # where the limit acts (measured: 0.11)


def test_aircraft_without_step_is_refused_by_name(schedule: EffectivenessSchedule) -> None:
    class Glider:  # has a name and limits, cannot be flown
        name = "glider"
        control_limits = F16().control_limits
        control_units = F16.control_units

    with pytest.raises(MissingStepError, match=r"'glider' lacks .*\bstep\b"):
        identify_schedule(Glider())  # type: ignore[arg-type]
    with pytest.raises(MissingStepError, match="the INDI expert"):
        INDIRateController(Glider(), schedule)  # type: ignore[arg-type]


def test_singular_effectiveness_is_refused(schedule: EffectivenessSchedule) -> None:
    g = np.array(schedule.g_per_v2)
    g[2, 1, :, 2] = 0.0  # the rudder does nothing at one grid point
    with pytest.raises(INDIError, match=r"singular at 500 ft/s, 5000 ft .*1 of 48 grid points"):
        dataclasses.replace(schedule, g_per_v2=g)


def test_a_table_of_another_aircraft_or_file_is_refused(
    schedule: EffectivenessSchedule, tmp_path: Path
) -> None:
    with pytest.raises(INDIError, match=r"identified at xcg 0\.35, the aircraft flies at xcg 0\.3"):
        INDIRateController(F16(xcg=0.3), schedule)
    other = dataclasses.replace(schedule, aircraft="jsbsim:f16:surface")
    with pytest.raises(INDIError, match=r"identified on 'jsbsim:f16:surface'.*not on 'f16'"):
        INDIRateController(F16(), other)
    bad = tmp_path / "t.json"
    bad.write_text("{}")
    with pytest.raises(INDIError, match="not a pilotclone INDI effectiveness table"):
        EffectivenessSchedule.load(bad)
    d = schedule.to_dict()
    d["version"] = 99
    bad.write_text(json.dumps(d))
    with pytest.raises(INDIError, match="table version 99"):
        EffectivenessSchedule.load(bad)
    with pytest.raises(INDIError, match="no effectiveness table at"):
        EffectivenessSchedule.load(tmp_path / "missing.json")
    with pytest.raises(INDIError, match="filter_time_constant_s must be >= 0"):
        INDIConfig(filter_time_constant_s=-0.1)


def test_cli_evaluate_and_demos_fly_the_indi_expert(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PILOTCLONE_INDI_CACHE", str(tmp_path / "cache"))
    args = ["--speeds", "750", "--altitudes", "15000"]
    r = runner.invoke(app, ["evaluate", "--pilot", "expert", "--expert", "indi", *args, "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    assert rep["expert"] == "indi" and rep["pilot"] == "expert (INDI)"
    assert rep["success_rate"] == 1.0
    assert len(list((tmp_path / "cache").glob("f16-*.json"))) == 1
    r = runner.invoke(app, ["demos", "--out", str(tmp_path / "run"), "--expert", "indi", *args])
    assert r.exit_code == 0, r.output
    assert "expert succeeded in 1/1 runs" in r.output
    manifest = json.loads((tmp_path / "run" / "demos" / "manifest.json").read_text())
    assert manifest["spec"]["expert"] == "indi" and manifest["runs"][0]["expert"] == "indi"
    r = runner.invoke(app, ["evaluate", "--expert", "pid", *args])
    assert r.exit_code == 2 and "unknown expert 'pid'; valid: ndi, indi" in r.output
    # the INDI expert goes through the one demonstrations path: 2 worker processes fly the
    # same rows as one process (its table identified once and handed to the workers)
    two = DemoSpec((700.0, 800.0), (14000.0, 16000.0), expert="indi")
    one = generate_demos(two, workers=1, cache_dir=tmp_path / "cache")
    par = generate_demos(two, workers=2, cache_dir=tmp_path / "cache")
    assert par.table.equals(one.table) and [r["expert"] for r in par.runs] == ["indi"] * 2


#: Fast points where the NDI expert's end state suffers in moderate turbulence (heldout72's
#: failures were 775-925 ft/s, 10,700-16,400 ft).
GUSTY = ((775.0, 12000.0), (825.0, 15000.0), (875.0, 16500.0), (925.0, 12000.0),
         (925.0, 10500.0), (875.0, 10500.0))  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1])
def test_indi_rejects_turbulence_the_ndi_expert_does_not(
    f16: F16, schedule: EffectivenessSchedule, seed: int
) -> None:
    """The NDI expert inverts the model without the gust, so the gust's moments are an
    unmodelled disturbance its proportional rate loop only divides by the bandwidth; the INDI
    expert measures the angular acceleration the gust causes and cancels it the next sample.
    In moderate turbulence (both 8-g experts, same seed, same gusts) the INDI's rate-tracking
    error over the last 5 s (level flight after the recovery) is 3-7 times smaller on every
    axis (seed 0: p 1.4 against 6.2 deg/s RMS, r 0.46 against 3.3), and it flies every point,
    where the NDI expert ends one with its body rates over the verdict's 10 deg/s."""
    from pilotclone.sim.disturbances import parse_disturbances
    from pilotclone.sim.experts import guided_expert

    trims = f16.trim_batch([v for v, _ in GUSTY], [h for _, h in GUSTY])
    gusts = parse_disturbances("turbulence-moderate", seed=seed)
    rms, ok = {}, {}
    for name in ("ndi:max-g=8", "indi:max-g=8"):
        pilot = guided_expert(f16, name, schedule=schedule)
        tr = rollout(f16, pilot, trims, maneuver="split-s", disturbance=gusts)
        err = np.degrees(tr.states[:, -125:, 6:9] - tr.reference_rates[:, -125:])
        rms[name] = np.sqrt(np.mean(err**2, axis=(0, 1)))
        ok[name] = sum(
            assess_split_s(tr.time_s, tr.states[i], tr.load_factor[i]).success
            for i in range(len(GUSTY))
        )
    assert np.all(rms["indi:max-g=8"] < 0.5 * rms["ndi:max-g=8"]), rms
    assert rms["indi:max-g=8"][0] < 2.5, rms  # roll rate within 2.5 deg/s RMS
    assert ok["indi:max-g=8"] == len(GUSTY) > ok["ndi:max-g=8"], ok


# --- JSBSim ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def jsb(tmp_path_factory: pytest.TempPathFactory):
    pytest.importorskip("jsbsim")
    return get_aircraft("jsbsim:f16:surface", cache_dir=tmp_path_factory.mktemp("jsbsim-cache"))


@pytest.mark.jsbsim
def test_jsbsim_indi_identifies_tracks_and_flies_the_split_s(jsb) -> None:
    tp = jsb.trim(750.0, 15000.0)
    g, _, _ = identify_points(jsb, [tp])
    truth, _ = jsb.control_effectiveness(tp)  # JSBSim's own one-step acceleration change
    err = np.linalg.norm(g[0] - truth, axis=0) / np.linalg.norm(truth, axis=0)
    assert np.all(err < 0.03), err  # measured: 1.4 % at most
    sched = identify_schedule(jsb, (400.0, 700.0, 1000.0), (5000.0, 20000.0))
    # a pitch-rate step: no actuator on the surface-mode model, the desired 0.25 s shows
    ctl = INDIRateController(jsb, sched)
    jsb.reset(tp.state[None], tp.controls[None])
    ctl.reset(1)
    value, q = math.radians(5.0), []
    for _ in range(40):
        x = np.array(jsb.state)
        ref = np.array([[0.0, value, 0.0]])
        q.append(
            jsb.step(ctl.command(x, np.array(jsb.controls), ref, x[:, 0], tp.controls[:1]), 0.04)[
                0, 7
            ]
        )
    t = np.arange(1, 41) * 0.04
    t63 = t[np.argmax(np.array(q) >= (1 - math.exp(-1)) * value)]
    assert t63 == pytest.approx(1.0 / NDIConfig().bandwidth_rps[1] + 0.04, abs=0.06)
    assert q[-1] == pytest.approx(value, rel=0.03)
    trims = jsb.trim_batch([600.0, 900.0], [20000.0, 10000.0])
    flown = rollout(jsb, ExpertPilot(ctl, SplitS()), trims, maneuver="split-s")
    verdicts = [assess_split_s(flown.time_s, flown.states[i], flown.load_factor[i]) for i in (0, 1)]
    assert all(v.success for v in verdicts), [v.failed() for v in verdicts]


def test_a_pinned_surface_gives_up_its_axis_and_the_others_keep_working() -> None:
    # the native F-16's effectiveness at 750 ft/s (rows p, q, r dot; columns elevator,
    # aileron, rudder; docs/aircraft.md), with a little coupling
    g = np.array([[[0.02, -1.03, 0.15], [-0.25, 0.0, 0.01], [0.0, -0.05, -0.087]]] * 3)
    dv = np.array([[0.3, -2.0, 0.1]] * 3)  # roll right, pull hard
    lo, hi = np.array([-25.0, -21.5, -30.0]), np.array([25.0, 21.5, 30.0])
    free = np.array([[-10.0, 0.0, 0.0]])
    pinned = np.array([[25.0, 0.0, 0.0]])  # elevator at its limit, pushed further
    surf = np.concatenate([free, pinned, np.array([[-25.0, 0.0, 0.0]])])
    du = solve_unpinned(g, dv, surf, lo, hi)
    exact = np.linalg.solve(g, dv[:, :, None])[:, :, 0]
    # nothing pinned (row 0), or a limit the increment moves away from (row 2): the plain solve
    assert np.array_equal(du[[0, 2]], exact[[0, 2]])
    assert exact[1, 0] > 0  # the plain solve would push the elevator past +25
    # row 1: the elevator is held, roll and yaw are still met by aileron and rudder
    assert du[1, 0] == 0.0
    np.testing.assert_allclose((g[1] @ du[1])[[0, 2]], dv[1, [0, 2]], rtol=1e-12)
    assert abs(du[1, 1]) > 0.1
