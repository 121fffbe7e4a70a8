"""The executor abstraction and its local implementation; Ray's absence reported clearly."""

from __future__ import annotations

import operator
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from pilotclone.cli import app
from pilotclone.data.demos import DemoSpec, generate_demos
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.executors import (
    ExecutorError,
    ExecutorUnavailableError,
    LocalExecutor,
    get_executor,
    split_chunks,
)

ONE_POINT = ("--speeds", "750", "--altitudes", "15000")


def test_split_chunks_is_numpy_array_split_and_keeps_every_index_once() -> None:
    for n, k in [(1, 1), (1, 4), (7, 2), (56, 3), (147, 16), (600, 2)]:
        chunks = split_chunks(n, k)
        assert chunks == [c.tolist() for c in np.array_split(np.arange(n), min(n, k))]
        assert [i for c in chunks for i in c] == list(range(n))
        sizes = [len(c) for c in chunks]
        assert max(sizes) - min(sizes) <= 1 and len(chunks) == min(n, k)
    assert split_chunks(5, 0) == [[0, 1, 2, 3, 4]]
    with pytest.raises(ValueError, match="n_items must be >= 1, got 0"):
        split_chunks(0, 2)


def test_unknown_executor_names_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown executor 'dask'; valid: local, ray"):
        get_executor("dask")
    with pytest.raises(ValueError, match="--ray-address goes with --executor ray"):
        get_executor("local", address="ray://x:10001")
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        LocalExecutor(0)


def test_a_lambda_is_refused_on_every_executor_even_in_process() -> None:
    with LocalExecutor(1) as ex, pytest.raises(ExecutorError, match="module-level function"):
        ex.map_chunks(lambda c: c, [1, 2])


@pytest.mark.parametrize("workers", [1, 2])
def test_local_results_come_in_chunk_order_with_the_shared_arguments(workers: int) -> None:
    done: list[tuple[int, int]] = []
    with LocalExecutor(workers) as ex:
        out = ex.map_chunks(
            operator.mul, [3, 1, 4, 1, 5], shared=(10,), progress=lambda d, t: done.append((d, t))
        )
        assert ex.describe() == {"executor": "local", "parallelism": workers}
    assert out == [30, 10, 40, 10, 50]
    assert done == [(k, 5) for k in range(1, 6)]


def test_a_chunk_error_is_raised_as_itself_by_the_pool() -> None:
    # split_chunks(0, c) raises: the worker's ValueError, with its message, reaches the caller
    with LocalExecutor(2) as ex, pytest.raises(ValueError, match="n_items must be >= 1"):
        ex.map_chunks(split_chunks, [2, 3], shared=(0,))


def test_demos_on_a_local_pool_equal_the_in_process_ones_row_for_row() -> None:
    spec = DemoSpec((650.0, 750.0, 850.0), (12000.0, 15000.0, 18000.0), n_samples=120)
    one = generate_demos(spec)
    with LocalExecutor(2) as ex:
        two = generate_demos(spec, executor=ex)
    assert two.table.equals(one.table) and two.runs == one.runs
    assert two.table.num_rows == 3 * 120


def test_without_ray_the_ray_executor_says_how_to_install_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError, as uninstalled
    with pytest.raises(ExecutorUnavailableError, match=r"pip install pilotclone\[ray\]") as e:
        get_executor("ray")
    assert isinstance(e.value, PilotcloneError)
    r = CliRunner().invoke(
        app,
        ["demos", "--out", str(tmp_path / "r"), *ONE_POINT, "--executor", "ray"],
    )
    assert r.exit_code == 2, r.output
    assert "error: the Ray executor (--executor ray) needs Ray" in r.output
    assert "pip install pilotclone[ray]" in r.output
    assert not (tmp_path / "r" / "demos" / "demos.parquet").exists()


def test_the_cli_refuses_an_unknown_executor(tmp_path) -> None:
    r = CliRunner().invoke(
        app,
        ["demos", "--out", str(tmp_path / "r"), *ONE_POINT, "--executor", "slurm"],
    )
    assert r.exit_code == 2 and "unknown executor 'slurm'; valid: local, ray" in r.output


def test_a_disturbed_evaluation_is_not_cut_into_chunks(tmp_path) -> None:
    r = CliRunner().invoke(
        app,
        ["evaluate", *ONE_POINT, "--disturbance", "offsets", "--seed", "1", "--workers", "2"],
    )
    assert r.exit_code == 2, r.output
    assert "--disturbance flies every point in one batch" in r.output
    assert "drop --executor / --workers" in r.output


def test_trajectories_of_chunks_concatenate_in_order_and_refuse_other_pilots() -> None:
    from pilotclone.aircraft import F16
    from pilotclone.evaluate.closed_loop import expert_reference
    from pilotclone.evaluate.parallel import concat_trajectories

    ac = F16()
    trims = ac.trim_batch([650.0, 800.0, 900.0], [12000.0, 15000.0, 18000.0])
    whole = expert_reference(ac, trims)
    parts = [expert_reference(ac, trims[:1]), expert_reference(ac, trims[1:])]
    merged = concat_trajectories(parts)
    for k in ("states", "commands", "controls", "load_factor", "pilot", "expert_label"):
        assert np.array_equal(getattr(merged, k), getattr(whole, k), equal_nan=True), k
    assert merged.meta == whole.meta
    other = parts[1].__class__(**{**parts[1].__dict__, "pilot_names": ("policy",)})
    with pytest.raises(ValueError, match="trajectories of different pilots"):
        concat_trajectories([parts[0], other])


def test_policy_chunks_never_hold_a_single_point_of_a_larger_grid() -> None:
    from pilotclone.evaluate.parallel import MIN_POLICY_CHUNK, policy_chunks

    assert policy_chunks(1, 8) == [[0]]
    assert policy_chunks(6, 4) == [[0, 1], [2, 3], [4, 5]]
    assert policy_chunks(3, 2) == [[0, 1, 2]]
    for n in range(2, 40):
        for k in (1, 2, 3, 8, 64):
            chunks = policy_chunks(n, k)
            assert [i for c in chunks for i in c] == list(range(n))
            assert min(len(c) for c in chunks) >= MIN_POLICY_CHUNK and len(chunks) <= k
