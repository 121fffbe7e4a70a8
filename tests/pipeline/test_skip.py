"""Stage skipping: a second run skips every stage and touches nothing; a changed configuration
value, or a changed output, recomputes that stage and the stages that read it, and no other;
a disabled stage's leftovers go. In-process runs of the tiny configuration."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from pipetools import stamps

from pilotclone.pipeline import load_config, run_pipeline
from pilotclone.pipeline.runner import PipelineResult


def _status(res: PipelineResult) -> dict[str, str]:
    return {s.name: s.status for s in res.stages}


def _mtimes(folder: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_second_run_skips_and_a_change_recomputes_only_downstream(
    tmp_path: Path, tiny: Path
) -> None:
    out = tmp_path / "run"
    cfg = load_config("quick", tiny)
    first = run_pipeline(cfg, out, until="critical")
    assert _status(first) == {"demos": "done", "train": "done", "critical": "done"}
    files = _mtimes(out)
    again = run_pipeline(cfg, out, until="critical")
    assert set(_status(again).values()) == {"skipped"}
    changed = {p for p, t in _mtimes(out).items() if files.get(p) != t}
    assert changed == {str(out / "config.toml")}  # rewritten (the same text); nothing else
    # an output changed since it was stamped: that stage again, with the same result
    crit = out / "critical" / "critical_error.json"
    good = crit.read_bytes()
    crit.write_text("{}")
    res = run_pipeline(cfg, out, until="critical")
    assert _status(res) == {"demos": "skipped", "train": "skipped", "critical": "done"}
    assert res.stages[2].why == "its outputs changed since they were stamped"
    assert crit.read_bytes() == good
    # one value of [train]: train only (critical does not read it)
    before = stamps(out)
    cfg2 = load_config("quick", tiny, ["train.max_epochs=1"])
    res = run_pipeline(cfg2, out, until="critical")
    assert _status(res) == {"demos": "skipped", "train": "done", "critical": "skipped"}
    assert res.stages[1].why == "changed: configuration"
    after = stamps(out)
    assert {k for k in after if after[k] != before[k]} == {"train.stamp.json"}
    assert len((out / "train" / "metrics.jsonl").read_text().splitlines()) == 1
    assert "max_epochs = 1  #" in (out / "config.toml").read_text()


@pytest.mark.slow
def test_changes_recompute_their_downstream_in_the_whole_run(tmp_path: Path, tiny: Path) -> None:
    out = tmp_path / "run"
    cfg = load_config("quick", tiny)
    assert set(_status(run_pipeline(cfg, out)).values()) == {"done", "disabled"}
    assert set(_status(run_pipeline(cfg, out)).values()) == {"skipped", "disabled"}
    # [dagger] is read by the DAgger loop; the evaluations and the report read its policy
    res = run_pipeline(load_config("quick", tiny, ["dagger.epochs=2"]), out)
    assert _status(res) == {
        "demos": "skipped",
        "train": "skipped",
        "critical": "skipped",
        "dagger": "done",
        "baselines": "disabled",
        "evaluate": "done",
        "robustness": "done",
        "report": "done",
    }
    assert res.stages[5].why == "changed: dagger"
    # new demonstrations: everything that reads them, not the critical error
    grid = ["dagger.epochs=2", "demos.grid=700,800@12000,15000"]
    res = run_pipeline(load_config("quick", tiny, grid), out)
    assert _status(res)["critical"] == "skipped"
    assert [s.name for s in res.stages if s.status == "done"] == [
        "demos", "train", "dagger", "evaluate", "robustness", "report",
    ]  # fmt: skip
    # a baseline asked for, then no longer: its folder comes and goes
    base = [*grid, 'baselines.methods=["dart"]']
    res = run_pipeline(load_config("quick", tiny, base), out)
    assert [s.name for s in res.stages if s.status == "done"] == ["baselines", "report"]
    assert (out / "baselines" / "dart" / "final.json").is_file()
    res = run_pipeline(load_config("quick", tiny, grid), out)
    assert _status(res)["baselines"] == "disabled" and not (out / "baselines").exists()
    assert [s.name for s in res.stages if s.status == "done"] == ["report"]
    shutil.rmtree(out)
