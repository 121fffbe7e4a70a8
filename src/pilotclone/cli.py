"""The ``pilotclone`` command line (thin: parses options, calls the library, prints results)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from pilotclone.errors import PilotcloneError

app = typer.Typer(
    help="pilotclone: learn an expert pilot from demonstrations and fly it in closed loop.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
bench_app = typer.Typer(
    help="Benchmarks (speed figures with ratios to peers).", no_args_is_help=True
)
app.add_typer(bench_app, name="bench")
plot_app = typer.Typer(help="Figures from files a command wrote.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")


def _fail(err: Exception) -> None:
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(code=2)


def _floats(text: str, what: str) -> list[float]:
    from pilotclone.sim.grids import parse_values

    try:
        return parse_values(text, what).tolist()
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None


@app.command()
def trim(
    aircraft: Annotated[str, typer.Option(help="Aircraft name.")] = "f16",
    speed: Annotated[float, typer.Option(help="True airspeed, ft/s.")] = 502.0,
    altitude: Annotated[float, typer.Option(help="Altitude, ft.")] = 0.0,
    xcg: Annotated[float, typer.Option(help="Centre of gravity, fraction of chord.")] = 0.35,
    gamma: Annotated[float, typer.Option(help="Flight-path angle, deg.")] = 0.0,
    turn_rate: Annotated[float, typer.Option(help="Coordinated turn rate, deg/s.")] = 0.0,
    pullup_rate: Annotated[float, typer.Option(help="Pull-up rate, deg/s.")] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Trim an aircraft for steady flight and print the controls and state."""
    from pilotclone.aircraft import get_aircraft

    try:
        ac = get_aircraft(aircraft, xcg=xcg)
        tp = ac.trim(
            speed,
            altitude,
            gamma_rad=np.radians(gamma),
            turn_rate_rps=np.radians(turn_rate),
            pullup_rate_rps=np.radians(pullup_rate),
        )
    except (PilotcloneError, ValueError) as e:
        _fail(e)
    d = tp.as_dict()
    if as_json:
        typer.echo(json.dumps(d, indent=2))
        return
    typer.echo(f"trim of {tp.label} (xcg {xcg})")
    for key in (
        "throttle",
        "elevator_deg",
        "aileron_deg",
        "rudder_deg",
        "alpha_rad",
        "beta_rad",
        "phi_rad",
        "theta_rad",
        "power_percent",
        "residual",
    ):
        v = d[key]
        typer.echo(f"  {key:14s} {v:.6g}" if isinstance(v, float) else f"  {key:14s} {v}")


@app.command()
def simulate(
    out: Annotated[Path, typer.Option(help="Output folder for trajectory.parquet and the figure.")],
    aircraft: Annotated[str, typer.Option(help="Aircraft name.")] = "f16",
    speeds: Annotated[
        str, typer.Option(help="Trim speeds, ft/s: list or start:stop:step.")
    ] = "750",
    altitudes: Annotated[str, typer.Option(help="Trim altitudes, ft.")] = "15000",
    xcg: Annotated[float, typer.Option(help="Centre of gravity, fraction of chord.")] = 0.35,
    inp: Annotated[str, typer.Option("--input", help="hold, doublet, or csv.")] = "doublet",
    surface: Annotated[str, typer.Option(help="Doublet surface.")] = "elevator",
    amplitude: Annotated[float, typer.Option(help="Doublet amplitude (deg, or throttle).")] = 2.0,
    start: Annotated[float, typer.Option(help="Doublet start, s.")] = 1.0,
    width: Annotated[float, typer.Option(help="Doublet half-width, s.")] = 1.0,
    commands: Annotated[Path | None, typer.Option(help="CSV of commands (--input csv).")] = None,
    duration: Annotated[float, typer.Option(help="Simulated time, s.")] = 10.0,
    dt: Annotated[float, typer.Option(help="Integration step, s.")] = 0.01,
) -> None:
    """Fly an open-loop input from trim points; write the trajectory (Parquet) and a figure."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.data import write_trajectory
    from pilotclone.evaluate.plots import plot_states_and_controls
    from pilotclone.sim import OpenLoopInput, fly_open_loop

    try:
        ac = get_aircraft(aircraft, xcg=xcg)
        if inp == "csv":
            if commands is None:
                raise typer.BadParameter("--input csv needs --commands FILE")
            spec = OpenLoopInput.from_csv(commands)
        else:
            spec = OpenLoopInput(
                kind=inp, surface=surface, amplitude=amplitude, start_s=start, width_s=width
            )
        trims = ac.trim_grid(_floats(speeds, "--speeds"), _floats(altitudes, "--altitudes"))
        traj = fly_open_loop(ac, trims, spec, duration_s=duration, dt_s=dt)
    except (PilotcloneError, ValueError, OSError) as e:
        _fail(e)
    out.mkdir(parents=True, exist_ok=True)
    p = write_trajectory(traj, out / "trajectory.parquet")
    f = plot_states_and_controls(traj, out / "states_controls.png")
    typer.echo(f"{traj.batch_size} run(s), {traj.n_samples} samples each -> {p}, {f}")


def _points(grid: str | None, speeds: str | None, altitudes: str | None) -> tuple[list, list, str]:
    """Trim points from a named grid or from --speeds x --altitudes."""
    from pilotclone.sim.grids import grid_axes, grid_points, parse_values

    if speeds is not None or altitudes is not None:
        if speeds is None or altitudes is None:
            raise typer.BadParameter("give both --speeds and --altitudes (or a --grid)")
        try:
            s_ax, a_ax = parse_values(speeds, "--speeds"), parse_values(altitudes, "--altitudes")
        except ValueError as e:
            raise typer.BadParameter(str(e)) from None
        name = "custom"
    else:
        name = grid or "thesis56"
        s_ax, a_ax = grid_axes(name)
    s, a = grid_points(s_ax, a_ax)
    return s.tolist(), a.tolist(), name


def _fly_expert(
    aircraft: str,
    xcg: float,
    maneuver: str,
    mode: str,
    rates: Path | None,
    grid: str | None,
    speeds: str | None,
    altitudes: str | None,
    workers: int,
    strict: bool,
    quiet: bool = False,
):
    from rich.progress import Progress

    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.demos import DemoSpec, generate_demos
    from pilotclone.maneuvers.replay import RateProfile

    get_aircraft(aircraft)  # unknown names fail here, before any work
    if rates is not None:
        RateProfile.from_csv(rates)  # a malformed profile fails before any work
        if mode != "replay":
            raise typer.BadParameter("--rates FILE is a replay profile: use it with --mode replay")
    s, a, name = _points(grid, speeds, altitudes)
    spec = DemoSpec(
        tuple(s),
        tuple(a),
        aircraft=aircraft,
        xcg=xcg,
        maneuver=maneuver,
        mode=mode,
        rates_csv=str(rates) if rates else None,
        grid=name,
    )
    with Progress(disable=quiet, transient=True) as bar:
        task = bar.add_task(f"{maneuver} ({mode}) from {len(s)} trim points", total=None)

        def tick(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return generate_demos(spec, workers=workers, strict=strict, progress=tick)


@app.command()
def demos(
    out: Annotated[Path, typer.Option(help="Run folder; the dataset goes to OUT/demos/.")],
    aircraft: Annotated[str, typer.Option(help="Aircraft name.")] = "f16",
    maneuver: Annotated[str, typer.Option(help="Maneuver: split-s.")] = "split-s",
    mode: Annotated[
        str, typer.Option(help="guided (attitude feedback) or replay (rates).")
    ] = "guided",
    rates: Annotated[
        Path | None, typer.Option(help="Replay rate CSV: time_s,p_dps,q_dps,r_dps.")
    ] = None,
    grid: Annotated[str | None, typer.Option(help="Named grid: thesis56, thesis147.")] = None,
    speeds: Annotated[
        str | None, typer.Option(help="Speeds ft/s (list or start:stop:step).")
    ] = None,
    altitudes: Annotated[str | None, typer.Option(help="Altitudes ft (list or range).")] = None,
    xcg: Annotated[float, typer.Option(help="Centre of gravity, fraction of chord.")] = 0.35,
    workers: Annotated[int, typer.Option(help="Processes to fly the grid with.")] = 1,
    strict: Annotated[bool, typer.Option(help="Fail on a point that cannot be trimmed.")] = False,
) -> None:
    """Fly the expert from every trim point of a grid and write the demonstration dataset."""
    from pilotclone.data.demos import write_demos

    try:
        res = _fly_expert(
            aircraft, xcg, maneuver, mode, rates, grid, speeds, altitudes, workers, strict
        )
    except (PilotcloneError, ValueError, OSError) as e:
        _fail(e)
    for sk in res.skipped:
        typer.echo(f"skipped: {sk['error']}", err=True)
    data, manifest = write_demos(res, out)
    failed = [(r["speed_fps"], r["altitude_ft"], r["failed"]) for r in res.runs if not r["success"]]
    typer.echo(
        f"{res.n_runs} runs x {res.spec.n_samples} samples = {res.table.num_rows} rows -> {data}"
    )
    ok = res.n_runs - len(failed)
    typer.echo(f"expert succeeded in {ok}/{res.n_runs} runs")
    if failed:
        typer.echo(f"failed runs (kept, flagged success=false): {failed}")
    typer.echo(f"manifest: {manifest}")


@plot_app.command("demos")
def plot_demos_cmd(
    run_dir: Annotated[Path, typer.Argument(help="Run folder written by `pilotclone demos`.")],
) -> None:
    """Dataset figures (thesis Figs. 3.2-3.4 and 3-D trajectories) into RUN_DIR/figures/."""
    from pilotclone.data.demos import load_manifest
    from pilotclone.evaluate.plots import plot_demos

    try:
        load_manifest(run_dir)
    except PilotcloneError as e:
        _fail(e)
    for p in plot_demos(run_dir / "demos" / "demos.parquet", run_dir / "figures"):
        typer.echo(str(p))


@app.command()
def train(
    data: Annotated[Path, typer.Option(help="Run folder with demos/ (from `pilotclone demos`).")],
    out: Annotated[Path, typer.Option(help="Training run folder to write.")],
    features: Annotated[
        str, typer.Option(help="Feature set: thesis18 or invariant20.")
    ] = "thesis18",
    window: Annotated[int, typer.Option(help="Window length, samples.")] = 50,
    hidden: Annotated[int, typer.Option(help="Encoder LSTM units.")] = 64,
    pred_layers: Annotated[int, typer.Option(help="Prediction-branch LSTM layers.")] = 2,
    max_epochs: Annotated[int, typer.Option(help="Epoch limit.")] = 40,
    patience: Annotated[int, typer.Option(help="Early-stopping patience, epochs.")] = 6,
    batch_size: Annotated[int, typer.Option(help="Windows per batch.")] = 256,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 1e-3,
    seed: Annotated[int, typer.Option(help="Seed of initialisation and shuffling.")] = 0,
    include_failed: Annotated[
        bool, typer.Option(help="Train on runs the expert failed too.")
    ] = False,
    resume: Annotated[bool, typer.Option(help="Continue the run in OUT.")] = False,
) -> None:
    """Behaviour cloning: train the composite LSTM autoencoder on demonstrations."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.demos import load_manifest
    from pilotclone.evaluate.plots import plot_training_curves
    from pilotclone.learn.bc import read_metrics
    from pilotclone.learn.bc import train as run_training
    from pilotclone.policy import PolicyConfig

    try:
        manifest = load_manifest(data)
        cfg = PolicyConfig(
            feature_set=features,
            window=window,
            hidden=hidden,
            pred_layers=pred_layers,
            max_epochs=max_epochs,
            patience=patience,
            batch_size=batch_size,
            lr=lr,
            seed=seed,
            include_failed=include_failed,
        )
        limits = get_aircraft(manifest["spec"]["aircraft"]).control_limits
        cols = [
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
        ]
        with Progress(*cols, transient=True) as bar:
            task = bar.add_task("training", total=max_epochs, info="")

            def tick(epoch: int, total: int, rec: dict) -> None:
                bar.update(task, completed=epoch, info=f"epoch {epoch} val {rec['val_loss']:.5f}")

            res = run_training(data, out, cfg, limits, resume=resume, progress=tick)
    except (PilotcloneError, ValueError, OSError) as e:
        _fail(e)
    if res.excluded_failed:
        typer.echo(
            f"left out {res.excluded_failed} run(s) the expert failed (--include-failed "
            "to keep them)"
        )
    fig = plot_training_curves(read_metrics(out), out / "figures" / "mse_per_actuator.png")
    typer.echo(
        f"{res.epochs} epochs in {res.seconds:.0f} s; best epoch {res.best_epoch}, validation "
        f"loss {res.best_val_loss:.5f} (initial {res.initial_val_loss:.5f})\n"
        f"test-split MSE per actuator: "
        + ", ".join(f"{k} {v:.5f}" for k, v in res.test["mse"].items())
        + f"\nbest checkpoint: {out / 'checkpoints' / 'best.pt'}; curves: {fig}"
    )


@app.command()
def evaluate(
    pilot: Annotated[str, typer.Option(help="Pilot to fly: expert (or give --policy).")] = "expert",
    policy: Annotated[
        Path | None, typer.Option(help="Checkpoint, or a training run folder.")
    ] = None,
    aircraft: Annotated[str, typer.Option(help="Aircraft name.")] = "f16",
    maneuver: Annotated[str, typer.Option(help="Maneuver: split-s.")] = "split-s",
    mode: Annotated[str, typer.Option(help="Expert mode: guided or replay.")] = "guided",
    rates: Annotated[Path | None, typer.Option(help="Replay rate CSV.")] = None,
    grid: Annotated[str | None, typer.Option(help="Named grid.")] = None,
    speeds: Annotated[str | None, typer.Option(help="Speeds ft/s.")] = None,
    altitudes: Annotated[str | None, typer.Option(help="Altitudes ft.")] = None,
    xcg: Annotated[float, typer.Option(help="Centre of gravity.")] = 0.35,
    save: Annotated[
        Path | None, typer.Option(help="Write flown runs (Parquet) and figures here.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Fly a pilot at trim points and print the maneuver verdicts (and, for a learned
    policy, its distance to the expert from the same points)."""
    if policy is not None:
        _evaluate_policy(policy, aircraft, xcg, grid, speeds, altitudes, save, as_json)
        return
    from pilotclone.data.demos import write_demos

    if pilot != "expert":
        _fail(ValueError(f"unknown pilot {pilot!r}; valid: expert, or --policy CKPT"))
    try:
        res = _fly_expert(
            aircraft, xcg, maneuver, mode, rates, grid, speeds, altitudes, 1, False, quiet=as_json
        )
    except (PilotcloneError, ValueError, OSError) as e:
        _fail(e)
    if save is not None:
        write_demos(res, save)
    report = {
        "pilot": pilot,
        "aircraft": aircraft,
        "maneuver": maneuver,
        "mode": mode,
        "success_rate": res.success_rate,
        "skipped_points": res.skipped,
        "runs": [
            {
                "speed_fps": r["speed_fps"],
                "altitude_ft": r["altitude_ft"],
                "success": r["success"],
                "failed": r["failed"],
                "criteria": r["criteria"],
            }
            for r in res.runs
        ],
    }
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    typer.echo(
        f"{pilot} {maneuver} ({mode}): success rate {res.success_rate:.0%} over {res.n_runs} runs"
    )
    for r in res.runs:
        status = "ok  " if r["success"] else "FAIL"
        extra = "" if r["success"] else f"  failed: {', '.join(r['failed'])}"
        typer.echo(f"  {status} {r['speed_fps']:6.0f} ft/s {r['altitude_ft']:7.0f} ft{extra}")


def _evaluate_policy(
    policy: Path,
    aircraft: str,
    xcg: float,
    grid: str | None,
    speeds: str | None,
    altitudes: str | None,
    save: Path | None,
    as_json: bool,
) -> None:
    from pilotclone.data.files import write_trajectory
    from pilotclone.evaluate.closed_loop import evaluate_policy, open_loop_test_mse
    from pilotclone.evaluate.plots import plot_policy_vs_expert
    from pilotclone.policy import load_checkpoint

    try:
        ckpt = load_checkpoint(policy)
        if grid is None and speeds is None and altitudes is None:
            sets = [_points("thesis56", None, None), _points("heldout72", None, None)]
        else:
            sets = [_points(grid, speeds, altitudes)]
        run_dir = policy if policy.is_dir() else policy.parent.parent
        report: dict = {
            "policy": str(policy),
            "aircraft": aircraft,
            "open_loop_test_mse": open_loop_test_mse(run_dir),
            "grids": {},
        }
        for s, a, name in sets:
            rep, flown, expert = evaluate_policy(ckpt, s, a, aircraft=aircraft, xcg=xcg)
            report["grids"][name] = rep
            if save is not None:
                write_trajectory(flown, save / f"{name}_policy.parquet")
                write_trajectory(expert, save / f"{name}_expert.parquet")
                plot_policy_vs_expert(flown, expert, save / "figures", prefix=name)
    except (PilotcloneError, ValueError, OSError) as e:
        _fail(e)
    if save is not None:
        (save / "evaluation.json").write_text(json.dumps(report, indent=1))
    if as_json:
        typer.echo(json.dumps(report, indent=2))
        return
    ol = report["open_loop_test_mse"]
    if ol:
        typer.echo(
            "open-loop test-split MSE: " + ", ".join(f"{k} {v:.5f}" for k, v in ol["mse"].items())
        )
    typer.echo(
        f"{'grid':10s} {'runs':>4s} {'policy ok':>9s} {'expert ok':>9s} {'departed':>8s} "
        f"{'at (s)':>6s} {'pos RMSE ft':>11s} {'att RMSE deg':>12s} {'rate RMSE dps':>13s} "
        f"{'cmd RMSE':>8s}   (medians over runs)"
    )

    def fmt(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    for name, r in report["grids"].items():
        typer.echo(
            f"{name:10s} {r['n_runs']:4d} {r['success_rate']:9.0%} "
            f"{r['expert_success_rate']:9.0%} {r['departed_runs']:8d} "
            f"{fmt(r['median_departure_time_s'], '6.1f'):>6s} "
            f"{fmt(r['median_position_rmse_ft'], '11.0f'):>11s} "
            f"{fmt(r['median_attitude_rmse_deg'], '12.1f'):>12s} "
            f"{fmt(r['median_rate_rmse_dps'], '13.1f'):>13s} "
            f"{fmt(r['median_command_rmse'], '8.3f'):>8s}"
        )


@bench_app.command("sim")
def bench_sim(as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Native F-16 simulation speed against JSBSim's stock f16, measured in the same run."""
    from pilotclone.bench.sim import format_sim_benchmark, run_sim_benchmark

    r = run_sim_benchmark()
    typer.echo(json.dumps(r.as_dict(), indent=2) if as_json else format_sim_benchmark(r))


@bench_app.command("demos")
def bench_demos(
    grid: Annotated[str, typer.Option(help="Named grid.")] = "thesis56",
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Seconds to produce a demonstration dataset (1 and 2 processes)."""
    from pilotclone.bench.demos import format_demos_benchmark, run_demos_benchmark

    try:
        r = run_demos_benchmark(grid)
    except PilotcloneError as e:
        _fail(e)
    typer.echo(json.dumps(r.as_dict(), indent=2) if as_json else format_demos_benchmark(r))


@bench_app.command("policy")
def bench_policy(
    policy: Annotated[Path | None, typer.Option(help="Use this checkpoint, train none.")] = None,
    full: Annotated[bool, typer.Option(help="Train to early stop (minutes).")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Training time, per-step inference latency (1 thread) and closed-loop rollout time."""
    from pilotclone.bench.policy import format_policy_benchmark, run_policy_benchmark

    try:
        r = run_policy_benchmark(policy=policy, full=full)
    except PilotcloneError as e:
        _fail(e)
    typer.echo(json.dumps(r.as_dict(), indent=2) if as_json else format_policy_benchmark(r))


def main() -> None:  # pragma: no cover
    sys.exit(app())
