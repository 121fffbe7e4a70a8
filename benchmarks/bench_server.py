"""Pilot-server benchmark, the same as ``pilotclone bench server``::

    python benchmarks/bench_server.py [--json] [--policy CKPT] [--seconds S]
        [--backend torch|onnxruntime]

Round trip on loopback at 100 Hz (goal p99 < 2 ms), then clients sending at 100, 1,000 and
5,000 frames/s without waiting, to the learned pilot and to the expert (served, superseded,
lost and missed frames, reply ages), S seconds each."""

from __future__ import annotations

import sys

from pilotclone import strictjson
from pilotclone.bench.server import format_server_benchmark, run_server_benchmark

if __name__ == "__main__":
    args = sys.argv[1:]
    ckpt = args[args.index("--policy") + 1] if "--policy" in args else None
    secs = float(args[args.index("--seconds") + 1]) if "--seconds" in args else 10.0
    backend = args[args.index("--backend") + 1] if "--backend" in args else "onnxruntime"
    r = run_server_benchmark(policy=ckpt, backend=backend, latency_seconds=secs, burst_seconds=secs)
    if "--json" in args:
        print(strictjson.dumps(r.as_dict(), indent=2))
    else:
        print(format_server_benchmark(r))
