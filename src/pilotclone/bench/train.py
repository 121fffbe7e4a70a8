"""Training speed of each network: windows per second, seconds per epoch, and where the time
goes (loading the batch, forward pass and loss, backward pass, optimiser step).

The data are real demonstrations: the expert's ``thesis56`` flights (written to a temporary
folder unless a demonstration run folder is given) and, for the size a DAgger loop's
retraining reaches, the same runs repeated as aggregated rounds (``aggregate_copies`` times;
9 copies of 56 runs of 705 samples are 355,320 windows). Each network trains on each set with
1 and 2 torch threads for ``batches`` batches after ``warmup`` batches; the epoch time is the
set's windows over the measured rate. Ratios are against the thesis network (``lstm-ae``)
measured in the same run, on the same set and threads.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from pilotclone.aircraft import F16
from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
from pilotclone.data.windows import MinMaxScaler, Runs, load_runs
from pilotclone.learn.bc import WindowSet, batch_loss, batches
from pilotclone.policy.model import NETWORKS, PolicyConfig, build_model
from pilotclone.sim.grids import grid_axes, grid_points


@dataclass(frozen=True)
class TrainSpeed:
    network: str
    data: str
    threads: int
    windows: int
    windows_per_s: float
    seconds_per_epoch: float
    #: shares of the measured time: batch loading, forward and loss, backward, optimiser step
    share_load: float
    share_forward: float
    share_backward: float
    share_step: float
    ratio_to_lstm_ae: float | None = None


@dataclass
class TrainBenchResult:
    feature_set: str
    window: int
    batch_size: int
    rows: list[TrainSpeed] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "feature_set": self.feature_set,
            "window": self.window,
            "batch_size": self.batch_size,
            "rows": [asdict(r) for r in self.rows],
        }


def _demos(folder: Path) -> Path:
    s, a = grid_points(*grid_axes("thesis56"))
    write_demos(generate_demos(DemoSpec(tuple(s), tuple(a), grid="thesis56")), folder)
    return folder


def _measure(
    ws: WindowSet, n_features: int, cfg: PolicyConfig, threads: int, n: int, warm: int
) -> tuple[float, tuple[float, float, float, float]]:
    """Windows per second and the (load, forward, backward, step) seconds of ``n`` batches."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = build_model(n_features, cfg)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(0)
    it = batches(model, ws, cfg, gen)
    parts = np.zeros(4)
    windows = 0
    for k in range(warm + n):
        t0 = time.perf_counter()
        try:
            x, idx, tid = next(it)
        except StopIteration:
            it = batches(model, ws, cfg, gen)
            x, idx, tid = next(it)
        t1 = time.perf_counter()
        loss, _, count = batch_loss(model, ws, cfg, x, idx, tid)
        t2 = time.perf_counter()
        opt.zero_grad()
        loss.backward()
        t3 = time.perf_counter()
        opt.step()
        t4 = time.perf_counter()
        if k >= warm:
            parts += (t1 - t0, t2 - t1, t3 - t2, t4 - t3)
            windows += count
    return windows / parts.sum(), tuple(parts / parts.sum())


#: What is measured: a label and the :class:`PolicyConfig` options beside the feature set (the
#: networks at their defaults, and the ``tcn`` as the ``tcn`` profile trains it).
VARIANTS: tuple[tuple[str, dict], ...] = (
    *((net, {"network": net}) for net in NETWORKS),
    ("tcn 8/1024", {"network": "tcn", "chunk": 8, "batch_size": 1024}),
)


def run_train_benchmark(
    demos: str | Path | None = None,
    *,
    feature_set: str = "dcm20",
    variants: tuple[tuple[str, dict], ...] = VARIANTS,
    threads: tuple[int, ...] = (1, 2),
    aggregate_copies: int = 9,
    batches_per_measure: int = 30,
    warmup: int = 3,
) -> TrainBenchResult:
    """Measure every network on ``thesis56`` and on the aggregate-sized set (see module)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(demos) if demos is not None else _demos(Path(tmp) / "demos")
        limits = F16().control_limits
        runs = load_runs(folder, feature_set, limits)
    agg = Runs.concat(
        [runs]
        + [
            replace(runs, rounds=np.full(runs.n_runs, k, dtype=np.int32))
            for k in range(aggregate_copies - 1)
        ]
    )
    scaler = MinMaxScaler.fit(runs.features[runs.mask])
    base = PolicyConfig(feature_set=feature_set)
    sets = {
        f"demos ({runs.n_targets:,} windows)": WindowSet.build(runs, scaler, base.window),
        f"aggregate ({agg.n_targets:,} windows)": WindowSet.build(agg, scaler, base.window),
    }
    result = TrainBenchResult(feature_set, base.window, base.batch_size)
    before = torch.get_num_threads()
    try:
        for data, ws in sets.items():
            for th in threads:
                ref = None
                for label, opts in variants:
                    cfg = PolicyConfig(feature_set=feature_set, **opts)
                    net = cfg.network
                    n = batches_per_measure if net == "lstm-ae" else 4 * batches_per_measure
                    rate, sh = _measure(ws, runs.features.shape[-1], cfg, th, n, warmup)
                    if net == "lstm-ae":
                        ref = rate
                    result.rows.append(
                        TrainSpeed(
                            label,
                            data,
                            th,
                            len(ws),
                            rate,
                            len(ws) / rate,
                            *sh,
                            ratio_to_lstm_ae=None if ref is None else rate / ref,
                        )
                    )
    finally:
        torch.set_num_threads(before)
    return result


def format_train_benchmark(r: TrainBenchResult) -> str:
    lines = [
        f"training speed, features {r.feature_set}, window {r.window}, {r.batch_size} windows "
        "per batch (tcn: chunks of 64 consecutive windows adding up to it; tcn 8/1024: chunks "
        "of 8, 1,024 windows a batch, as the tcn profile trains)",
        f"{'network':<11} {'data':<30} {'thr':>3} {'windows/s':>10} {'s/epoch':>8} "
        f"{'load':>5} {'fwd':>5} {'bwd':>5} {'step':>5} {'x lstm-ae':>9}",
    ]
    for s in r.rows:
        ratio = "" if s.ratio_to_lstm_ae is None else f"{s.ratio_to_lstm_ae:.1f}x"
        lines.append(
            f"{s.network:<11} {s.data:<30} {s.threads:>3} {s.windows_per_s:>10,.0f} "
            f"{s.seconds_per_epoch:>8.1f} {s.share_load:>5.0%} {s.share_forward:>5.0%} "
            f"{s.share_backward:>5.0%} {s.share_step:>5.0%} {ratio:>9}"
        )
    return "\n".join(lines)
