"""Time transfer fine-tuning (``pilotclone bench transfer``): the target expert flies the
demonstrations once (not timed), then the transfer (last prediction LSTM and head open, the
frozen layers' output computed once), full fine-tuning and training from scratch each run a
few epochs on the same windows; seconds per epoch and for the default schedules
(:class:`~pilotclone.learn.transfer.TransferConfig`: 200 transfer epochs, 20 full, 40 from
scratch)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class TransferBenchResult:
    target: str
    demos: int
    windows: int
    epochs: dict[str, int]
    seconds: dict[str, float]
    seconds_per_epoch: dict[str, float]
    seconds_default_schedule: dict[str, float]

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def run_transfer_benchmark(
    policy: str | Path,
    *,
    target: str = "jsbsim:f16:surface",
    demos: int = 4,
    epochs: int = 20,
    full_epochs: int = 2,
) -> TransferBenchResult:
    """Fly ``demos`` target demonstrations, then time each fine-tuning mode."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
    from pilotclone.data.windows import load_runs
    from pilotclone.learn.transfer import TransferConfig, fine_tune, spread_points, target_expert
    from pilotclone.policy.checkpoint import load_checkpoint

    src = load_checkpoint(policy)
    ac = get_aircraft(target)
    pts = spread_points(demos)
    spec = DemoSpec(
        tuple(p[0] for p in pts), tuple(p[1] for p in pts), aircraft=target,
        expert=target_expert(ac), grid="transfer",
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        write_demos(generate_demos(spec), d)
        runs = load_runs(d, src.config.feature_set, ac.control_limits)
    runs = runs.subset(np.flatnonzero(runs.success))
    plan = {"transfer": epochs, "full": full_epochs, "scratch": full_epochs}
    secs: dict[str, float] = {}
    n_windows = 0
    for mode, n in plan.items():
        t0 = time.perf_counter()
        res = fine_tune(
            None if mode == "scratch" else src, runs, mode=mode, lr=1e-5, epochs=n, template=src
        )
        secs[mode] = time.perf_counter() - t0
        n_windows = int(res.checkpoint.training["n_windows"])
    per = {m: secs[m] / plan[m] for m in plan}
    dflt = TransferConfig()
    schedule = {"transfer": dflt.epochs, "full": dflt.full_epochs, "scratch": dflt.scratch_epochs}
    return TransferBenchResult(
        target, len(runs.run_ids), n_windows, plan, secs, per,
        {m: per[m] * schedule[m] for m in plan},
    )  # fmt: skip


def format_transfer_benchmark(r: TransferBenchResult) -> str:
    lines = [
        f"transfer fine-tuning on {r.target}: {r.demos} demonstrations, {r.windows:,} windows",
        f"{'mode':<10} {'epochs':>6} {'s/epoch':>9} {'default schedule s':>19}",
    ]
    for m in r.epochs:
        lines.append(
            f"{m:<10} {r.epochs[m]:>6} {r.seconds_per_epoch[m]:>9.3f} "
            f"{r.seconds_default_schedule[m]:>19.1f}"
        )
    return "\n".join(lines)


__all__ = ["TransferBenchResult", "format_transfer_benchmark", "run_transfer_benchmark"]
