"""``pilotclone fly``: one Split-S in real time, streamed to FlightGear, recorded for Tacview."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.demos import Expert
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import Aircraft, AllowContextMismatch, AsJson, Xcg

#: Where the flat-earth run is laid on the earth unless told (over the sea west of KSFO).
DEFAULT_ORIGIN = "37.5,-123.0"

FlyPolicy = Annotated[
    Path | None,
    typer.Option(help="Learned pilot: a checkpoint, a training run folder or an exported .onnx."),
]
Origin = Annotated[str, typer.Option(help="Reference point LAT,LON (deg) where the flight starts.")]


@user_errors()
def fly(
    policy: FlyPolicy = None,
    pilot: Annotated[str, typer.Option(help="Pilot to fly: expert (or give --policy).")] = "expert",
    aircraft: Aircraft = "f16",
    speed: Annotated[float, typer.Option(help="Trim speed, ft/s.")] = 750.0,
    altitude: Annotated[float, typer.Option(help="Trim altitude, ft.")] = 15000.0,
    xcg: Xcg = 0.35,
    realtime: Annotated[
        bool, typer.Option(help="Pace the flight to the wall clock; count deadline misses.")
    ] = False,
    flightgear: Annotated[
        str | None,
        typer.Option(help="Stream FlightGear native-FDM packets to HOST:PORT (UDP)."),
    ] = None,
    tacview: Annotated[
        Path | None, typer.Option(help="Write the flight as a Tacview ACMI file.")
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="Seconds to fly (default: the 28.16-s demonstration).")
    ] = None,
    origin: Origin = DEFAULT_ORIGIN,
    as_json: AsJson = False,
    allow_context_mismatch: AllowContextMismatch = False,
    expert: Expert = "ndi",
) -> None:
    """Fly one Split-S from a trim point, optionally in real time, to FlightGear and Tacview.
    A policy is refused on another aircraft, xcg, sample period or control mode than it was
    trained in, unless --allow-context-mismatch."""
    from pilotclone.interop.geodetic import GeoOrigin
    from pilotclone.interop.realtime import fly_split_s
    from pilotclone.sim.experts import check_expert

    if policy is None and pilot != "expert":
        raise ValueError(f"unknown pilot {pilot!r}; valid: expert, or --policy CKPT")
    if policy is not None and check_expert(expert) != "ndi":
        raise ValueError("--expert chooses the expert flown without --policy; a policy flies alone")
    if policy is not None:  # checked before anything starts (fly_split_s loads it again)
        from pilotclone.aircraft import get_aircraft
        from pilotclone.policy.context import check_policy_context
        from pilotclone.policy.loading import load_policy

        check_policy_context(
            load_policy(policy),
            get_aircraft(aircraft, xcg=xcg),
            allow_mismatch=allow_context_mismatch,
            where=policy,
        )
    elif allow_context_mismatch:
        raise ValueError("--allow-context-mismatch is for --policy: the expert has no context")
    rep = fly_split_s(
        policy=policy,
        aircraft=aircraft,
        speed_fps=speed,
        altitude_ft=altitude,
        xcg=xcg,
        duration_s=duration,
        realtime=realtime,
        flightgear=flightgear,
        tacview=tacview,
        origin=GeoOrigin.parse(origin),
        expert=expert,
    )
    d = rep.to_dict()
    if as_json:
        typer.echo(strictjson.dumps(d, indent=2))
        return
    pace = "real time" if rep.realtime else "as fast as possible"
    typer.echo(
        f"Split-S, {d['pilot']}, {d['aircraft']} at {d['speed_fps']:g} ft/s, "
        f"{d['altitude_ft']:g} ft: {d['n_samples']} samples ({d['duration_s']:.2f} s) in "
        f"{d['wall_s']:.2f} s wall ({pace})"
    )
    frames = f"frame p50 {d['frame_ms_p50']:.2f} ms, p99 {d['frame_ms_p99']:.2f} ms, " + (
        f"max {d['frame_ms_max']:.2f} ms" if d["frame_ms_max"] is not None else ""
    )
    if rep.realtime:
        typer.echo(
            f"deadline misses: {d['deadline_misses']} of {d['frames'] - 1} frames "
            f"(worst {d['max_lateness_ms']:.2f} ms late); {frames}"
        )
    elif d["frame_ms_max"] is not None:
        typer.echo(f"{frames}; {d['realtime_factor']:.1f}x real time")
    typer.echo("verdict: " + ("success" if d["success"] else "failed: " + ", ".join(d["failed"])))
    if rep.flightgear is not None:
        typer.echo(rep.flightgear["summary"])
    if rep.tacview is not None:
        typer.echo(f"Tacview: {rep.tacview}")
