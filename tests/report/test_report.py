"""The report of a tiny complete run (made by the real commands), read back with Python's
HTML parser: every section, every figure embedded and beside the report, the numbers the
commands wrote, nothing loaded from outside; missing parts reported as not run; damaged
files named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from reportparse import embedded_png, parse_report
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.data.files import read_trajectory_table, write_trajectory
from pilotclone.report import SECTIONS, ReportInputError, build_report
from pilotclone.report.figures import PNG_SIGNATURE, read_trajectory

runner = CliRunner()


@pytest.fixture(scope="module")
def tiny_report(tiny_run: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("tiny_report") / "report.html"
    return build_report(tiny_run, out), parse_report(out)


def _json(path: Path):
    return json.loads(path.read_text())


def test_every_section_and_figure_is_there_and_self_contained(tiny_report) -> None:
    res, page = tiny_report
    assert res.problems == []
    assert page.sections == [a for a, _ in SECTIONS]
    # every figure is embedded as a PNG, and is the PNG written beside the report
    assert len(page.images) == len(res.figures) >= 10
    beside = sorted((res.html.parent / "report_figures").glob("*.png"))
    assert beside == res.figures
    by_name = {p.name: p.read_bytes() for p in beside}
    for img in page.images:
        png = embedded_png(img)
        assert png.startswith(PNG_SIGNATURE)
        assert png == by_name[img["data-file"]]
        assert img["alt"]
    # nothing is loaded from anywhere: the only loads are the embedded figures and anchors
    for tag, attr, value in page.loads:
        assert (tag, attr) in (("img", "src"), ("a", "href")), (tag, attr, value[:60])
        assert value.startswith(("data:image/png;base64,", "#")), value[:60]
    assert all(not a.get("src") for a, _ in page.scripts)  # inline scripts only
    assert "link" not in page.tags and "iframe" not in page.tags


def test_stages_say_what_ran(tiny_run: Path, tiny_report) -> None:
    _, page = tiny_report
    stages = page.tables_in("stages")[0]
    status = {r[0]: r[2] for r in stages.rows}
    for done in ("demonstrations", "behaviour cloning", "critical error", "Limit-DAgger",
                 "evaluation"):  # fmt: skip
        assert status[done].startswith("complete"), (done, status[done])
    for missing in ("DAgger", "DART", "transfer", "robustness"):
        assert status[missing] == "not run"
    assert status["demonstrations"] == "complete: 3 runs, expert 3/3"
    final = _json(tiny_run / "dagger" / "final.json")["iteration"]
    assert (
        status["Limit-DAgger"] == f"complete: 1 iteration(s), final policy from iteration {final}"
    )


def test_results_are_the_numbers_the_commands_wrote(tiny_run: Path, tiny_report) -> None:
    _, page = tiny_report
    res = page.table("results", "Closed loop")
    manifest = _json(tiny_run / "demos" / "manifest.json")
    ok = sum(r["success"] for r in manifest["runs"])
    (expert,) = res.rows_where(pilot="expert (guided)")
    assert expert[res.column("success")] == f"{ok}/3 ({100 * ok / 3:.0f}\u00a0%)"
    final = _json(tiny_run / "dagger" / "final.json")["iteration"]
    for it in (0, 1):
        (grid,) = _json(tiny_run / "dagger" / f"iter-{it}" / "evaluation.json").values()
        name = "behaviour cloning" if it == 0 else "Limit-DAgger iteration 1"
        name += " [final]" if it == final else ""
        (row,) = res.rows_where(pilot=name)
        n, k = grid["n_runs"], grid["n_success"]
        assert row[res.column("success")] == f"{k}/{n} ({100 * k / n:.0f}\u00a0%)"
        assert row[res.column("departed")] == str(grid["departed_runs"])
    ev = _json(tiny_run / "evaluation" / "evaluation.json")["grids"]["custom"]
    (row,) = res.rows_where(pilot="evaluated policy (evaluation)")
    # every --speeds/--altitudes grid is "custom": told apart by their folders
    assert row[res.column("grid")] == "custom [evaluation]"
    assert expert[res.column("grid")] == "custom [demonstrations]"
    assert row[res.column("position RMSE (ft)")] == f"{ev['median_position_rmse_ft']:,.4g}"
    # open loop: every training's test MSE
    ol = page.table("results", "Open loop")
    test = _json(tiny_run / "train" / "test_metrics.json")
    (bc,) = ol.rows_where(training="train")
    assert bc[ol.column("best epoch")] == str(test["best_epoch"])
    assert len(ol.rows) == 2  # behaviour cloning and the one retraining


def test_labels_timings_and_failures(tiny_run: Path, tiny_report) -> None:
    _, page = tiny_report
    lab = page.tables_in("labels")[0]
    man = _json(tiny_run / "dagger" / "rounds" / "round-000.json")
    (row,) = lab.rows
    assert row[lab.column("expert labels aggregated")] == f"{man['labels_aggregated']:,}"
    assert row[lab.column("hand-overs")] == f"{man['hand_overs']:,}"
    rows = _json(tiny_run / "demos" / "manifest.json")["n_rows"]
    assert rows == 3 * 705 and f"{rows:,} expert-labelled samples" in page.text("labels")
    tim = page.tables_in("timings")[0]
    metrics = [
        json.loads(x) for x in (tiny_run / "train" / "metrics.jsonl").read_text().splitlines()
    ]
    (row,) = tim.rows_where(stage="train")
    assert float(row[tim.column("seconds")].replace(",", "")) == pytest.approx(
        sum(m["seconds"] for m in metrics), rel=1e-3
    )
    assert tim.rows_where(stage="critical")[0][tim.column("source")] == (
        "not recorded by the command"
    )
    # what failed: the counts of evaluation.json, per criterion
    ev = _json(tiny_run / "evaluation" / "evaluation.json")["grids"]["custom"]
    fails = page.table("failures", "custom [evaluation]: runs that failed")
    col = fails.column("evaluated policy (evaluation)")
    assert fails.rows_where(criterion="runs")[0][col] == str(ev["n_runs"])
    for crit, n in ev["failures_by_criterion"].items():
        assert fails.rows_where(criterion=crit)[0][col] == str(n)


def test_the_3d_view_holds_the_saved_trajectories(tiny_run: Path, tiny_report) -> None:
    _, page = tiny_report
    data = page.json_script("traj3d-data")
    (grid,) = data["grids"]
    ev = _json(tiny_run / "evaluation" / "evaluation.json")["grids"]["custom"]
    assert grid["name"] == "custom" and len(grid["runs"]) == ev["n_runs"]
    traj = read_trajectory(tiny_run / "evaluation" / "custom_expert.parquet")
    for i, run in enumerate(grid["runs"]):
        assert run["success"] == ev["runs"][i]["success"]
        e = np.array(run["expert"])
        assert e.shape == (-(-traj.n_samples // 5), 3)  # every 5th sample, east/north/up
        assert np.array_equal(e[0], [0, 0, 0])
        # the lowest point: the expert's altitude loss, in feet from the start
        loss = traj.states[i, 0, 11] - traj.states[i, ::5, 11].min()
        assert -e[:, 2].min() == pytest.approx(loss, abs=1)


def test_read_trajectory_is_the_inverse_of_write_trajectory(tiny_run: Path, tmp_path: Path):
    src = tiny_run / "evaluation" / "custom_policy.parquet"
    again = write_trajectory(read_trajectory(src), tmp_path / "again.parquet")
    a, ma = read_trajectory_table(src)
    b, mb = read_trajectory_table(again)
    assert a.schema == b.schema and ma == mb
    for name in a.column_names:  # NaN where no one asked the expert: equal too
        x, y = a.column(name).to_numpy(), b.column(name).to_numpy()
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def test_missing_stages_are_not_run(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "only_demos"
    shutil.copytree(tiny_run / "demos", run / "demos")  # no figures/: drawn from the data
    res = build_report(run)
    page = parse_report(res.html)
    assert res.html == run / "report.html" and res.problems == []
    assert page.sections == [a for a, _ in SECTIONS]
    status = {r[0]: r[2] for r in page.tables_in("stages")[0].rows}
    assert status["demonstrations"].startswith("complete")
    assert all(v == "not run" for k, v in status.items() if k != "demonstrations")
    for sec in ("labels", "trajectories-3d"):
        assert "not run" in page.text(sec), sec
    assert len(page.images) == 5  # the four dataset figures and the expert's success map
    # a DAgger loop folder on its own (as `pilotclone dagger --out` leaves it)
    res = build_report(tiny_run / "dagger", tmp_path / "loop.html")
    status = {r[0]: r[2] for r in parse_report(res.html).tables_in("stages")[0].rows}
    assert status["Limit-DAgger"].startswith("complete")
    assert status["demonstrations"] == "not run"


def test_damaged_files_are_named_and_the_rest_is_reported(tiny_run: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    summary = run / "dagger" / "summary.json"
    summary.write_text(summary.read_text()[:40])  # cut short
    (run / "evaluation" / "evaluation.json").write_text('{"policy": "x"}')  # not a report
    res = build_report(run)
    msgs = [str(p) for p in res.problems]
    assert len(msgs) == 2
    assert any(f"{summary}: damaged, not valid JSON" in m for m in msgs)
    assert any("evaluation.json: not an evaluation report" in m and "no 'grids'" in m
               for m in msgs)  # fmt: skip
    page = parse_report(res.html)
    assert page.sections == [a for a, _ in SECTIONS]
    status = {r[0]: r[2] for r in page.tables_in("stages")[0].rows}
    assert status["evaluation"] == "not run" and status["Limit-DAgger"].startswith("complete")
    # the loop's iterations still come from their own evaluation files
    assert page.table("results", "Closed loop").rows_where(pilot="behaviour cloning")
    with pytest.raises(ReportInputError, match=r"summary\.json: damaged, not valid JSON"):
        build_report(run, tmp_path / "strict.html", strict=True)
    assert not (tmp_path / "strict.html").exists()
    # the command: warnings name the files; --strict is an error naming the first
    r = runner.invoke(app, ["report", "--run", str(run), "--out", str(tmp_path / "c.html")])
    assert r.exit_code == 0, r.output
    assert "warning:" in r.output and "summary.json: damaged" in r.output
    r = runner.invoke(app, ["report", "--run", str(run), "--strict"])
    assert r.exit_code == 2 and "error:" in r.output and "summary.json" in r.output


def test_a_new_report_replaces_the_old_figures(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run / "demos", run / "demos")
    shutil.copytree(tiny_run / "figures", run / "figures")
    first = build_report(run)
    stale = first.html.parent / "report_figures" / "old_figure.png"
    stale.write_bytes(PNG_SIGNATURE)
    second = build_report(run)
    assert not stale.exists() and second.figures == first.figures


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        (["--run", "{tmp}/nothing"], "nothing: no such folder"),
        (["--run", "{tmp}"], "holds no output of a pilotclone command"),
        (["--run", "{tmp}", "--out", "{tmp}/r.txt"], "r.txt: the report is an HTML file"),
    ],
)
def test_bad_requests(tmp_path: Path, args: list[str], msg: str) -> None:
    r = runner.invoke(app, ["report", *(a.format(tmp=tmp_path) for a in args)])
    assert r.exit_code == 2
    assert msg in r.output
    assert not (tmp_path / "report.html").exists()


def test_valid_json_of_another_structure_is_named(tiny_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    f = run / "dagger" / "iter-1" / "evaluation.json"
    rep = _json(f)
    for g in rep.values():
        g["runs"] = [1, 2, 3]
    f.write_text(json.dumps(rep))
    res = build_report(run)
    (msg,) = [str(p) for p in res.problems]
    assert msg.startswith(f"{f}: not a DAgger iteration's evaluation (grid ")
    assert "a run without speed_fps, altitude_ft and success" in msg
    res_tab = parse_report(res.html).table("results", "Closed loop")
    assert res_tab.rows_where(pilot="behaviour cloning")  # iteration 0 is still there
    assert not [r for r in res_tab.rows if r[0].startswith("Limit-DAgger iteration 1")]


def test_transfer_and_robustness_evaluations(tiny_run: Path, tmp_path: Path) -> None:
    """An evaluation of another aircraft than the demonstrations' is a transfer, one flown in
    disturbances a robustness evaluation: each in its own row, named by its folder."""
    from pilotclone.sim.disturbances import parse_disturbances

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    for name, change in (
        ("transfer", {"aircraft": "jsbsim:f16"}),
        ("robust", {"disturbance": parse_disturbances("offsets", seed=3).describe()}),
    ):
        shutil.copytree(run / "evaluation", run / name)
        rep = _json(run / name / "evaluation.json")
        (run / name / "evaluation.json").write_text(json.dumps({**rep, **change}))
    res = build_report(run)
    assert res.problems == []
    page = parse_report(res.html)
    status = {r[0]: r[1] for r in page.tables_in("stages")[0].rows}
    assert status["transfer"] == "transfer" and status["robustness"] == "robust"
    res_tab = page.table("results", "Closed loop")
    assert res_tab.rows_where(pilot="transfer (transfer)")
    assert res_tab.rows_where(pilot="robustness (robust)")
    assert "disturbance offsets (seed 3)" in page.text("results")


def test_a_transfer_folder_reports_its_variants_not_its_target_demos(
    tiny_run: Path, tmp_path: Path
) -> None:
    """``pilotclone transfer``'s folder (``transfer.json``): each ``variant-X`` evaluation is a
    transfer evaluation; its ``target/`` demonstrations are the target's, not the run's."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    tdir = run / "transfer" / "jsbsim-f16-surface"
    (tdir / "variant-a").mkdir(parents=True)
    (tdir / "transfer.json").write_text("{}")
    shutil.copytree(run / "demos", tdir / "target" / "demos")
    rep = _json(run / "evaluation" / "evaluation.json")
    (tdir / "variant-a" / "evaluation.json").write_text(
        json.dumps({**rep, "aircraft": "jsbsim:f16:surface"})
    )
    from pilotclone.report.collect import collect_run

    found = collect_run(run)
    assert [d.folder for d in found.demos] == [run]
    kinds = {e.folder.relative_to(run).as_posix(): e.kind for e in found.evaluations}
    assert kinds["transfer/jsbsim-f16-surface/variant-a"] == "transfer"
    assert build_report(run).problems == []


def test_the_goals_table_holds_each_pilot_to_its_goal(tiny_run: Path, tmp_path: Path) -> None:
    """The held-out goals (learned pilot 95 %, transfer 90 %, moderate turbulence and offsets
    90 % each): one row per evaluation of the goal's kind on heldout72; a composed disturbance
    and other grids are not held to them."""
    from pilotclone.sim.disturbances import parse_disturbances

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    rep = _json(run / "evaluation" / "evaluation.json")
    (grid,) = rep["grids"].values()
    n = grid["n_runs"]
    ok_runs = [{**r, "success": True} for r in grid["runs"]]
    bad_runs = [{**r, "success": False} for r in grid["runs"]]
    cases = {
        "evaluation": ({}, ok_runs),
        "transfer": ({"aircraft": "jsbsim:f16"}, bad_runs),
        "turb": ({"disturbance": parse_disturbances("turbulence-moderate").describe()}, ok_runs),
        "off": ({"disturbance": parse_disturbances("offsets", seed=1).describe()}, bad_runs),
        "both": ({"disturbance": parse_disturbances("offsets,turbulence-light").describe()},
                 ok_runs),
    }  # fmt: skip
    for name, (change, runs) in cases.items():
        if name != "evaluation":
            shutil.copytree(run / "evaluation", run / name)
        k = sum(r["success"] for r in runs)
        g = {**grid, "runs": runs, "n_success": k, "success_rate": k / n}
        (run / name / "evaluation.json").write_text(
            json.dumps({**rep, **change, "grids": {"heldout72": g}})
        )
    page = parse_report(build_report(run).html)
    goals = page.table("results", "Goals on heldout72")
    got = {(r[0], r[1]): (r[2], r[3], r[4]) for r in goals.rows}
    all_ok, none_ok = f"{n}/{n} (100\u00a0%)", f"0/{n} (0\u00a0%)"
    assert got == {
        ("learned pilot, held-out points", "evaluated policy (evaluation)"): (all_ok, "95%", "yes"),
        ("transfer, the target's held-out points", "transfer (transfer)"): (none_ok, "90%", "no"),
        ("robustness, moderate turbulence", "robustness (turb)"): (all_ok, "90%", "yes"),
        ("robustness, initial offsets", "robustness (off)"): (none_ok, "90%", "no"),
    }
