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
            speed, altitude, gamma_rad=np.radians(gamma), turn_rate_rps=np.radians(turn_rate),
            pullup_rate_rps=np.radians(pullup_rate),
        )  # fmt: skip
    except (PilotcloneError, ValueError) as e:
        _fail(e)
    d = tp.as_dict()
    if as_json:
        typer.echo(json.dumps(d, indent=2))
        return
    typer.echo(f"trim of {tp.label} (xcg {xcg})")
    for key in ("throttle", "elevator_deg", "aileron_deg", "rudder_deg", "alpha_rad", "beta_rad",
                "phi_rad", "theta_rad", "power_percent", "residual"):  # fmt: skip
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


@bench_app.command("sim")
def bench_sim(as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False) -> None:
    """Native F-16 simulation speed against JSBSim's stock f16, measured in the same run."""
    from pilotclone.bench.sim import format_sim_benchmark, run_sim_benchmark

    r = run_sim_benchmark()
    typer.echo(json.dumps(r.as_dict(), indent=2) if as_json else format_sim_benchmark(r))


def main() -> None:  # pragma: no cover
    sys.exit(app())
