"""Time one Limit-DAgger iteration on a grid: the gated rollouts, the aggregation and round
file, and the warm-start retraining (the evaluation of the iteration is not included)."""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

#: the issue's goal for one iteration on ``thesis56`` on 2 cores, s
GOAL_S = 300.0


@dataclass(frozen=True)
class DaggerBenchResult:
    grid: str
    runs: int
    labels: int
    training_windows: int
    epochs: int
    seconds_simulation: float
    seconds_training: float

    @property
    def seconds_total(self) -> float:
        return self.seconds_simulation + self.seconds_training

    def as_dict(self) -> dict[str, float | str | int]:
        return {**asdict(self), "seconds_total": self.seconds_total, "goal_s": GOAL_S}


def run_dagger_benchmark(
    policy: str | Path, demos: str | Path, *, grid: str = "thesis56", limit_dps: float = 26.0,
    epochs: int = 10,
) -> DaggerBenchResult:  # fmt: skip
    from pilotclone.learn.dagger import DaggerConfig, run_dagger
    from pilotclone.policy.checkpoint import load_checkpoint

    cfg = DaggerConfig(
        iterations=1, limit_dps=limit_dps, max_epochs=epochs, train_grid=grid, eval_grids=()
    )
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run_dagger(policy, demos, Path(d) / "loop", cfg)
        wall = time.perf_counter() - t0
        row = res.rows[-1]
        man = json.loads((Path(d) / "loop" / "rounds" / "round-000.json").read_text())
        loop = Path(d) / "loop"
        training = load_checkpoint(loop / "iter-1" / "train").training
        n_epochs = len((loop / "iter-1" / "train" / "metrics.jsonl").read_text().splitlines())
    sim = float(row["seconds_simulation"])
    return DaggerBenchResult(
        grid, man["n_runs"], man["labels_aggregated"], int(training["n_train_windows"]),
        n_epochs, sim, wall - sim,
    )  # fmt: skip


def format_dagger_benchmark(r: DaggerBenchResult) -> str:
    return (
        f"one Limit-DAgger iteration on {r.grid} ({r.runs} runs, {r.labels:,} labels "
        f"aggregated, {r.training_windows:,} training windows, {r.epochs} epochs)\n"
        f"  simulation (gated rollouts, aggregation, round file): {r.seconds_simulation:7.1f} s\n"
        f"  retraining (warm start) and set-up:                   {r.seconds_training:7.1f} s\n"
        f"  total {r.seconds_total:.1f} s = {r.seconds_total / GOAL_S:.2f} x the 5-minute goal"
    )
