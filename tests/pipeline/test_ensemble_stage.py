"""The ``ensemble`` stage: ``[ensemble] members = N`` repeats behaviour cloning and the loop
with seeds +1 ... +N-1 and flies the final policies as one. In-process run of the tiny
configuration."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from pilotclone.pipeline import load_config, run_pipeline
from pilotclone.policy.checkpoint import load_checkpoint
from pilotclone.strictjson import loads


def test_members_are_seeded_loops_and_the_ensemble_is_evaluated(tmp_path: Path, tiny: Path) -> None:
    out = tmp_path / "run"
    cfg = load_config("quick", tiny, ["ensemble.members=2"])
    res = run_pipeline(cfg, out, until="ensemble")
    assert {s.name: s.status for s in res.stages}["ensemble"] == "done"
    member = out / "ensemble" / "member-1"
    assert loads((member / "train" / "config.json").read_text())["config"]["seed"] == 1
    assert loads((member / "dagger" / "dagger.json").read_text())["config"]["seed"] == 1
    ens = load_checkpoint(out / "ensemble")
    assert ens.members == 2
    sources = [m["source"] for m in ens.training["ensemble"]["members"]]
    assert sources == [
        str(out / "dagger" / "checkpoints" / "best.pt"),
        str(member / "dagger" / "checkpoints" / "best.pt"),
    ]
    # the ensemble's weights are its members' (member 0: the run's own final policy)
    own = load_checkpoint(out / "dagger")
    for k, v in own.state_dict.items():
        assert torch.equal(ens.state_dict[f"members.0.{k}"], v)
    other = load_checkpoint(member / "dagger")
    assert any(not torch.equal(own.state_dict[k], other.state_dict[k]) for k in own.state_dict)
    ev = loads((out / "ensemble" / "evaluation" / "evaluation.json").read_text())
    (grid,) = ev["grids"].values()
    assert grid["n_runs"] == 1 and np.isfinite(grid["median_command_rmse"])
    # a second run skips it; members = 1 disables it and removes what it left
    again = run_pipeline(cfg, out, until="ensemble")
    assert {s.name: s.status for s in again.stages}["ensemble"] == "skipped"
    # the robustness stage flies it when asked (the ensemble itself is not redone)
    rob = load_config("quick", tiny, ["ensemble.members=2", 'robustness.pilots=["ensemble"]'])
    st = {s.name: s.status for s in run_pipeline(rob, out, until="robustness").stages}
    assert st["ensemble"] == "skipped" and st["robustness"] == "done"
    ev = loads((out / "robustness" / "ensemble-offsets-seed0" / "evaluation.json").read_text())
    assert ev["policy"] == str(out / "ensemble") and ev["disturbance"]
    assert next(iter(ev["grids"].values()))["n_runs"] == 1
    off = run_pipeline(load_config("quick", tiny), out, until="ensemble")
    assert {s.name: s.status for s in off.stages}["ensemble"] == "disabled"
    assert not (out / "ensemble").exists()
