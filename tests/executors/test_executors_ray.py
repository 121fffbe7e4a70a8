"""The Ray executor on a local Ray started here with 2 CPUs: same results as the local one.

Skipped, saying so, when Ray is not installed (``pip install pilotclone[ray]``).
"""

from __future__ import annotations

import json
import operator
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
from pilotclone.executors import RayExecutor, get_executor, split_chunks
from pilotclone.sim.grids import grid_axes, grid_points

ray = pytest.importorskip(
    "ray", reason="Ray is not installed: pip install pilotclone[ray] to test the Ray executor"
)


def test_an_address_where_nothing_listens_is_refused_at_once(tmp_path: Path) -> None:
    # first in the module: before the module's Ray is started (a running Ray is used as is)
    if ray.is_initialized():
        pytest.skip("a Ray is already running in this process")
    opts = ["--executor", "ray", "--ray-address", "ray://127.0.0.1:1"]
    r = CliRunner().invoke(
        app, ["demos", "--out", str(tmp_path), "--speeds", "750", "--altitudes", "15000", *opts]
    )
    assert r.exit_code == 2, r.output
    assert "cannot connect to the Ray cluster at 'ray://127.0.0.1:1'" in r.output
    assert "nothing accepts connections at 127.0.0.1:1" in r.output
    assert not ray.is_initialized() and not (tmp_path / "demos" / "demos.parquet").exists()


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """A local Ray of 2 CPUs for this module (the executors use it as it is)."""
    if ray.is_initialized():
        ray.shutdown()
    ray.init(address="local", num_cpus=2, include_dashboard=False)  # never a running cluster
    yield
    ray.shutdown()


def test_ray_results_come_in_chunk_order_and_ray_stays_up(local_ray: None) -> None:
    done: list[int] = []
    with get_executor("ray") as ex:
        assert isinstance(ex, RayExecutor) and ex.parallelism == 2  # the cluster's CPUs
        out = ex.map_chunks(
            operator.mul, [3, 1, 4, 1, 5], shared=(10,), progress=lambda d, t: done.append(d)
        )
    assert out == [30, 10, 40, 10, 50] and done == [1, 2, 3, 4, 5]
    assert ray.is_initialized()  # a Ray the executor did not start is left running
    assert get_executor("ray", workers=5).parallelism == 5


def test_a_user_error_in_a_ray_task_is_raised_as_itself(local_ray: None) -> None:
    with get_executor("ray") as ex, pytest.raises(ValueError, match="n_items must be >= 1"):
        ex.map_chunks(split_chunks, [2, 3], shared=(0,))


def test_a_small_demonstration_set_on_ray_via_the_cli_equals_the_local_one(
    local_ray: None, tmp_path: Path
) -> None:
    args = ["--speeds", "650,800,900", "--altitudes", "12000,15000"]
    runner = CliRunner()
    for name, extra in [("local", []), ("ray", ["--executor", "ray"])]:
        r = runner.invoke(app, ["demos", "--out", str(tmp_path / name), *args, *extra])
        assert r.exit_code == 0, r.output
    m = {
        n: json.loads((tmp_path / n / "demos" / "manifest.json").read_text())
        for n in ("local", "ray")
    }
    assert m["ray"]["data_sha256"] == m["local"]["data_sha256"]
    assert m["ray"]["runs"] == m["local"]["runs"] and m["ray"]["n_runs"] == 6


def test_thesis147_on_ray_equals_the_local_set_row_for_row(local_ray: None, tmp_path: Path) -> None:
    s, a = grid_points(*grid_axes("thesis147"))
    spec = DemoSpec(tuple(s), tuple(a), grid="thesis147")
    local = generate_demos(spec)
    with get_executor("ray") as ex:
        on_ray = generate_demos(spec, executor=ex)
    assert local.n_runs == 147 and local.table.num_rows == 147 * spec.n_samples
    assert on_ray.table.equals(local.table)  # every row, every column, bit for bit
    assert on_ray.runs == local.runs and on_ray.skipped == local.skipped
    hashes = []
    for name, res in (("local", local), ("ray", on_ray)):
        _, manifest = write_demos(res, tmp_path / name)
        hashes.append(json.loads(manifest.read_text())["data_sha256"])
    assert hashes[0] == hashes[1]


def test_critical_error_on_ray_in_two_chunks_equals_the_one_batch_search(
    local_ray: None, tmp_path: Path
) -> None:
    from pilotclone.aircraft import F16
    from pilotclone.learn.critical import FILE_NAME, search_critical_error
    from pilotclone.sim.grids import resolve_points

    axes = ["--speeds", "650,900", "--altitudes", "15000"]  # two points
    pts = resolve_points(None, axes[1], axes[3])
    ac = F16()
    trims = ac.trim_batch(list(pts.speeds_fps), list(pts.altitudes_ft))
    one = search_critical_error(ac, trims, iterations=2, grid_name=pts.name)
    opts = ["--iterations", "2", "--executor", "ray", "--workers", "2"]
    r = CliRunner().invoke(app, ["critical-error", "--out", str(tmp_path), *axes, *opts])
    assert r.exit_code == 0, r.output
    on_ray = json.loads((tmp_path / FILE_NAME).read_text())
    assert len(on_ray["cases"]) == len(one.cases) == 2 * 5 * 6  # points x phases x directions
    assert on_ray == json.loads(json.dumps(one.to_dict()))  # every case's bracket, the limits


def _tiny_policy(path: Path) -> Path:
    """A small randomly initialised (seeded) network and scaler saved as a policy file."""
    import torch

    from pilotclone.data.features import feature_names
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.policy import CompositeLSTMAutoencoder, PolicyConfig
    from pilotclone.policy.checkpoint import PolicyCheckpoint, save_checkpoint

    cfg = PolicyConfig(feature_set="dcm24", window=10, hidden=12, pred_hidden=12)
    torch.manual_seed(12)
    feats = feature_names(cfg.feature_set)
    model = CompositeLSTMAutoencoder(len(feats), cfg)
    low = np.random.default_rng(12).normal(size=len(feats))
    scaler = MinMaxScaler(low, low + 2.0)
    ck = PolicyCheckpoint(cfg, feats, scaler, model.state_dict(), context={"dt_s": 0.04})
    return save_checkpoint(ck, path)


def test_policy_evaluation_on_ray_in_chunks_equals_the_one_batch_report(
    local_ray: None, tmp_path: Path
) -> None:
    import pyarrow.parquet as pq

    policy = _tiny_policy(tmp_path / "policy.pt")
    axes = ["--speeds", "650,800,900", "--altitudes", "12000,18000"]  # 6 points
    runner = CliRunner()
    reports = {}
    # 4 workers: 3 chunks of 2 points (a chunk of one point would fly torch's batch-1 kernel)
    for name, extra in [("one", []), ("ray", ["--executor", "ray", "--workers", "4"])]:
        save = ["--save", str(tmp_path / name)]
        r = runner.invoke(app, ["evaluate", "--policy", str(policy), *axes, *save, *extra])
        assert r.exit_code == 0, r.output
        reports[name] = json.loads((tmp_path / name / "evaluation.json").read_text())
    # Every run's verdict (success, failed criteria: exactly) and distances, the medians. The
    # network is float32 on torch's CPU kernels, which do not promise the same rounding for a
    # batch of 2 and a batch of 6 on every CPU (on an AMD EPYC the learned pilot's flights
    # differ by 2e-5 ft at most), so the learned pilot's numbers agree to 1e-6 relative (its
    # flown samples also to 1e-4 absolute) and the expert's, numpy and numba, bit for bit.
    _assert_close(reports["ray"], reports["one"])
    assert reports["one"]["grids"]["custom"]["n_runs"] == 6
    for f, rtol in (("custom_policy.parquet", 1e-6), ("custom_expert.parquet", 0.0)):
        a, b = pq.read_table(tmp_path / "ray" / f), pq.read_table(tmp_path / "one" / f)
        assert a.schema == b.schema and a.num_rows == b.num_rows == 6 * 705
        for col in a.schema.names:  # NaN (no reference) where the other has NaN
            x, y = a[col].to_numpy(), b[col].to_numpy()
            if x.dtype.kind == "f" and rtol > 0:
                assert np.allclose(x, y, rtol=rtol, atol=1e-4, equal_nan=True), (f, col)
            else:
                assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (f, col)


def _assert_close(a: object, b: object, where: str = "") -> None:
    """``a == b``, with floats within 1e-6 relative (NaN equal to NaN); the rest exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _assert_close(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert (np.isnan(a) and np.isnan(b)) or np.isclose(a, b, rtol=1e-6, atol=1e-9), (
            where, a, b)  # fmt: skip
    else:
        assert a == b, (where, a, b)


def test_expert_evaluation_on_ray_equals_the_local_one(local_ray: None) -> None:
    args = ["evaluate", "--speeds", "650,900", "--altitudes", "12000,18000", "--json"]
    runner = CliRunner()
    one = runner.invoke(app, args)
    on_ray = runner.invoke(app, [*args, "--executor", "ray"])
    assert one.exit_code == on_ray.exit_code == 0, on_ray.output
    assert json.loads(on_ray.output) == json.loads(one.output)


def test_ensemble_members_on_ray_equal_the_same_loops_on_a_local_pool(
    local_ray: None, tmp_path: Path
) -> None:
    """A two-seed run (members 1 and 2 of a three-member ensemble, one loop per task) on Ray
    and on a local pool of two processes: the same verdicts, the same figures within 1e-6
    relative (docs/executors.md), each member's folder written as a member run here."""
    import shutil

    from pilotclone.pipeline import load_config, run_pipeline
    from pilotclone.pipeline.stages import ExecutorSpec
    from pilotclone.strictjson import loads

    tiny = Path(__file__).parents[1] / "pipeline" / "tiny.toml"
    cfg = load_config("quick", tiny, ["ensemble.members=3"])
    # member 0 (the run's own stages) once; the copy finds them up to date
    run_pipeline(cfg, tmp_path / "local", until="dagger")
    shutil.copytree(tmp_path / "local", tmp_path / "ray")
    runs = {}
    for name, spec in (("local", ExecutorSpec("local", 2)), ("ray", ExecutorSpec("ray", 2))):
        out = tmp_path / name
        res = run_pipeline(cfg, out, until="ensemble", executor=spec)
        status = {s.name: s.status for s in res.stages}
        assert status["ensemble"] == "done" and status["dagger"] == "skipped", status
        runs[name] = out
    for i in (1, 2):
        rows = [
            loads((runs[n] / "ensemble" / f"member-{i}" / "dagger" / "summary.json").read_text())
            for n in ("local", "ray")
        ]
        assert (
            loads(
                (runs["ray"] / "ensemble" / f"member-{i}" / "dagger" / "dagger.json").read_text()
            )["config"]["seed"]
            == i
        )
        for a, b in zip(*rows, strict=True):
            assert {k: v for k, v in a.items() if k.endswith(("_success", "_runs"))} == {
                k: v for k, v in b.items() if k.endswith(("_success", "_runs"))
            }
            for k, v in a.items():
                if isinstance(v, float) and not k.startswith("seconds"):
                    assert b[k] == pytest.approx(v, rel=1e-6, abs=1e-9), k
    evals = [
        loads((runs[n] / "ensemble" / "evaluation" / "evaluation.json").read_text())
        for n in ("local", "ray")
    ]
    ga, gb = (next(iter(e["grids"].values())) for e in evals)
    assert [r["success"] for r in ga["runs"]] == [r["success"] for r in gb["runs"]]
    assert gb["median_command_rmse"] == pytest.approx(ga["median_command_rmse"], rel=1e-6)
