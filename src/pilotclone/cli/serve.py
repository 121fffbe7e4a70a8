"""``pilotclone serve``: the pilot server an external simulator talks to over UDP.

The wire format is ``docs/wire-format.md``; the server is
:class:`pilotclone.serve.server.PilotServer`. The command loads the pilot, binds the port
(a port in use is a one-line error), prints where it listens and serves until Ctrl-C or
SIGTERM, then prints its counters.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import signal
import warnings
from typing import Annotated

import typer

from pilotclone.cli.demos import Expert
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AllowContextMismatch, Policy, Xcg
from pilotclone.errors import UnknownNameError

PILOTS = ("policy", "expert")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@user_errors()
def serve(
    policy: Policy = None,
    pilot: Annotated[
        str, typer.Option(help="policy (the learned pilot of --policy) or expert (for testing).")
    ] = "policy",
    host: Annotated[str, typer.Option(help="Address to listen on (loopback by default).")] = (
        "127.0.0.1"
    ),
    port: Annotated[int, typer.Option(help="UDP port (0: any free port).")] = 5555,
    aircraft: Annotated[
        str | None, typer.Option(help="Aircraft model (default: the policy's, or f16).")
    ] = None,
    xcg: Xcg = 0.35,
    session_timeout: Annotated[
        float, typer.Option(help="Seconds without a frame after which a flight ends.")
    ] = 2.0,
    max_sessions: Annotated[int, typer.Option(help="Flights at once.")] = 64,
    deadline_ms: Annotated[
        float,
        typer.Option(
            help="A reply that leaves later than this after its frame arrived is flagged LATE "
            "(0: no deadline)."
        ),
    ] = 40.0,
    max_queue: Annotated[
        int,
        typer.Option(
            help="Datagrams read in one turn; of one session's STEPs among them only the "
            "newest is served, the others are answered SUPERSEDED."
        ),
    ] = 256,
    backend: Annotated[
        str,
        typer.Option(
            help="auto (onnxruntime, the faster for lstm-ae: a checkpoint is exported to ONNX "
            "at start, after the export's parity check with torch; torch if onnxruntime is "
            "missing or the export fails; a tcn network on torch, where it is stepped one "
            "sample at a time), torch, or onnxruntime (an export failure is an error)."
        ),
    ] = "auto",
    threads: Annotated[int, typer.Option(help="Threads of the learned pilot's network.")] = 1,
    verbose: Annotated[bool, typer.Option(help="Log every error reply.")] = False,
    allow_context_mismatch: AllowContextMismatch = False,
    expert: Expert = "ndi",
) -> None:
    """Serve the learned pilot (or the expert) to an external simulator over UDP: one frame
    (time, states, applied controls) in, the pilot's commands out. Ctrl-C stops. A policy is
    refused on another aircraft, xcg, sample period or control mode than it was trained in,
    unless --allow-context-mismatch."""
    from pilotclone.aircraft.registry import get_aircraft
    from pilotclone.policy.context import FlightContextWarning
    from pilotclone.serve.server import (
        BACKENDS,
        PilotServer,
        ServerError,
        expert_spec,
        load_served_policy,
        policy_spec,
    )
    from pilotclone.serve.wire import VERSION
    from pilotclone.sim.experts import check_expert

    caught: list[warnings.WarningMessage] = []
    if pilot not in PILOTS:
        raise UnknownNameError("pilot", pilot, PILOTS)
    if backend not in BACKENDS:
        raise UnknownNameError("backend", backend, BACKENDS)
    if pilot == "policy":
        if check_expert(expert) != "ndi":
            raise ServerError("--expert is for --pilot expert; a policy flies alone")
        if policy is None:
            raise ServerError(
                "--pilot policy needs --policy CKPT (a checkpoint, a training run folder or an "
                "exported .onnx model); --pilot expert needs none"
            )
        # the flight context's warnings are printed after the banner (its first line is
        # where a client reads the address)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FlightContextWarning)
            loaded = load_served_policy(
                policy,
                backend,
                aircraft=aircraft,
                say=lambda m: typer.echo(m, err=True),
                xcg=xcg,
                allow_context_mismatch=allow_context_mismatch,
            )
        ac = get_aircraft(aircraft or loaded.aircraft, xcg=xcg)
        spec = policy_spec(loaded, ac, threads=threads)
    else:
        if policy is not None:
            raise ServerError("--policy is for --pilot policy; --pilot expert flies no policy")
        if allow_context_mismatch:
            raise ServerError("--allow-context-mismatch is for --pilot policy")
        if backend != "auto":
            raise ServerError("--backend is for --pilot policy; the expert runs no network")
        spec = expert_spec(get_aircraft(aircraft or "f16", xcg=xcg), expert)
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.WARNING,
        format="%(asctime)s %(levelname)s %(message)s",
    )
    if not (math.isfinite(deadline_ms) and deadline_ms >= 0):
        raise ServerError(f"--deadline-ms must be a number >= 0 (0: none), got {deadline_ms:g}")
    server = PilotServer(
        spec,
        host,
        port,
        session_timeout_s=session_timeout,
        max_sessions=max_sessions,
        deadline_s=deadline_ms / 1e3 if deadline_ms > 0 else None,
        max_queue=max_queue,
    )
    bound_host, bound_port = server.address
    if not _is_loopback(bound_host):
        typer.echo(
            f"warning: listening on {bound_host}, beyond loopback: anyone who can reach this "
            "port can drive the pilot (the protocol has no authentication)",
            err=True,
        )
    typer.echo(
        f"serving the {spec.description} on udp://{bound_host}:{bound_port} (wire format "
        f"version {VERSION}, docs/wire-format.md); Ctrl-C stops",
        err=True,
    )
    for w in caught:
        typer.echo(f"warning: {w.message}", err=True)
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a service manager's stop
    # Ctrl-C stops it even when started with SIGINT ignored (a shell's background job)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        server.stop()
    c = server.counters()
    errors = {k[len("error_") :]: v for k, v in c.items() if k.startswith("error_") and v}
    typer.echo(
        f"stopped: {c['received']} datagrams, {c['steps']} steps, {c['flights_started']} "
        f"flights, {c['timeouts']} timeouts, {c['late']} late, {sum(errors.values())} errors"
        + (f" ({', '.join(f'{k} {v}' for k, v in errors.items())})" if errors else ""),
        err=True,
    )
