"""Training-speed benchmark: ``python benchmarks/bench_train.py [--json] [--data RUN]`` (same as
``pilotclone bench train``): each network's windows/s and s/epoch on thesis56 and on an
aggregate of a DAgger loop's size, 1 and 2 threads, with ratios to the thesis network."""

from __future__ import annotations

import sys

from pilotclone import strictjson
from pilotclone.bench.train import format_train_benchmark, run_train_benchmark

if __name__ == "__main__":
    args = sys.argv[1:]
    data = args[args.index("--data") + 1] if "--data" in args else None
    r = run_train_benchmark(data)
    print(
        strictjson.dumps(r.as_dict(), indent=2) if "--json" in args else format_train_benchmark(r)
    )
