"""Time to produce a demonstration dataset (trim, fly, assess, write) on this machine."""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict, dataclass

from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
from pilotclone.sim.grids import grid_axes, grid_points


@dataclass(frozen=True)
class DemosBenchResult:
    grid: str
    runs: int
    rows: int
    seconds_workers_1: float
    seconds_workers_2: float
    success_rate: float

    def as_dict(self) -> dict[str, float | str | int]:
        return asdict(self)


def run_demos_benchmark(grid: str = "thesis56") -> DemosBenchResult:
    s, a = grid_points(*grid_axes(grid))
    spec = DemoSpec(tuple(s), tuple(a), grid=grid)
    generate_demos(DemoSpec((750.0,), (15000.0,)))  # compile / warm up
    times = {}
    for w in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = generate_demos(spec, workers=w)
            write_demos(res, d)
            times[w] = time.perf_counter() - t0
    return DemosBenchResult(
        grid, res.n_runs, res.table.num_rows, times[1], times[2], res.success_rate
    )


def format_demos_benchmark(r: DemosBenchResult) -> str:
    return (
        f"{r.grid}: {r.runs} runs, {r.rows:,} rows, expert success {r.success_rate:.0%}\n"
        f"  1 process (kernels threaded over cores): {r.seconds_workers_1:.2f} s\n"
        f"  2 processes:                             {r.seconds_workers_2:.2f} s"
    )
