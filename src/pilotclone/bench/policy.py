"""Learned-pilot speed: training time, per-step inference latency, closed-loop rollout time.

Without a checkpoint the benchmark makes its own: it writes the ``thesis56`` demonstrations to
a temporary folder and trains the default network (``epochs`` epochs, or to early stop with
``full=True``). Latency is measured through ``PolicyPilot.act`` (features, window shift and one
forward pass for the batch) on one thread.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from pilotclone.aircraft import F16
from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
from pilotclone.learn.bc import read_metrics, train
from pilotclone.policy import PolicyConfig, PolicyPilot, load_checkpoint
from pilotclone.sim.grids import grid_axes, grid_points
from pilotclone.sim.rollout import rollout


@dataclass(frozen=True)
class PolicyBenchResult:
    train_epochs: int
    train_seconds_per_epoch: float
    train_seconds_total: float
    trained_to_early_stop: bool
    latency_b1_p50_ms: float
    latency_b1_p99_ms: float
    latency_b56_p50_ms: float
    latency_b56_p99_ms: float
    rollout_56_seconds: float
    torch_threads_inference: int

    def as_dict(self) -> dict:
        return asdict(self)


def _latency(pilot: PolicyPilot, trims: list, n: int = 2000) -> tuple[float, float]:
    pilot.reset(trims)
    x = np.stack([tp.state for tp in trims])
    u = np.stack([tp.controls for tp in trims])
    for i in range(20):
        pilot.act(0.04 * (i + 1), x, u)
    ts = []
    for i in range(n):
        t0 = time.perf_counter()
        pilot.act(0.04 * (i + 21), x, u)
        ts.append(time.perf_counter() - t0)
    ts = np.sort(np.array(ts)) * 1e3
    return float(np.percentile(ts, 50)), float(np.percentile(ts, 99))


def run_policy_benchmark(
    *, policy: str | Path | None = None, epochs: int = 2, full: bool = False
) -> PolicyBenchResult:
    ac = F16()
    s, a = grid_points(*grid_axes("thesis56"))
    with tempfile.TemporaryDirectory() as tmp:
        if policy is None:
            write_demos(generate_demos(DemoSpec(tuple(s), tuple(a), grid="thesis56")), tmp)
            cfg = PolicyConfig() if full else PolicyConfig(max_epochs=epochs)
            res = train(tmp, Path(tmp) / "run", cfg, ac.control_limits)
            m = read_metrics(Path(tmp) / "run")
            per_epoch = float(np.mean([r["seconds"] for r in m]))
            n_ep, total = res.epochs, res.seconds
            policy = Path(tmp) / "run"
        else:
            per_epoch, n_ep, total = float("nan"), 0, float("nan")
        ckpt = load_checkpoint(policy)
    trims = ac.trim_batch(s.tolist(), a.tolist())
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        pilot = PolicyPilot(ckpt, ac.control_limits, threads=1)
        b1 = _latency(pilot, trims[:1])
        b56 = _latency(pilot, trims)
        fly = PolicyPilot.for_aircraft(ckpt, ac, threads=1)
        t0 = time.perf_counter()
        rollout(ac, fly, trims)
        roll = time.perf_counter() - t0
    finally:
        torch.set_num_threads(threads)
    return PolicyBenchResult(n_ep, per_epoch, total, full, *b1, *b56, roll, 1)


def format_policy_benchmark(r: PolicyBenchResult) -> str:
    stop = "to early stop" if r.trained_to_early_stop else f"{r.train_epochs} epochs"
    return "\n".join(
        [
            f"training (thesis56, default network): {r.train_seconds_per_epoch:.1f} s/epoch, "
            f"{r.train_seconds_total:.0f} s for {stop}",
            f"per-step inference, 1 thread: batch 1 p50 {r.latency_b1_p50_ms:.3f} ms, "
            f"p99 {r.latency_b1_p99_ms:.3f} ms; batch 56 p50 {r.latency_b56_p50_ms:.2f} ms, "
            f"p99 {r.latency_b56_p99_ms:.2f} ms",
            f"closed-loop rollout, 56 runs x 705 samples: {r.rollout_56_seconds:.1f} s",
        ]
    )
