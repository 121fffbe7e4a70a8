"""``pilotclone bench sim|demos|policy|dagger``: speed figures, with ratios to peers."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AsJson, GridBench, PolicyBench


@user_errors()
def bench_sim(as_json: AsJson = False) -> None:
    """Native F-16 simulation speed against JSBSim's stock f16, measured in the same run."""
    from pilotclone.bench.sim import format_sim_benchmark, run_sim_benchmark

    r = run_sim_benchmark()
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_sim_benchmark(r))


@user_errors()
def bench_demos(grid: GridBench = "thesis56", as_json: AsJson = False) -> None:
    """Seconds to produce a demonstration dataset (1 and 2 processes)."""
    from pilotclone.bench.demos import format_demos_benchmark, run_demos_benchmark

    r = run_demos_benchmark(grid)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_demos_benchmark(r))


@user_errors()
def bench_executors(
    workers: Annotated[int, typer.Option(help="Workers of the pool and CPUs of Ray.")] = 2,
    grids: Annotated[
        str, typer.Option(help="Grids: thesis56, thesis147, heldout72, grid600 (12 x 50).")
    ] = "thesis56,thesis147,grid600",
    repeat: Annotated[int, typer.Option(help="Timings per grid and executor (best).")] = 1,
    as_json: AsJson = False,
) -> None:
    """Ray executor's overhead against the local pool on demonstration grids (needs Ray)."""
    from pilotclone.bench.executors import format_executors_benchmark, run_executors_benchmark
    from pilotclone.executors import import_ray

    import_ray()  # without Ray: the one-line error naming pip install pilotclone[ray]
    r = run_executors_benchmark(tuple(grids.split(",")), workers=workers, repeat=repeat)
    typer.echo(
        strictjson.dumps(r.as_dict(), indent=2) if as_json else format_executors_benchmark(r)
    )


@user_errors()
def bench_train(
    data: Annotated[
        Path | None,
        typer.Option(help="Demonstration run folder (default: thesis56 flown into a temp dir)."),
    ] = None,
    features: Annotated[str, typer.Option(help="Feature set.")] = "dcm20",
    batches: Annotated[int, typer.Option(help="Measured batches per row (tcn: 4x).")] = 30,
    as_json: AsJson = False,
) -> None:
    """Training speed of each network (windows/s, s/epoch, forward/backward split), 1 and 2
    threads, on thesis56 and on an aggregate of a loop's size, with ratios to lstm-ae."""
    from pilotclone.bench.train import format_train_benchmark, run_train_benchmark

    if batches < 1:
        raise ValueError(f"--batches must be an integer >= 1, got {batches}")
    r = run_train_benchmark(data, feature_set=features, batches_per_measure=batches)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_train_benchmark(r))


@user_errors()
def bench_policy(
    policy: PolicyBench = None,
    full: Annotated[bool, typer.Option(help="Train to early stop (minutes).")] = False,
    as_json: AsJson = False,
) -> None:
    """Training time, per-step inference latency (1 thread) and closed-loop rollout time."""
    from pilotclone.bench.policy import format_policy_benchmark, run_policy_benchmark

    r = run_policy_benchmark(policy=policy, full=full)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_policy_benchmark(r))


@user_errors()
def bench_dagger(
    policy: Annotated[Path, typer.Option(help="Starting policy (checkpoint or training run).")],
    demos: Annotated[Path, typer.Option(help="Run folder with demos/.")],
    grid: GridBench = "thesis56",
    limit: Annotated[float, typer.Option(help="Gate limit, deg/s.")] = 26.0,
    as_json: AsJson = False,
) -> None:
    """Seconds of one Limit-DAgger iteration: simulation and retraining, against 5 minutes."""
    from pilotclone.bench.dagger import format_dagger_benchmark, run_dagger_benchmark

    r = run_dagger_benchmark(policy, demos, grid=grid, limit_dps=limit)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_dagger_benchmark(r))


@user_errors()
def bench_realtime(
    policy: PolicyBench = None,
    features: Annotated[
        str, typer.Option(help="Feature set of the random thesis-size network (no --policy).")
    ] = "dcm24",
    steps: Annotated[int, typer.Option(help="Timed steps per backend.")] = 5000,
    network: Annotated[
        str, typer.Option(help="Network of the random network (no --policy): lstm-ae or tcn.")
    ] = "lstm-ae",
    as_json: AsJson = False,
) -> None:
    """Per-step latency at batch 1, one thread: torch against onnxruntime (goal p99 < 0.5 ms)."""
    from pilotclone.bench.realtime import format_realtime_benchmark, run_realtime_benchmark

    r = run_realtime_benchmark(policy=policy, feature_set=features, steps=steps, network=network)
    typer.echo(strictjson.dumps(r.as_dict()) if as_json else format_realtime_benchmark(r))


@user_errors()
def bench_envs(
    num_envs: Annotated[int, typer.Option(help="Aircraft (sub-environments).")] = 1024,
    sync_steps: Annotated[int, typer.Option(help="Steps timed on both.")] = 5,
    vector_steps: Annotated[int, typer.Option(help="Steps of the longer vector run.")] = 100,
    workload: Annotated[str, typer.Option(help="Actions: expert or random.")] = "expert",
    as_json: AsJson = False,
) -> None:
    """Vector environment steps/s against gymnasium's SyncVectorEnv of the single env."""
    from pilotclone.bench.envs import format_envs_benchmark, run_envs_benchmark

    r = run_envs_benchmark(
        num_envs, sync_steps=sync_steps, vector_steps=vector_steps, workload=workload
    )
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_envs_benchmark(r))


@user_errors()
def bench_server(
    policy: PolicyBench = None,
    seconds: Annotated[
        float, typer.Option(help="Seconds of the latency run and of each rate.")
    ] = 10.0,
    backend: Annotated[str, typer.Option(help="torch or onnxruntime.")] = "onnxruntime",
    rates: Annotated[
        str, typer.Option(help="Client rates, frames/s, comma-separated (each for --seconds).")
    ] = "100,1000,5000",
    as_json: AsJson = False,
) -> None:
    """Pilot server on loopback: round trip at 100 Hz (goal p99 < 2 ms); clients sending at
    each rate without waiting, to the learned pilot and to the expert."""
    from pilotclone.bench.server import format_server_benchmark, run_server_benchmark

    try:
        hz = tuple(float(v) for v in rates.split(","))
    except ValueError:
        raise ValueError(
            f"--rates {rates!r}: comma-separated frames/s, e.g. 100,1000,5000"
        ) from None
    if not hz or not all(0 < v <= 20000 for v in hz) or not 0 < seconds <= 600:
        raise ValueError(
            f"--rates {rates!r} --seconds {seconds:g}: rates in 0..20000 frames/s, seconds "
            "in 0..600"
        )
    r = run_server_benchmark(
        policy=policy, backend=backend, latency_seconds=seconds, burst_seconds=seconds, rates=hz
    )
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_server_benchmark(r))


@user_errors()
def bench_jsbsim(
    aircraft: Annotated[str, typer.Option(help="Stock JSBSim aircraft.")] = "f16",
    steps: Annotated[int, typer.Option(help="JSBSim steps per timing, all aircraft.")] = 20000,
    clock: Annotated[str, typer.Option(help="cpu (this thread's time) or wall.")] = "cpu",
    as_json: AsJson = False,
) -> None:
    """JSBSim adapter steps/s against raw FGFDMExec.run() in the same run (goal overhead < 30 %)."""
    from pilotclone.bench.jsbsim import format_jsbsim_benchmark, run_jsbsim_benchmark

    r = run_jsbsim_benchmark(aircraft, jsbsim_steps=steps, clock=clock)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_jsbsim_benchmark(r))


@user_errors()
def bench_transfer(
    policy: Annotated[Path, typer.Option(help="Source policy (checkpoint or training run).")],
    target: Annotated[str, typer.Option(help="Target aircraft.")] = "jsbsim:f16:surface",
    demos: Annotated[int, typer.Option(help="Target demonstrations.")] = 4,
    as_json: AsJson = False,
) -> None:
    """Seconds of transfer fine-tuning: transfer, full fine-tuning and from scratch per epoch."""
    from pilotclone.bench.transfer import format_transfer_benchmark, run_transfer_benchmark

    r = run_transfer_benchmark(policy, target=target, demos=demos)
    typer.echo(strictjson.dumps(r.as_dict(), indent=2) if as_json else format_transfer_benchmark(r))
