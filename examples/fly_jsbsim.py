"""Fly a JSBSim aircraft with pilotclone's pilot answering over UDP, as a simulator owner would.

JSBSim (the ``jsbsim`` package, through pilotclone's adapter ``pilotclone.aircraft.jsbsim``)
is the simulator; the pilot is pilotclone's pilot server (docs/wire-format.md), started here
on loopback with the policy given, or one already running (``--connect HOST:PORT``)::

    python examples/fly_jsbsim.py --policy POLICY [--aircraft jsbsim:f16:surface] \\
        [--backend auto|torch|onnxruntime] [--allow-context-mismatch] \\
        [--speed 750] [--altitude 15000] [--seconds 28.2] [--fast] [--json]
    python examples/fly_jsbsim.py --connect 127.0.0.1:5555 [--aircraft ...]

POLICY is a checkpoint, a training run folder or an exported ``.onnx`` model whose aircraft
and controls match the JSBSim aircraft mode: ``jsbsim:f16:surface`` takes the native F-16's
four controls (throttle 0..1, elevator, aileron, rudder in degrees), ``jsbsim:f16`` stick
and pedal -1..1. A policy trained on another flight context (the native ``f16``) is refused
unless ``--allow-context-mismatch``: it then flies, with the differences printed, and is not
expected to fly the maneuver well (a pilot transferred to ``jsbsim:f16`` is).

Every 0.04 s (the policy's sample period; wall-clock paced unless ``--fast``) the client
sends JSBSim's states, applied controls and load factor (``Nz``) and steps JSBSim 0.04 s
with the commands that come back. The first frame is the trim point (JSBSim's own trim): it
starts the server's flight. At the end it prints the frames sent and answered, the round
trips, deadline misses and the Split-S verdict (judged from the flown states).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from pilotclone.aircraft import get_aircraft
from pilotclone.errors import PilotcloneError
from pilotclone.maneuvers.split_s import assess_split_s
from pilotclone.serve import NoReplyError, PilotClient, ServerErrorReply
from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S


def start_server(args: argparse.Namespace):
    """A pilot server on loopback flying ``args.policy`` for ``args.aircraft`` (the flight
    context checked first), serving in a background thread."""
    from pilotclone.policy.context import check_flight_context, context_of, flight_context
    from pilotclone.policy.runtime import load_policy
    from pilotclone.serve import PilotServer, load_served_policy, policy_spec

    ac = get_aircraft(args.aircraft)
    loaded = load_policy(args.policy)
    # the expert that labelled the policy is not what is checked here: the aircraft, its cg,
    # the sample period and the controls' mode and units are
    now = flight_context(ac, expert=str(context_of(loaded).get("expert", "")))
    diff = check_flight_context(loaded, now, allow_mismatch=args.allow_context_mismatch)
    if diff:
        print(f"warning: flying outside the policy's flight context: {'; '.join(diff)}")
    policy = load_served_policy(args.policy, args.backend, say=print)
    return PilotServer(policy_spec(policy, ac), "127.0.0.1", 0).start()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", help="policy file: a server is started here")
    src.add_argument("--connect", metavar="HOST:PORT", help="a pilot server already running")
    ap.add_argument("--aircraft", default="jsbsim:f16:surface", help="JSBSim aircraft mode")
    ap.add_argument("--backend", default="auto", help="auto, torch or onnxruntime")
    ap.add_argument("--allow-context-mismatch", action="store_true")
    ap.add_argument("--speed", type=float, default=750.0, help="trim speed, ft/s")
    ap.add_argument("--altitude", type=float, default=15000.0, help="trim altitude, ft")
    ap.add_argument(
        "--seconds", type=float, default=(N_SAMPLES - 1) * SAMPLE_DT_S, help="flight time, s"
    )
    ap.add_argument("--fast", action="store_true", help="do not pace to the wall clock")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    server = None
    try:
        if args.policy is not None:
            server = start_server(args)
            host, port = server.address
        else:
            host, _, p = args.connect.rpartition(":")
            host, port = host or "127.0.0.1", int(p)
        ac = get_aircraft(args.aircraft)
        tp = ac.trim(args.speed, args.altitude)
    except PilotcloneError as e:
        print(f"error: {e}")
        return 2
    ac.reset(tp.state[None], tp.controls[None])
    n = int(round(args.seconds / SAMPLE_DT_S)) + 1
    states, nz, rtt = np.zeros((n, 13)), np.zeros(n), np.zeros(n)
    answered, late, restarts = 0, 0, []
    client = PilotClient(host, port, timeout_s=0.5, retries=1)
    client.reset()  # a flight of our own, whatever this session did before
    start = time.perf_counter()
    try:
        for i in range(n):
            due = start + i * SAMPLE_DT_S
            if not args.fast:
                while (wait := due - time.perf_counter()) > 0:
                    time.sleep(wait)
            x, u = np.array(ac.state[0]), np.array(ac.controls[0])
            states[i], nz[i] = x, ac.load_factor[0]
            t0 = time.perf_counter()
            cmd = client.step(i * SAMPLE_DT_S, x, u, load_factor=nz[i])
            rtt[i] = time.perf_counter() - t0
            answered += 1
            if i and cmd.new_flight:  # the server lost our flight (a timeout)
                restarts.append(i)
            if not args.fast and time.perf_counter() > due + SAMPLE_DT_S:
                late += 1
            if not np.all(np.isfinite(ac.step(cmd.commands[None], SAMPLE_DT_S))):
                print(f"JSBSim's state is no longer finite at frame {i}: the flight ends")
                n = i + 1
                break
    except (NoReplyError, ServerErrorReply) as e:
        print(f"error: {e} (is a pilot server running on {host}:{port}?)")
        return 2
    finally:
        try:
            client.end()
        except (NoReplyError, ServerErrorReply):
            pass
        client.close()
        counters = server.counters() if server is not None else None
        if server is not None:
            server.stop()
    wall = time.perf_counter() - start
    verdict = assess_split_s(np.arange(n) * SAMPLE_DT_S, states[:n], nz[:n])
    ms = rtt[:n] * 1e3
    figures = {
        "aircraft": ac.name,
        "trim": tp.label,
        "frames": n,
        "answered": answered,
        "simulated_s": (n - 1) * SAMPLE_DT_S,
        "wall_s": wall,
        "rtt_ms_p50": float(np.percentile(ms, 50)),
        "rtt_ms_p99": float(np.percentile(ms, 99)),
        "rtt_ms_max": float(ms.max()),
        "deadline_misses": None if args.fast else late,
        "new_flights_midway": restarts,
        "server_errors": None
        if counters is None
        else sum(v for k, v in counters.items() if k.startswith("error_")),
        "success": bool(verdict.success),
        "failed": verdict.failed(),
    }
    if args.json:
        print(json.dumps(figures))
        return 0
    print(
        f"flew {ac.name} from {tp.label}: {answered} of {n} frames answered, "
        f"{figures['simulated_s']:.1f} s simulated in {wall:.1f} s"
    )
    print(
        f"round trip: p50 {figures['rtt_ms_p50']:.3f} ms, p99 {figures['rtt_ms_p99']:.3f} ms, "
        f"max {figures['rtt_ms_max']:.3f} ms"
        + ("" if args.fast else f"; {late} frames missed their deadline")
    )
    failed = ", ".join(verdict.failed()) or "none"
    print(f"Split-S: {'success' if verdict.success else 'failure'} (failed criteria: {failed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
