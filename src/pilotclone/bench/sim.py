"""Simulation speed: the native F-16 against JSBSim's stock f16, measured in the same run.

Figures: single-aircraft RK4 steps/s through ``F16.step`` at dt = 0.01 s, batched
aircraft-RK4-steps/s at B = 1,024, and JSBSim ``run()`` steps/s (its default dt = 1/120 s).
AeroBenchVVPython (pure Python) cannot be installed here; its figure is a measurement made
outside this repository on a 2-core CPU machine of this kind (7,500 derivative evaluations/s,
i.e. 1,875 RK4 steps/s at dt = 0.01 s, 18.8x real time), quoted and labelled as such.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from pilotclone.aircraft.f16 import F16

AEROBENCH_PUBLISHED_RK4_STEPS_PER_S = 7500.0 / 4.0  # quoted (module docstring), not measured here
_STEPS_BEFORE_RESET = 1000  # 10 s from trim; the open-loop airframe drifts over minutes


@dataclass(frozen=True)
class SimBenchResult:
    dt_s: float
    batch: int
    single_steps_per_s: float
    batched_aircraft_steps_per_s: float
    jsbsim_steps_per_s: float
    jsbsim_dt_s: float
    single_sim_s_per_wall_s: float
    batched_sim_s_per_wall_s: float
    jsbsim_sim_s_per_wall_s: float
    single_vs_jsbsim: float
    batched_vs_jsbsim: float
    batched_vs_aerobench_published: float
    threads: int

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _steps_per_s(ac: F16, x0: np.ndarray, u0: np.ndarray, n_steps: int, dt: float) -> float:
    """Best of three timings of ``n_steps`` calls of ``step`` (set-up and resets not timed)."""
    best = 0.0
    for _ in range(3):
        elapsed, done = 0.0, 0
        while done < n_steps:
            ac.reset(x0, u0)
            chunk = min(_STEPS_BEFORE_RESET, n_steps - done)
            t0 = time.perf_counter()
            for _ in range(chunk):
                ac.step(u0, dt)
            elapsed += time.perf_counter() - t0
            done += chunk
        best = max(best, n_steps * x0.shape[0] / elapsed)
    return best


def run_sim_benchmark(
    *, batch: int = 1024, single_steps: int = 20000, batched_steps: int = 400, dt: float = 0.01
) -> SimBenchResult:
    import numba

    from pilotclone.aircraft.jsbsim import time_stock_run

    ac = F16()
    tp = ac.trim(750.0, 15000.0)
    x1, u1 = tp.state[None].copy(), tp.controls[None].copy()
    xb, ub = np.tile(tp.state, (batch, 1)), np.tile(tp.controls, (batch, 1))
    _steps_per_s(ac, x1, u1, 10, dt)  # compile / warm up both kernels
    _steps_per_s(ac, xb, ub, 2, dt)
    single = _steps_per_s(ac, x1, u1, single_steps, dt)
    batched = _steps_per_s(ac, xb, ub, batched_steps, dt)
    js = max((time_stock_run("f16", steps=20000) for _ in range(3)), key=lambda r: r.steps_per_s)
    return SimBenchResult(
        dt_s=dt,
        batch=batch,
        single_steps_per_s=single,
        batched_aircraft_steps_per_s=batched,
        jsbsim_steps_per_s=js.steps_per_s,
        jsbsim_dt_s=js.dt_s,
        single_sim_s_per_wall_s=single * dt,
        batched_sim_s_per_wall_s=batched * dt,
        jsbsim_sim_s_per_wall_s=js.realtime_factor,
        single_vs_jsbsim=single / js.steps_per_s,
        batched_vs_jsbsim=batched / js.steps_per_s,
        batched_vs_aerobench_published=batched / AEROBENCH_PUBLISHED_RK4_STEPS_PER_S,
        threads=numba.get_num_threads(),
    )


def format_sim_benchmark(r: SimBenchResult) -> str:
    rows = [
        (
            "native F-16, 1 aircraft (RK4, dt 0.01 s)",
            f"{r.single_steps_per_s:,.0f} steps/s",
            f"{r.single_sim_s_per_wall_s:,.0f}x real time",
            f"{r.single_vs_jsbsim:.2f}x JSBSim",
        ),
        (
            f"native F-16, batch {r.batch}",
            f"{r.batched_aircraft_steps_per_s:,.0f} aircraft-steps/s",
            f"{r.batched_sim_s_per_wall_s:,.0f} aircraft-s per s",
            f"{r.batched_vs_jsbsim:.1f}x JSBSim",
        ),
        (
            f"JSBSim stock f16 run() (dt {r.jsbsim_dt_s:.4f} s)",
            f"{r.jsbsim_steps_per_s:,.0f} steps/s",
            f"{r.jsbsim_sim_s_per_wall_s:,.0f}x real time",
            "1.00x",
        ),
        (
            "AeroBenchVVPython (published, not run here)",
            f"{AEROBENCH_PUBLISHED_RK4_STEPS_PER_S:,.0f} steps/s",
            "",
            f"batch is {r.batched_vs_aerobench_published:,.0f}x",
        ),
    ]
    w = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w[i]) for i, c in enumerate(row)) for row in rows]
    return "\n".join([*lines, f"(numba threads: {r.threads})"])
