"""Real-time inference: per-step latency of the learned pilot on torch and on onnxruntime.

One aircraft (batch 1), one thread for each backend (``torch.set_num_threads(1)``,
onnxruntime ``intra_op_num_threads=1``). Three figures per backend, in milliseconds, p50, p99
and max over ``steps`` timed calls:

* **step**: ``pilot.act`` as a simulator calls it every frame: the features of the state and
  the applied controls, the window shift, one forward pass, the command mapping and clipping
  (:class:`~pilotclone.policy.runtime.WindowedPilot`, shared by both backends);
* **forward**: the forward pass alone on the current window (``pilot.forward_window``);
* **step_cpu**: the CPU time of this thread in each step (``time.thread_time``). Wall-clock
  latency also counts the time the process was not running: on a core shared with other
  processes its p99 is the scheduler's time slice, not the pilot's work, which this figure
  shows. The goal is judged on the wall-clock step.

The network is a checkpoint's, or, without one, the thesis-size network (the default
:class:`~pilotclone.policy.model.PolicyConfig`: a 64-unit LSTM encoder over a 50-sample
window, two 64-unit prediction layers) with seeded random weights; latency does not depend
on the weights' values. The policy is exported to ONNX in a temporary folder by
:func:`~pilotclone.policy.onnx.export_onnx` (which checks parity first). The aircraft holds
its trim state (750 ft/s, 15,000 ft): the work per step does not depend on the state.

The two backends are timed in alternating blocks, so a change in the machine's load during
the run falls on both alike. Goal (issue 10): step p99 below :data:`GOAL_P99_MS` on both.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Issue 10's goal for per-step inference at batch 1 on one thread, ms.
GOAL_P99_MS = 0.5
#: Where the aircraft is held while timing: speed ft/s, altitude ft.
TRIM_POINT = (750.0, 15_000.0)
BACKENDS = ("torch", "onnxruntime")


@dataclass(frozen=True)
class Latency:
    """Percentiles of one timed call, ms."""

    p50_ms: float
    p99_ms: float
    max_ms: float
    mean_ms: float

    @classmethod
    def of(cls, seconds: np.ndarray) -> Latency:
        ms = np.asarray(seconds, dtype=np.float64) * 1e3
        return cls(
            float(np.percentile(ms, 50)),
            float(np.percentile(ms, 99)),
            float(ms.max()),
            float(ms.mean()),
        )


@dataclass(frozen=True)
class RealtimeBenchResult:
    """Latency per backend (``step`` and ``forward``), the network and the verdict."""

    network: str
    policy: str | None
    steps: int
    threads: int
    latency: dict[str, dict[str, Latency]]
    parity_max_abs_diff: float

    @property
    def faster(self) -> str:
        """The backend with the lower median step latency (the p99 of a loaded machine is
        its scheduler's, the same for both)."""
        return min(BACKENDS, key=lambda b: self.latency[b]["step"].p50_ms)

    def meets_goal(self, backend: str) -> bool:
        return self.latency[backend]["step"].p99_ms < GOAL_P99_MS

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "network": self.network,
            "policy": self.policy,
            "steps": self.steps,
            "threads": self.threads,
            "batch": 1,
        }
        for b in BACKENDS:
            for what, lat in self.latency[b].items():
                for k, v in vars(lat).items():
                    d[f"{b}_{what}_{k}"] = v
            d[f"{b}_meets_goal"] = self.meets_goal(b)
        d.update(
            goal_step_p99_ms=GOAL_P99_MS,
            faster=self.faster,
            parity_max_abs_diff=self.parity_max_abs_diff,
        )
        return d


def thesis_size_checkpoint(feature_set: str = "dcm24", seed: int = 0, network: str = "lstm-ae"):
    """A checkpoint of the default-size ``network`` with seeded random weights and a unit
    scaler."""
    import torch

    from pilotclone.data.features import feature_names
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.policy import PolicyCheckpoint, PolicyConfig
    from pilotclone.policy.model import build_model

    cfg = PolicyConfig(feature_set=feature_set, network=network)
    feats = feature_names(feature_set)
    torch.manual_seed(seed)
    model = build_model(len(feats), cfg)
    scaler = MinMaxScaler(np.zeros(len(feats)), np.ones(len(feats)))
    return PolicyCheckpoint(cfg, feats, scaler, model.state_dict())


def _describe(ckpt) -> str:
    c = ckpt.config
    size = (
        f"{c.hidden} channels, head {c.pred_layers}x{c.pred_hidden}"
        if c.network == "tcn"
        else f"encoder {c.encoder_layers}x{c.hidden}, prediction {c.pred_layers}x{c.pred_hidden}"
    )
    net = f"{c.network}, {c.feature_set} ({len(ckpt.features)} features), window {c.window}, {size}"
    return net if ckpt.members == 1 else f"ensemble of {ckpt.members}: {net}"


def _timed(fn: Callable[[], object], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall-clock and this thread's CPU seconds of each of ``n`` calls of ``fn``."""
    wall, cpu = np.empty(n), np.empty(n)
    clock, cpu_clock = time.perf_counter, time.thread_time
    for i in range(n):
        t0, c0 = clock(), cpu_clock()
        fn()
        c1, t1 = cpu_clock(), clock()
        wall[i], cpu[i] = t1 - t0, c1 - c0
    return wall, cpu


def run_realtime_benchmark(
    *,
    policy: str | Path | None = None,
    feature_set: str = "dcm24",
    steps: int = 5000,
    warmup: int = 200,
    blocks: int = 10,
    network: str = "lstm-ae",
) -> RealtimeBenchResult:
    """Time ``steps`` steps and forward passes of each backend (in ``blocks`` alternating
    blocks, after ``warmup`` untimed steps); ``policy`` a checkpoint or training run (the
    seeded default-size ``network`` of ``feature_set`` when None)."""
    import torch

    from pilotclone.aircraft import F16
    from pilotclone.policy.checkpoint import load_checkpoint
    from pilotclone.policy.onnx import OnnxPilot, export_onnx, load_onnx_policy
    from pilotclone.policy.runtime import PolicyPilot

    if steps < blocks or blocks < 1 or warmup < 0:
        raise ValueError(
            f"steps ({steps}) must be >= blocks ({blocks}) >= 1 and warmup ({warmup}) >= 0"
        )
    ckpt = (
        thesis_size_checkpoint(feature_set, network=network)
        if policy is None
        else load_checkpoint(policy)
    )
    ac = F16()
    trims = [ac.trim(*TRIM_POINT)]
    x = np.stack([tp.state for tp in trims])
    u = np.stack([tp.controls for tp in trims])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            exported = export_onnx(ckpt, Path(tmp) / "policy.onnx")
            onnx_policy = load_onnx_policy(exported.path)
        pilots = {
            "torch": PolicyPilot(ckpt, ac.control_limits, threads=1),
            "onnxruntime": OnnxPilot(onnx_policy, ac.control_limits, threads=1),
        }
        clock = {b: 0.04 for b in BACKENDS}

        def step(b: str) -> Callable[[], object]:
            def call() -> object:
                clock[b] += 0.04
                return pilots[b].act(clock[b], x, u)

            return call

        for b, p in pilots.items():
            p.reset(trims)
            for _ in range(warmup):
                step(b)()
        per = [steps // blocks + (1 if i < steps % blocks else 0) for i in range(blocks)]
        times: dict[str, dict[str, list[np.ndarray]]] = {
            b: {"step": [], "forward": [], "step_cpu": []} for b in BACKENDS
        }
        for n in per:
            for b in BACKENDS:
                wall, cpu = _timed(step(b), n)
                times[b]["step"].append(wall)
                times[b]["step_cpu"].append(cpu)
                times[b]["forward"].append(_timed(pilots[b].forward_window, n)[0])
    finally:
        torch.set_num_threads(threads)
    latency = {
        b: {what: Latency.of(np.concatenate(ts)) for what, ts in times[b].items()} for b in BACKENDS
    }
    return RealtimeBenchResult(
        network=_describe(ckpt),
        policy=None if policy is None else str(policy),
        steps=steps,
        threads=1,
        latency=latency,
        parity_max_abs_diff=exported.parity_max_abs_diff,
    )


def format_realtime_benchmark(r: RealtimeBenchResult) -> str:
    src = r.policy or "seeded random weights"
    lines = [
        f"per-step inference at batch 1, one thread, {r.steps} steps: {r.network} ({src})",
        f"{'backend':12s} {'what':8s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}",
    ]
    for b in BACKENDS:
        for what, lat in r.latency[b].items():
            lines.append(f"{b:12s} {what:8s} {lat.p50_ms:8.3f} {lat.p99_ms:8.3f} {lat.max_ms:8.3f}")
    verdict = ", ".join(f"{b} {'met' if r.meets_goal(b) else 'missed'}" for b in BACKENDS)
    other = next(b for b in BACKENDS if b != r.faster)
    fast, slow = r.latency[r.faster]["step"], r.latency[other]["step"]
    lines.append(
        f"goal step p99 < {GOAL_P99_MS} ms: {verdict}; faster: {r.faster} (step p50 "
        f"{slow.p50_ms / fast.p50_ms:.1f}x, p99 {slow.p99_ms / fast.p99_ms:.1f}x lower than "
        f"{other})"
    )
    return "\n".join(lines)
