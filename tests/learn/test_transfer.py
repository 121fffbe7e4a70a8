"""Transfer of a learned pilot to another aircraft (pilotclone.learn.transfer), the flight
context check (pilotclone.policy.context) and the cross-model table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from pilotclone.aircraft import F16
from pilotclone.analysis.compare_models import compare_models, format_table
from pilotclone.cli import app
from pilotclone.data.features import feature_names, scaler_ranges
from pilotclone.data.windows import MinMaxScaler, load_runs
from pilotclone.learn.transfer import (
    OPEN_WITHOUT_GRADIENT,
    TransferConfig,
    TransferError,
    check_controls,
    fine_tune,
    parse_points,
    run_transfer,
    spread_points,
    target_expert,
)
from pilotclone.policy import PolicyConfig
from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint, save_checkpoint
from pilotclone.policy.context import FlightContextError, check_flight_context, flight_context
from pilotclone.policy.model import CompositeLSTMAutoencoder


def _no_constant(name: str):
    raise AssertionError(f"not strict JSON: {name}")


NET = PolicyConfig(feature_set="dcm20", window=10, hidden=8, pred_hidden=8, seed=3)


@pytest.fixture(scope="module")
def source(small_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained small network with a scaler fitted on the native F-16's demonstrations:
    what a transfer starts from (its weights need not fly; the tests check what changes)."""
    runs = load_runs(small_demos, NET.feature_set, F16().control_limits)
    torch.manual_seed(NET.seed)
    model = CompositeLSTMAutoencoder(runs.features.shape[-1], NET)
    scaler = MinMaxScaler.fit(runs.features[runs.mask], fixed=scaler_ranges(NET.feature_set))
    ck = PolicyCheckpoint(
        NET,
        feature_names(NET.feature_set),
        scaler,
        {k: v.clone() for k, v in model.state_dict().items()},
        context=flight_context(F16(), expert="ndi"),
    )
    return save_checkpoint(ck, tmp_path_factory.mktemp("source") / "best.pt")


def test_transfer_changes_only_the_open_tensors(source: Path, small_demos: Path) -> None:
    src = load_checkpoint(source)
    runs = load_runs(small_demos, NET.feature_set, F16().control_limits)
    res = fine_tune(src, runs, mode="transfer", lr=1e-3, epochs=2)
    after = res.checkpoint.state_dict
    open_ = {"predictor.1.weight_ih", "predictor.1.weight_hh", "predictor.1.bias_ih",
             "predictor.1.bias_hh", "head.weight", "head.bias"}  # fmt: skip
    assert set(res.trainable) == open_
    for k, before in src.state_dict.items():
        same = torch.equal(before, after[k])
        if k in open_ and not k.endswith(OPEN_WITHOUT_GRADIENT):
            assert not same, f"{k} is open and did not change"
        else:
            # frozen, or the one-step cell's recurrent weights (they multiply h = 0)
            assert same, f"{k} changed"
    # the fast path (frozen output computed once) flies as the whole network does
    model = res.checkpoint.build()
    full = fine_tune(src, runs, mode="full", lr=1e-3, epochs=1)
    assert set(full.trainable) == set(src.state_dict)
    assert not torch.equal(full.checkpoint.state_dict["encoder.weight_ih_l0"],
                           src.state_dict["encoder.weight_ih_l0"])  # fmt: skip
    x = torch.rand(5, NET.window, runs.features.shape[-1])
    from pilotclone.learn.transfer import _open_head, _prefix_outputs  # noqa: F401

    with torch.no_grad():
        z = model.predictor[0](model.encode(x))[0]
        assert torch.allclose(_open_head(model, z), model.act(x), atol=1e-6)


def test_a_target_with_other_controls_is_refused(source: Path) -> None:
    class ThreeControls(F16):
        control_names = ("throttle", "elevator", "aileron")

    with pytest.raises(TransferError, match=r"policy commands 4 controls .* has 3 \(throttle, "):
        check_controls(load_checkpoint(source), ThreeControls())


def test_context_check_refuses_a_mismatch_unless_told(source: Path) -> None:
    ck = load_checkpoint(source)
    assert check_flight_context(ck, flight_context(F16(), expert="ndi")) == []
    other = {**flight_context(F16(), expert="ndi"), "aircraft": "jsbsim:f16:surface",
             "expert": "indi"}  # fmt: skip
    with pytest.raises(FlightContextError, match="aircraft: 'f16' -> 'jsbsim:f16:surface'"):
        check_flight_context(ck, other)
    diff = check_flight_context(ck, other, allow_mismatch=True)
    assert diff == ["aircraft: 'f16' -> 'jsbsim:f16:surface'", "expert: 'ndi' -> 'indi'"]
    # a checkpoint written before contexts: its aircraft is all that is compared
    old = PolicyCheckpoint(ck.config, ck.features, ck.scaler, ck.state_dict)
    assert check_flight_context(old, {**other, "aircraft": "f16"}) == []


def test_points_spread_and_parse() -> None:
    assert spread_points(1) == [(750.0, 15000.0)]
    assert spread_points(4) == [(675.0, 12500.0), (675.0, 17500.0), (825.0, 17500.0),
                                (825.0, 12500.0)]  # fmt: skip
    assert parse_points("675@12500, 825@17500") == ((675.0, 12500.0), (825.0, 17500.0))
    with pytest.raises(TransferError, match=r"'700-12000' is not SPEED@ALTITUDE"):
        parse_points("700-12000")
    with pytest.raises(Exception, match="unknown variant 'z'"):
        TransferConfig(variants=("a", "z"))
    # variant e trains on its round's labels: never on a held-out grid's
    with pytest.raises(TransferError, match="held-out grid 'heldout72' and train on its"):
        TransferConfig(variants=("a", "e"), dagger_grid="heldout72")
    assert TransferConfig(variants=("e",), eval_grids=("heldout72",)).dagger_grid == "thesis56"
    with pytest.raises(Exception, match="unknown grid 'thesis99'; valid: thesis56"):
        TransferConfig(variants=("e",), dagger_grid="thesis99")


def test_tiny_transfer_end_to_end(source: Path, tmp_path: Path) -> None:
    """1 demonstration, 1 epoch, native F-16 as the target (NDI expert), 2 evaluation points."""
    out = tmp_path / "tr"
    # evaluated on held-out points only: variant e's round still flies thesis56 (2 points)
    cfg = TransferConfig(target="f16", n_demos=1, epochs=1, full_epochs=1, scratch_epochs=1,
                         eval_grids=("heldout72",), eval_every=36,
                         variants=("a", "b", "c", "d", "e"))  # fmt: skip
    res = run_transfer(source, out, cfg)
    rows = {r["variant"]: r for r in res.rows}
    assert set(rows) == {"a", "b", "c", "d", "e"}
    assert rows["a"]["target_samples"] == 705 and rows["c"]["target_samples"] == 0
    # e: the untrained pilot through the gate hands over to the expert, whose labels count
    labels = rows["e"]["expert_labels"]
    assert labels > 0 and rows["e"]["target_samples"] == 705 + labels
    assert (out / "variant-e" / "rounds" / "round-000.json").is_file()
    assert all(r["heldout72_runs"] == 2 and r["heldout72_expert_success"] == 2 for r in res.rows)
    rnd = json.loads((out / "variant-e" / "rounds" / "round-000.json").read_text())
    assert rnd["labels_aggregated"] == labels
    ck = load_checkpoint(out)  # OUT/checkpoints/best.pt: variant a
    assert ck.context["aircraft"] == "f16" and ck.context["expert"] == "ndi"
    assert ck.training["variant"] == "a" and ck.config.lr == 1e-5
    table = json.loads((out / "comparison.json").read_text())
    assert [r["variant"] for r in table["rows"]] == ["a", "b", "c", "d", "e"]
    assert "| a | transfer" in (out / "comparison.md").read_text()
    with pytest.raises(TransferError, match="exists and is not empty"):
        run_transfer(source, out, cfg)


def test_variant_f_runs_the_limit_dagger_loop_on_the_target(source: Path, tmp_path: Path) -> None:
    """a, then the loop (one iteration, one epoch, one training point): its folder, its labels
    counted as target data, the target's flight context; a held-out loop grid is refused."""
    out = tmp_path / "tr"
    # two demonstrations and the round's run: the three runs the retraining's split needs
    cfg = TransferConfig(target="f16", n_demos=2, epochs=1, eval_grids=("heldout72",),
                         eval_every=36, variants=("a", "f"), dagger_grid="600@10000",
                         loop_iterations=1, loop_epochs=1, loop_lr=2e-4)  # fmt: skip
    res = run_transfer(source, out, cfg)
    rows = {r["variant"]: r for r in res.rows}
    loop = out / "variant-f" / "loop"
    summary = json.loads((loop / "summary.json").read_text())
    assert [r["iteration"] for r in summary] == [0, 1]
    # the loop keeps its one iteration (better on the loop's grid than the transferred pilot)
    assert json.loads((loop / "final.json").read_text())["iteration"] == 1
    labels = summary[1]["labels_aggregated"]
    assert labels > 0  # the untrained pilot hands over to the expert
    assert rows["f"]["expert_labels"] == labels and rows["f"]["target_samples"] == 2 * 705 + labels
    assert rows["f"]["heldout72_runs"] == 2 and rows["f"]["heldout72_expert_success"] == 2
    dagger = json.loads((loop / "dagger.json").read_text())
    assert dagger["aircraft"] == "f16" and dagger["config"]["train_grid"] == "600@10000"
    assert dagger["config"]["lr"] == 2e-4  # --loop-lr, not variant a's 1e-5
    assert rows["f"]["lr"] == 2e-4
    assert dagger["config"]["eval_grids"] == ["600@10000"]  # the held-out grid is never flown
    ck = load_checkpoint(out / "variant-f" / "checkpoints" / "best.pt")
    assert ck.context["aircraft"] == "f16" and ck.training["variant"] == "f"
    assert "| f | transfer + the Limit-DAgger loop" in (out / "comparison.md").read_text()
    with pytest.raises(TransferError, match="variant f's Limit-DAgger round would fly"):
        TransferConfig(variants=("f",), dagger_grid="heldout72")
    with pytest.raises(TransferError, match="loop_epochs must be an integer >= 1"):
        TransferConfig(variants=("f",), loop_epochs=0)
    with pytest.raises(TransferError, match="loop_lr must be a finite number > 0"):
        TransferConfig(variants=("f",), loop_lr=0.0)


def test_the_target_expert_keeps_the_sources_load_factor_limit() -> None:
    class Stepped:  # an aircraft that offers no equations of motion (as JSBSim's)
        pass

    f16 = F16()
    assert target_expert(f16) == "ndi" and target_expert(Stepped()) == "indi"  # type: ignore[arg-type]
    # a pilot that learned from an 8-g expert meets the target's expert at 8 g
    assert target_expert(f16, source="ndi:max-g=8") == "ndi:max-g=8"
    assert target_expert(Stepped(), source="ndi:max-g=8") == "indi:max-g=8"  # type: ignore[arg-type]
    assert target_expert(Stepped(), source="indi") == "indi"  # type: ignore[arg-type]
    assert target_expert(Stepped(), source="not-an-expert") == "indi"  # type: ignore[arg-type]
    # an expert asked for is flown as asked
    assert target_expert(Stepped(), "ndi", source="indi:max-g=8") == "ndi"  # type: ignore[arg-type]


def test_compare_models_reproduces_the_textbook_trim() -> None:
    # Stevens & Lewis Table 3.6-3, xcg 0.35, 502 ft/s at sea level: alpha 0.03691 rad,
    # throttle 0.1385, elevator -0.7588 deg
    t = compare_models(["f16"], [502.0], [0.0])
    (row,) = t["aircraft"]["f16"]["rows"]
    assert np.radians(row["trim_alpha_deg"]) == pytest.approx(0.03691, abs=5e-6)
    assert row["trim_throttle"] == pytest.approx(0.1385, abs=6e-5)
    assert row["trim_elevator"] == pytest.approx(-0.7588, abs=6e-5)
    assert t["aircraft"]["f16"]["expert"] == "ndi"
    assert "| 502 | 0 | 2.11 | 0.139 | -0.76 |" in format_table(t)


@pytest.mark.jsbsim
def test_compare_models_cli_on_jsbsim() -> None:
    pytest.importorskip("jsbsim")
    r = CliRunner().invoke(app, ["compare-models", "--aircraft", "f16,jsbsim:f16:surface",
                                 "--speeds", "750", "--altitudes", "15000", "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    t = json.loads(r.output, parse_constant=_no_constant)  # strict JSON
    nat, jsb = (t["aircraft"][n]["rows"][0] for n in ("f16", "jsbsim:f16:surface"))
    assert t["aircraft"]["jsbsim:f16:surface"]["expert"] == "indi"
    for row in (nat, jsb):
        assert row["split_s_success"]
        assert 0.5 < row["trim_alpha_deg"] < 6.0 and 0.0 < row["trim_throttle"] < 1.0
        assert 1000.0 < row["altitude_loss_ft"] < 10000.0 and 3.0 < row["duration_s"] < 20.0
    assert np.sign(nat["trim_elevator"]) == np.sign(jsb["trim_elevator"])


@pytest.mark.jsbsim
def test_tiny_transfer_to_jsbsim_f16(source: Path, tmp_path: Path) -> None:
    pytest.importorskip("jsbsim")
    r = CliRunner().invoke(app, ["transfer", "--policy", str(source), "--out", str(tmp_path / "t"),
                                 "--demos", "1", "--epochs", "1", "--full-epochs", "1",
                                 "--scratch-epochs", "1", "--variants", "a,c", "--grids",
                                 "thesis56", "--every", "28", "--no-figures",
                                 "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    json.loads(r.stdout, parse_constant=_no_constant)  # strict JSON
    ck = load_checkpoint(tmp_path / "t")
    assert ck.context["aircraft"] == "jsbsim:f16:surface" and ck.context["expert"] == "indi"
    r = CliRunner().invoke(app, ["transfer", "--policy", str(source), "--out", str(tmp_path / "u"),
                                 "--target", "jsbsim:f16", "--variants", "q"])  # fmt: skip
    assert r.exit_code != 0 and "unknown variant 'q'" in r.output
    # evaluate flies the transferred pilot on the target, against the target's own expert
    r = CliRunner().invoke(app, ["evaluate", "--policy", str(tmp_path / "t"), "--aircraft",
                                 "jsbsim:f16:surface", "--speeds", "750", "--altitudes",
                                 "15000", "--json"])  # fmt: skip
    assert r.exit_code == 0, r.output
    rep = json.loads(r.output)
    g = next(iter(rep["grids"].values())) if "grids" in rep else rep
    assert g["n_runs"] == 1 and g["expert_success_rate"] == 1.0  # INDI flies its Split-S
