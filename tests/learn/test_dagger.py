"""The DAgger loop: rounds, aggregation, resume, bad input (tiny networks, few points)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pilotclone.aircraft import F16
from pilotclone.data.windows import Runs, load_runs, read_runs
from pilotclone.errors import UnknownNameError
from pilotclone.learn.bc import train
from pilotclone.learn.critical import CriticalErrorFileError, read_critical_error
from pilotclone.learn.dagger import CriticalData, DaggerConfig, DaggerError, run_dagger
from pilotclone.policy import PolicyConfig
from pilotclone.sim.gate import Envelope

NET = PolicyConfig(window=10, hidden=8, pred_hidden=8, max_epochs=1, patience=5,
                   batch_size=256, lr=3e-3)  # fmt: skip
LOOP = {
    "limit_dps": 20.0,
    "max_epochs": 1,
    "train_grid": "650,800@12000",
    "eval_grids": ("700@14000",),
}


@pytest.fixture(scope="module")
def bc_policy(small_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bc") / "train"
    train(small_demos, out, NET, F16().control_limits)
    return out


@pytest.fixture(scope="module")
def one_loop(bc_policy: Path, small_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("loop") / "d"
    run_dagger(bc_policy, small_demos, out, DaggerConfig(iterations=1, **LOOP))
    return out


def _hashes(folder: Path) -> dict[str, object]:
    """The rounds' data (hashed) and manifests (less their timing)."""
    out: dict[str, object] = {}
    for p in sorted((folder / "rounds").glob("round-*")):
        if p.suffix == ".json":
            out[p.name] = {k: v for k, v in json.loads(p.read_text()).items() if k != "seconds"}
        else:
            out[p.name] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def test_limit_dagger_rounds_and_resume(bc_policy: Path, small_demos: Path, tmp_path: Path):
    quick = {**LOOP, "eval_grids": ()}  # rounds and retraining only: no evaluation flights
    cfg = DaggerConfig(iterations=2, **quick)
    full = run_dagger(bc_policy, small_demos, tmp_path / "full", cfg)
    assert [r["iteration"] for r in full.rows] == [0, 1, 2]
    assert full.final_policy.is_file()
    # no evaluation on the training grid here: the final policy is the last iteration's
    final = json.loads((tmp_path / "full" / "final.json").read_text())
    assert final["iteration"] == full.selected == 2 and final["selected_by"] == "last iteration"
    # interrupted after one iteration, then resumed: the same rounds, bit for bit
    run_dagger(bc_policy, small_demos, tmp_path / "cut", DaggerConfig(iterations=1, **quick))
    again = run_dagger(bc_policy, small_demos, tmp_path / "cut", cfg, resume=True)
    assert _hashes(tmp_path / "cut") == _hashes(tmp_path / "full")
    assert [r["labels_aggregated"] for r in again.rows[1:]] == [
        r["labels_aggregated"] for r in full.rows[1:]
    ]
    # the round's aggregated samples are the expert-flown ones plus the lead-in, finite
    t = pq.read_table(tmp_path / "full" / "rounds" / "round-000.parquet").to_pandas()
    man = json.loads((tmp_path / "full" / "rounds" / "round-000.json").read_text())
    assert man["labels_aggregated"] == int(t["train_mask"].sum()) > 0
    assert np.isfinite(t.loc[t["train_mask"], ["vt_fps", "expert_elevator_deg"]]).all().all()
    expert = (t["pilot"] == "expert").to_numpy()
    mask = t["train_mask"].to_numpy()
    assert mask[expert].all()  # every expert-flown sample is aggregated
    lead = mask & ~expert
    assert lead.sum() <= man["hand_overs"] * 25  # at most 1 s before each hand-over


def test_aggregated_rounds_keep_run_keys_apart(one_loop: Path, small_demos: Path) -> None:
    lim = F16().control_limits
    demos = load_runs(small_demos, "thesis18", lim)
    rnd = read_runs(one_loop / "rounds" / "round-000.parquet", "thesis18", lim,
                    round_index=0)  # fmt: skip
    both = Runs.concat([demos, rnd])
    assert len(set(both.keys)) == both.n_runs  # the same run ids, told apart by the round
    assert set(demos.run_ids) & set(rnd.run_ids)
    with pytest.raises(ValueError, match="repeat"):
        Runs.concat([demos, demos])
    split = json.loads((one_loop / "iter-1" / "train" / "split.json").read_text())
    rounds_in = {tuple(k) for k in split["train"] + split["validation"] + split["test"]}
    assert any(k[0] == 0 for k in rounds_in) and any(k[0] == -1 for k in rounds_in)


def test_critical_data_takes_the_lead_in_before_each_hand_over() -> None:
    from pilotclone.sim.trajectory import Trajectory

    n = 100
    pilot = np.zeros((2, n), dtype=np.int8)
    pilot[0, 60:] = 1
    pilot[1, 10:20] = 1
    pilot[1, 50:] = 1
    z = np.zeros((2, n, 13))
    traj = Trajectory(np.arange(n) * 0.04, z, np.zeros((2, n, 4)), np.zeros((2, n, 4)),
                      np.zeros((2, n)), np.zeros((2, n, 3)), pilot, np.zeros((2, n, 4)),
                      ("policy", "expert"))  # fmt: skip
    m = CriticalData(lead_in_s=0.2).select(traj)
    assert np.flatnonzero(m[0]).tolist() == list(range(55, 100))
    assert np.flatnonzero(m[1]).tolist() == list(range(5, 20)) + list(range(45, 100))


def test_bad_requests_are_refused_and_leave_rounds_untouched(
    bc_policy: Path, small_demos: Path, one_loop: Path, tmp_path: Path
) -> None:
    out = one_loop
    before = _hashes(out)
    with pytest.raises(KeyError, match="limit, dagger, dart"):
        DaggerConfig(method="lazy")
    with pytest.raises(DaggerError, match="iterations"):
        DaggerConfig(iterations=0)
    with pytest.raises(DaggerError, match="already holds"):
        run_dagger(bc_policy, small_demos, out, DaggerConfig(iterations=2, **LOOP))
    with pytest.raises(DaggerError, match="another request"):
        other = DaggerConfig(iterations=2, **{**LOOP, "limit_dps": 30.0})
        run_dagger(bc_policy, small_demos, out, other, resume=True)
    with pytest.raises(DaggerError, match="aircraft"):
        run_dagger(bc_policy, small_demos, tmp_path / "x", DaggerConfig(**LOOP), xcg=0.30)
    assert _hashes(out) == before


def test_critical_error_file_of_another_aircraft_or_maneuver(tmp_path: Path) -> None:
    f = tmp_path / "critical_error.json"
    f.write_text(json.dumps({"aircraft": "f16", "maneuver": "loop", "limit_dps": 20.0,
                             "per_phase": {}, "cases": [], "grid": {}}))  # fmt: skip
    with pytest.raises(CriticalErrorFileError, match="maneuver 'loop'"):
        read_critical_error(tmp_path, aircraft="f16", maneuver="split-s")
    with pytest.raises(CriticalErrorFileError, match="aircraft 'f16'"):
        read_critical_error(f, aircraft="c172", maneuver="loop")
    f.write_text("{not json")
    with pytest.raises(CriticalErrorFileError, match="not a valid"):
        read_critical_error(f, aircraft="f16", maneuver="split-s")
    with pytest.raises(CriticalErrorFileError, match="no critical-error file"):
        read_critical_error(tmp_path / "none.json", aircraft="f16", maneuver="split-s")


def test_samples_past_the_physical_range_are_never_targets(tmp_path: Path) -> None:
    """A run whose aircraft left the physical range (here: speed blown up from sample 300,
    finite but meaningless) contributes no targets from there, and no overflow reaches the
    features."""
    import pyarrow as pa

    from pilotclone.data.files import trajectory_table, write_table_atomic
    from pilotclone.evaluate.closed_loop import expert_reference
    from pilotclone.sim.trajectory import Trajectory

    ac = F16()
    tr = expert_reference(ac, ac.trim_batch([700.0, 750.0], [14000.0, 14000.0]))
    x = np.array(tr.states)
    x[0, 300:, 0] = 1e39  # beyond float32
    bad = Trajectory(
        tr.time_s, x, tr.commands, tr.controls, tr.load_factor, tr.reference_rates, tr.pilot,
        tr.expert_label, tr.pilot_names, tr.meta,
    )  # fmt: skip
    t = trajectory_table(bad)
    n = t.num_rows
    t = t.append_column("train_mask", pa.array(np.ones(n, dtype=bool)))
    t = t.append_column("success", pa.array(np.ones(n, dtype=bool)))
    path = write_table_atomic(t, tmp_path / "round-000.parquet", {})
    runs = read_runs(path, "dcm24", ac.control_limits, round_index=0)
    assert runs.mask[0, :300].all() and not runs.mask[0, 300:].any() and runs.mask[1].all()
    assert np.isfinite(runs.features).all()
    assert np.abs(runs.features.astype(np.float32)).max() < 1e6


def test_offset_starts_keep_the_trim_runs_and_perturb_the_copies_seeded() -> None:
    from pilotclone.learn.dagger import offset_starts

    ac = F16()
    trims = ac.trim_batch([650.0, 800.0], [12000.0, 12000.0])
    x0 = np.stack([tp.state for tp in trims])
    runs, perturb = offset_starts(ac, trims, 2, seed=3)
    assert len(runs) == 6 and runs[2] is trims[0] and runs[5] is trims[1]
    x = np.concatenate([x0] * 3)
    y = perturb(0, x)
    assert perturb(1, x) is None  # only the start is moved
    np.testing.assert_array_equal(y[:2], x0)  # the trim points themselves fly too
    d = y[2:] - x[2:]
    assert np.all(np.abs(np.degrees(d[:, 3:6])) <= 5.0 + 1e-9)  # the offsets preset's sizes
    assert np.all(np.abs(np.degrees(d[:, 6:9])) <= 10.0 + 1e-9)
    assert np.all(np.abs(d[:, 0] / x[2:, 0]) <= 0.05 + 1e-12)
    assert np.all(np.abs(d[:, 6:9]).max(axis=1) > 0)  # every copy is moved
    np.testing.assert_array_equal(offset_starts(ac, trims, 2, seed=3)[1](0, x), y)
    assert not np.array_equal(offset_starts(ac, trims, 2, seed=4)[1](0, x), y)


def test_offsets_are_validated() -> None:
    with pytest.raises(DaggerError, match=r"offsets must be an integer 0\.\.16"):
        DaggerConfig(offsets=-1)
    for ref in ("same-time", "nearest"):
        with pytest.raises(DaggerError, match=f"guided gate reference: the {ref} reference"):
            DaggerConfig(offsets=1, reference=ref)


def test_the_envelope_guard_band_is_configured_and_validated() -> None:
    env = DaggerConfig(guard_max_g=8.9, guard_back_g=0.3).envelope()
    assert env.n_g == (Envelope().n_g[0], 8.9) and env.back_n_g == 0.3
    assert env.alpha_deg == Envelope().alpha_deg  # the alpha band is the default's
    assert DaggerConfig().envelope() == Envelope()  # the defaults are the gate's
    with pytest.raises(DaggerError, match=r"guard_max_g -3\.0 .*increasing"):
        DaggerConfig(guard_max_g=-3.0)
    with pytest.raises(DaggerError, match="guard_max_g nan"):
        DaggerConfig(guard_max_g=float("nan"))
    with pytest.raises(DaggerError, match=r"guard_back_g 6\.0: .*empty band"):
        DaggerConfig(guard_back_g=6.0)


def test_the_retrainings_learning_rate_is_the_starting_policys_unless_given(
    one_loop: Path, bc_policy: Path, small_demos: Path, tmp_path: Path
) -> None:
    from pilotclone.policy.checkpoint import load_checkpoint

    kept = load_checkpoint(one_loop / "iter-1" / "train" / "checkpoints" / "best.pt")
    assert kept.config.lr == NET.lr  # lr=None: the starting policy's own
    cfg = DaggerConfig(iterations=1, lr=7e-4, **{**LOOP, "eval_grids": ()})
    run_dagger(bc_policy, small_demos, tmp_path / "d", cfg)
    given = load_checkpoint(tmp_path / "d" / "iter-1" / "train" / "checkpoints" / "best.pt")
    assert given.config.lr == 7e-4
    assert json.loads((tmp_path / "d" / "dagger.json").read_text())["config"]["lr"] == 7e-4
    for bad in (0.0, -1e-3, float("nan"), float("inf")):
        with pytest.raises(DaggerError, match="lr must be a finite number > 0"):
            DaggerConfig(lr=bad)


def test_a_round_with_offsets_flies_every_copy(bc_policy: Path, small_demos: Path, tmp_path):
    out = tmp_path / "d"
    run_dagger(bc_policy, small_demos, out, DaggerConfig(iterations=1, offsets=1, **LOOP))
    man = json.loads((out / "rounds" / "round-000.json").read_text())
    assert man["n_runs"] == 4 and man["offsets"] == 1
    t = pq.read_table(out / "rounds" / "round-000.parquet", columns=["run_id", "vt_fps"])
    first = t.to_pandas().groupby("run_id")["vt_fps"].first().to_numpy()
    assert first[0] == pytest.approx(650.0) and first[1] == pytest.approx(800.0)
    assert not np.allclose(first[2:], [650.0, 800.0])


def test_a_round_flown_in_turbulence_records_it_and_differs_from_calm_air(
    bc_policy: Path, small_demos: Path, one_loop: Path, tmp_path: Path
) -> None:
    cfg = DaggerConfig(iterations=1, round_disturbance="turbulence-moderate", **LOOP)
    out = tmp_path / "turb"
    run_dagger(bc_policy, small_demos, out, cfg)
    man = json.loads((out / "rounds" / "round-000.json").read_text())
    assert man["disturbance"]["names"] == ["turbulence-moderate"]
    assert man["disturbance"]["seed"] == cfg.seed * 1000 + 1  # seeded per round
    calm = json.loads((one_loop / "rounds" / "round-000.json").read_text())
    assert "disturbance" not in calm
    cols = ["run_id", "q_rps", "expert_elevator_deg"]
    gust = pq.read_table(out / "rounds" / "round-000.parquet", columns=cols).to_pandas()
    still = pq.read_table(one_loop / "rounds" / "round-000.parquet", columns=cols).to_pandas()
    assert len(gust) == len(still)
    # the gusts move the aircraft from the first samples on, and the expert answers them
    assert not np.allclose(gust["q_rps"].to_numpy()[:50], still["q_rps"].to_numpy()[:50])
    assert np.isfinite(gust["expert_elevator_deg"]).all()


def test_a_limit_plus_dart_round_holds_both_flights(
    bc_policy: Path, small_demos: Path, tmp_path: Path
) -> None:
    """One round file: the gated runs (their critical data) then the noisy expert's runs from
    the same starts (every sample); the two strategies' labels add up."""
    both = tmp_path / "both"
    run_dagger(
        bc_policy, small_demos, both, DaggerConfig(iterations=1, method="limit+dart", **LOOP)
    )
    man = json.loads((both / "rounds" / "round-000.json").read_text())
    assert man["n_runs"] == 4 and (man["runs_limit"], man["runs_dart"]) == (2, 2)
    assert man["pilot_names"][-1] == "expert+noise" and "expert" in man["pilot_names"]
    t = pq.read_table(both / "rounds" / "round-000.parquet").to_pandas()
    dart = t[t["run_id"] >= 2]
    assert dart["train_mask"].all()  # DART: every sample aggregated
    assert (dart["pilot"] == "expert+noise").all()
    gated = t[t["run_id"] < 2]
    assert set(gated["pilot"]) <= {"policy", "expert"}
    limit = tmp_path / "limit"
    run_dagger(bc_policy, small_demos, limit, DaggerConfig(iterations=1, **LOOP))
    alone = pq.read_table(limit / "rounds" / "round-000.parquet").to_pandas()
    # the gated half is the Limit-DAgger round itself
    assert np.array_equal(gated["train_mask"].to_numpy(), alone["train_mask"].to_numpy())
    assert np.allclose(gated["q_rps"].to_numpy(), alone["q_rps"].to_numpy(), equal_nan=True)
    assert man["labels_aggregated"] == int(alone["train_mask"].sum()) + len(dart)


def test_joined_trajectories_keep_who_flew() -> None:
    from pilotclone.learn.dagger import join_trajectories
    from pilotclone.sim.trajectory import Trajectory

    def traj(b: int, names: tuple[str, ...], who: int, aircraft: str = "f16") -> Trajectory:
        z = np.zeros((b, 3))
        return Trajectory(
            np.arange(3) * 0.04, np.zeros((b, 3, 13)), np.zeros((b, 3, 4)), np.zeros((b, 3, 4)),
            z, np.zeros((b, 3, 3)), np.full((b, 3), who), np.zeros((b, 3, 4)), names,
            {"aircraft": aircraft, "trim_points": [{"i": i} for i in range(b)]},
        )  # fmt: skip

    j = join_trajectories(traj(2, ("learned", "expert"), 1), traj(1, ("expert+noise",), 0))
    assert j.pilot_names == ("learned", "expert", "expert+noise") and j.batch_size == 3
    assert j.pilot[:2].tolist() == [[1] * 3] * 2 and j.pilot[2].tolist() == [2] * 3
    assert len(j.meta["trim_points"]) == 3
    with pytest.raises(ValueError, match="different aircraft"):
        join_trajectories(traj(1, ("expert",), 0), traj(1, ("expert",), 0, "jsbsim:f16"))


def test_only_turbulence_may_blow_in_a_round() -> None:
    for bad in ("sensor-noise", "cg-aft", "offsets", "turbulence-gale", ""):
        with pytest.raises(UnknownNameError, match="valid: none, turbulence-light"):
            DaggerConfig(round_disturbance=bad)


def test_the_pipeline_offers_the_loops_methods_and_round_turbulence() -> None:
    from dataclasses import fields

    from pilotclone.learn.dagger import METHOD_CLASSES, ROUND_DISTURBANCES
    from pilotclone.pipeline.config import DaggerSection

    choices = {f.name: f.metadata.get("choices") for f in fields(DaggerSection)}
    assert (
        tuple(choices["method"])
        == tuple(METHOD_CLASSES)
        == ("limit", "dagger", "dart", "limit+dart")
    )
    assert tuple(choices["turbulence"]) == ("none", *ROUND_DISTURBANCES)


def test_a_dart_round_is_flown_by_the_noisy_expert_throughout(
    bc_policy: Path, small_demos: Path, one_loop: Path, tmp_path: Path
) -> None:
    """DART's rounds are the expert's flights (with noise), every sample labelled: the time
    flown by the expert is all of it; a Limit-DAgger round's is a part."""
    out = tmp_path / "dart"
    run_dagger(bc_policy, small_demos, out, DaggerConfig(iterations=1, method="dart", **LOOP))
    man = json.loads((out / "rounds" / "round-000.json").read_text())
    assert man["pilot_names"] == ["expert+noise"] and man["expert_flown_fraction"] == 1.0
    assert man["labels_aggregated"] == man["samples_flown"]
    gated = json.loads((one_loop / "rounds" / "round-000.json").read_text())
    assert 0.0 <= gated["expert_flown_fraction"] < 1.0


@pytest.fixture(scope="module")
def demos_8g(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three points (LOOP's training points and one between) flown by an expert that holds
    8 g."""
    from pilotclone.data.demos import DemoSpec, generate_demos, write_demos

    out = tmp_path_factory.mktemp("demos8g")
    spec = DemoSpec((650.0, 725.0, 800.0), (12000.0,) * 3, expert="ndi:max-g=8")
    write_demos(generate_demos(spec), out)
    return out


def test_the_loop_labels_with_the_demonstrations_expert(
    bc_policy: Path, demos_8g: Path, tmp_path: Path
) -> None:
    """The rounds are flown and labelled by the demonstrations' expert: with ``ndi:max-g=8``
    the noisy expert of a DART round pulls about half a g less than the default (8.5 g)
    expert does from the same points (the noise adds some 0.4 g to either)."""
    cols = ["an_g", "expert_elevator_deg"]
    top = {}
    for name, demos in (("8g", demos_8g), ("default", None)):
        out = tmp_path / name
        cfg = DaggerConfig(iterations=1, method="dart", **LOOP)
        if demos is None:
            from pilotclone.data.demos import DemoSpec, generate_demos, write_demos

            demos = tmp_path / "demos"
            write_demos(generate_demos(DemoSpec((650.0, 725.0, 800.0), (12000.0,) * 3)), demos)
        run_dagger(bc_policy, demos, out, cfg)
        t = pq.read_table(out / "rounds" / "round-000.parquet", columns=cols)
        top[name] = max(t.column("an_g").to_pylist())
        assert json.loads((out / "dagger.json").read_text())["expert"] == (
            "ndi:max-g=8" if name == "8g" else "ndi"
        )
    assert top["default"] - top["8g"] > 0.3  # measured: 8.42 against 8.88 g


def test_a_policy_of_another_experts_demonstrations_is_refused(
    bc_policy: Path, demos_8g: Path, tmp_path: Path
) -> None:
    from typer.testing import CliRunner

    from pilotclone.cli import app

    out = tmp_path / "d"
    args = ["dagger", "--policy", str(bc_policy), "--demos", str(demos_8g), "--out", str(out),
            "--limit", "20", "--iterations", "1"]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code != 0
    assert "expert: 'ndi' -> 'ndi:max-g=8'" in r.output and not out.exists()


def test_a_new_method_is_one_class_that_the_loop_cli_and_pipeline_take(
    bc_policy: Path, small_demos: Path, tmp_path: Path
) -> None:
    """A method added by registering one class: the loop flies it, `pilotclone dagger
    --method` and the pipeline's `dagger.method` accept it, with no other edit."""
    from typer.testing import CliRunner

    from pilotclone.cli import app
    from pilotclone.learn.dagger import (
        METHOD_CLASSES,
        AllVisited,
        Method,
        RoundSetup,
        register_method,
    )
    from pilotclone.pipeline.config import load_config

    @register_method
    class CleanExpert(Method):
        """The expert alone, without noise: every sample (the demonstrations again)."""

        name = "clean-expert"

        def fly(self, r: RoundSetup):
            traj = r.fly(r.expert)
            return traj, AllVisited().select(traj), {**r.info, "hand_overs": 0}

    try:
        assert DaggerConfig(method="clean-expert").method == "clean-expert"
        assert load_config("quick", overrides=["dagger.method=clean-expert"]).dagger.method == (
            "clean-expert"
        )
        out = tmp_path / "loop"
        args = ["dagger", "--policy", str(bc_policy), "--demos", str(small_demos), "--out",
                str(out), "--method", "clean-expert", "--iterations", "1", "--epochs", "1",
                "--train-grid", "650,800@12000", "--eval-grid", "700@14000"]  # fmt: skip
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        man = json.loads((out / "rounds" / "round-000.json").read_text())
        # the expert flew both training points alone; every sample is a label
        assert man["expert_flown_fraction"] == 1.0 and man["labels_aggregated"] == 2 * 705
    finally:
        METHOD_CLASSES.pop("clean-expert", None)
    with pytest.raises(UnknownNameError, match="valid: limit, dagger, dart, limit\\+dart"):
        DaggerConfig(method="clean-expert")


def test_beta_schedules_are_objects_the_cli_can_choose() -> None:
    exp = DaggerConfig(beta0=0.8, beta_decay=0.5, iterations=4)
    lin = DaggerConfig(beta0=0.8, beta_schedule="linear", iterations=4)
    assert [exp.beta(i) for i in (1, 2, 3)] == [0.8, 0.4, 0.2]
    assert [lin.beta(i) for i in (1, 2, 3, 4)] == pytest.approx([0.8, 0.6, 0.4, 0.2])
    with pytest.raises(UnknownNameError, match="valid: exponential, linear"):
        DaggerConfig(beta_schedule="cosine")
