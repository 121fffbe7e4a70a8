"""Drive JSBSim's own F-16 with pilotclone's pilot server, as a simulator owner would.

The simulator here is JSBSim itself (the ``jsbsim`` package: an ``FGFDMExec``, its property
tree, its trim and ``run()``), written out as a recipe; the pilot is ``pilotclone serve``
(docs/wire-format.md), started on loopback with the policy given, or one already running::

    python examples/fly_jsbsim.py --policy POLICY [--speed 750] [--altitude 15000] \\
        [--seconds 28.16] [--realtime] [--jsbsim-hz 100] [--tacview FLIGHT.acmi] [--json]
    python examples/fly_jsbsim.py --connect 127.0.0.1:5555 [...]

POLICY is a pilot trained for ``jsbsim:f16:surface`` (the one ``pilotclone transfer``
writes: ``OUT/checkpoints/best.pt``); the server refuses a policy for another aircraft.

**The one pilotclone call on the simulator side** is
``pilotclone.aircraft.jsbsim.surface_passthrough("f16")``. The pilot commands surface
deflections in degrees (throttle 0..1, elevator, aileron, rudder), but the stock f16 flies
its surfaces through its fly-by-wire FCS (stick in, surfaces out). That function writes, once,
into a cache folder, a copy of the aircraft whose FCS passes a command straight to the
surfaces: it reads ``pilotclone/<axis>-cmd-rad``, adds what JSBSim's trim holds (the trim
command plus the stick, times the surface's travel) and writes the clipped deflection to
``pilotclone/<axis>-surface-rad`` and the f16's surface properties. It returns that folder
and, per axis, the sign and travel it found on the stock model. A simulator owner with a
surface-driven aircraft of their own would skip it. Everything else below is plain JSBSim:

1. load the copy (``set_aircraft_path``, ``load_model``), 100 Hz by default (``--jsbsim-hz``,
   a multiple of the pilot's 25 Hz);
2. trim at the speed and altitude: initial conditions wings level, engine running, gear up,
   ``simulation/do_simple_trim = 1`` (JSBSim's full trim);
3. every 0.04 s (the pilot's sample period) read the state from the property tree in the
   wire format's units (ft/s, rad, rad/s, ft, N2 in %; angles kept continuous, position
   from the trim point), send it with the applied controls and JSBSim's ``Nz``, write the
   commands that come back (throttle to every engine, each surface as ``pilotclone/<axis>-
   cmd-rad`` minus the trim's part, in JSBSim's sign) and ``run()`` JSBSim 4 steps.

The first frame is the trim point: it starts the server's flight. A frame whose reply is an
error or does not come holds the previous commands (counted). ``--realtime`` paces the frames
to the wall clock; by default they go as fast as the server answers.

**After the flight, on the client side** (an analysis step, not part of the recipe) the
Split-S verdict ``pilotclone.maneuvers.assess_split_s`` judges the flown states, and
``--tacview`` writes them as a Tacview ACMI file (``pilotclone.interop.acmi``). ``--json``
prints the summary as strict JSON: frames sent and answered, errors, round trips, the trim
and final states, the verdict.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import jsbsim
import numpy as np

from pilotclone.serve.client import NoReplyError, PilotClient, ServerErrorReply

#: The pilot's sample period (docs/wire-format.md, *Rate*): one frame every 0.04 s.
SAMPLE_DT_S = 0.04
#: A whole Split-S: the demonstrations' 705 samples.
SPLIT_S_SECONDS = 704 * SAMPLE_DT_S
#: Where the flight starts on the Earth (as pilotclone's JSBSim adapter starts it).
LATITUDE_DEG, LONGITUDE_DEG = 37.0, -122.0

# --- JSBSim properties, in the wire format's order and units ----------------------------
STATE_PROPS = (
    "velocities/vt-fps",  # vt, ft/s
    "aero/alpha-rad",
    "aero/beta-rad",
    "attitude/phi-rad",  # JSBSim: -pi..pi
    "attitude/theta-rad",
    "attitude/psi-rad",  # JSBSim: 0..2 pi
    "velocities/p-rad_sec",  # body rates relative to the Earth
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
    "position/from-start-neu-n-ft",  # north, ft
    "position/from-start-neu-e-ft",  # east, ft
    "position/h-sl-ft",  # altitude above sea level, ft
)
NZ = "accelerations/Nz"  # normal load factor, g (+1 level)
N2 = "propulsion/engine[{i}]/n2"  # turbine spool speed, % (the wire format's `pow`)
THROTTLE_POS = "fcs/throttle-pos-norm[{i}]"  # `pow` of an engine without N2, x 100
THROTTLE_CMD = "fcs/throttle-cmd-norm[{i}]"
AXES = ("elevator", "aileron", "rudder")
#: JSBSim's trim moves the pitch trim and the aileron and rudder sticks: the pass-through
#: copy adds (trim + stick) x the surface's travel to the command
TRIM_CMD = ("fcs/pitch-trim-cmd-norm", "fcs/roll-trim-cmd-norm", "fcs/yaw-trim-cmd-norm")
STICK_CMD = ("fcs/elevator-cmd-norm", "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm")
#: The pilot's convention (Stevens & Lewis, as the native F-16): + elevator pitches the nose
#: down, + aileron rolls left, + rudder yaws the nose left. JSBSim's f16 rolls right for +
#: aileron, so the aileron changes sign (docs/aircraft.md, *Signs*).
PILOT_TO_JSBSIM = (1.0, -1.0, 1.0)


class JSBSimF16:
    """JSBSim's F-16 (the surface pass-through copy) trimmed and flown frame by frame."""

    def __init__(self, model: str, jsbsim_hz: int, speed: float, altitude: float) -> None:
        from pilotclone.aircraft.jsbsim import surface_passthrough  # the one pilotclone call

        surf = surface_passthrough(model)
        self.fdm = fdm = jsbsim.FGFDMExec(None)  # the package's own engines and systems
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(surf.aircraft_path))
        if not fdm.load_model(model):
            raise RuntimeError(f"JSBSim could not load {model!r} from {surf.aircraft_path}")
        fdm.disable_output()
        fdm.set_dt(1.0 / jsbsim_hz)
        self.steps_per_frame = round(jsbsim_hz * SAMPLE_DT_S)
        self.n_engines = fdm.get_propulsion().get_num_engines()
        turbine = fdm.get_property_manager().hasNode(N2.format(i=0))
        self.power = [(N2 if turbine else THROTTLE_POS).format(i=i) for i in range(self.n_engines)]
        self.power_scale = (1.0 if turbine else 100.0) / self.n_engines
        # pilot degrees -> JSBSim radians, and each surface's travel (rad) per unit of trim
        self.sign = [PILOT_TO_JSBSIM[k] * surf.axes[k].sign for k in range(3)]
        self.travel = [max(abs(a.low_rad), abs(a.high_rad)) for a in surf.axes]

        # trim: wings level at zero alpha on the horizon, the order pilotclone's adapter sets
        # them in (JSBSim's setters keep part of what was set before)
        for prop, value in (
            ("ic/lat-geod-deg", LATITUDE_DEG),
            ("ic/long-gc-deg", LONGITUDE_DEG),
            ("ic/h-sl-ft", altitude),
            ("ic/phi-rad", 0.0),
            ("ic/theta-rad", 0.0),
            ("ic/psi-true-rad", 0.0),
            ("ic/u-fps", speed),
            ("ic/v-fps", 0.0),
            ("ic/w-fps", 0.0),
            ("ic/p-rad_sec", 0.0),
            ("ic/q-rad_sec", 0.0),
            ("ic/r-rad_sec", 0.0),
        ):
            fdm[prop] = value
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1  # else the trim "succeeds" with the engine off
        fdm["gear/gear-cmd-norm"] = 0.0
        fdm["simulation/do_simple_trim"] = 1  # full trim; raises jsbsim.TrimFailureError
        # what the trim holds of each surface (rad, JSBSim's sign): the pass-through adds it
        # to every command, so a command is written as the deflection minus this
        self.held = [
            surf.axes[k].sign * self.travel[k] * (fdm[TRIM_CMD[k]] + fdm[STICK_CMD[k]])
            for k in range(3)
        ]
        # the state is reported from the trim point: position from it, phi and psi within
        # -pi..pi there and continuous afterwards (JSBSim wraps them)
        raw = [fdm[p] for p in STATE_PROPS]
        self.origin = raw[9:11]
        self.raw_angles = [raw[3], raw[5]]
        self.turns = [-round(raw[3] / (2 * math.pi)), -round(raw[5] / (2 * math.pi))]
        self.throttle = fdm[THROTTLE_CMD.format(i=0)]

    def state(self) -> list[float]:
        """The 13 states of the wire format: vt, alpha, beta, phi, theta, psi, p, q, r,
        pn, pe, h, pow."""
        fdm = self.fdm
        x = [fdm[p] for p in STATE_PROPS]
        for j, k in enumerate((3, 5)):  # count the turns JSBSim's wrapping hides
            jump = x[k] - self.raw_angles[j]
            if abs(jump) > math.pi:
                self.turns[j] -= round(jump / (2 * math.pi))
            self.raw_angles[j] = x[k]
            x[k] += 2 * math.pi * self.turns[j]
        x[9] -= self.origin[0]
        x[10] -= self.origin[1]
        x.append(sum(fdm[p] for p in self.power) * self.power_scale)
        return x

    def applied(self) -> list[float]:
        """The controls applied: throttle 0..1 and the surfaces' deflections, deg, in the
        pilot's sign (the pass-through's clipped output)."""
        fdm = self.fdm
        surfaces = [fdm[f"pilotclone/{a}-surface-rad"] for a in AXES]
        return [self.throttle, *(math.degrees(s) * g for s, g in zip(surfaces, self.sign))]

    def load_factor(self) -> float:
        return self.fdm[NZ]

    def command(self, u: np.ndarray) -> None:
        """Write the pilot's commands: throttle (clipped to 0..1) to every engine, each
        surface in rad, JSBSim's sign, less what the trim holds (JSBSim clips it)."""
        self.throttle = min(max(float(u[0]), 0.0), 1.0)
        for i in range(self.n_engines):
            self.fdm[THROTTLE_CMD.format(i=i)] = self.throttle
        for k, a in enumerate(AXES):
            self.fdm[f"pilotclone/{a}-cmd-rad"] = (
                self.sign[k] * math.radians(float(u[k + 1])) - self.held[k]
            )

    def run_frame(self) -> bool:
        """JSBSim's steps of one frame; False if JSBSim stopped the run."""
        return all(self.fdm.run() for _ in range(self.steps_per_frame))


# --- the pilot server -------------------------------------------------------------------
class Server:
    """``pilotclone serve --policy POLICY --aircraft AIRCRAFT --port 0`` in a child process
    (it refuses a policy trained for another aircraft); the port it bound is read from the
    line it prints."""

    def __init__(self, policy: str, aircraft: str, backend: str, timeout_s: float = 300) -> None:
        exe = Path(sys.executable).with_name("pilotclone")
        cmd = [str(exe)] if exe.is_file() else [sys.executable, "-c", _CLI]
        cmd += ["serve", "--policy", policy, "--aircraft", aircraft, "--backend", backend]
        cmd += ["--host", "127.0.0.1", "--port", "0"]
        self.proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, args=(q,), daemon=True).start()
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = q.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                self.stop()
                raise RuntimeError(
                    f"pilotclone serve did not start within {timeout_s:g} s"
                ) from None
            if line is None:
                self.proc.wait()
                raise RuntimeError(
                    f"pilotclone serve exited ({self.proc.returncode}): "
                    + (" ".join(self.lines[-3:]) or "no message")
                )
            if m := re.search(r"udp://([^\s:]+):(\d+)", line):
                self.address = (m.group(1), int(m.group(2)))
                return

    def _pump(self, q: queue.Queue[str | None]) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:  # what the server says, passed on to our stderr
            self.lines.append(line.strip())
            print(f"[pilotclone serve] {line.strip()}", file=sys.stderr, flush=True)
            q.put(line)
        q.put(None)

    def stop(self) -> None:
        """SIGTERM: the server prints its counters and exits."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


_CLI = "from pilotclone.cli import app; app()"


def _finite(v: Any) -> Any:
    """NaN and infinity as null: strict JSON."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


STATE_NAMES = ("vt", "alpha", "beta", "phi", "theta", "psi", "p", "q", "r", "pn", "pe", "h", "pow")


def state_dict(x: np.ndarray, u: np.ndarray) -> dict[str, float]:
    """A state and its controls for the summary: angles in degrees."""
    d = {}
    for name, v in zip(STATE_NAMES, x.tolist()):
        deg = name in ("alpha", "beta", "phi", "theta", "psi", "p", "q", "r")
        d[name + ("_deg" if deg else "")] = math.degrees(v) if deg else v
    d.update(zip(("throttle", "elevator_deg", "aileron_deg", "rudder_deg"), u.tolist()))
    return d


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", help="a policy for jsbsim:f16:surface: a server is started")
    src.add_argument("--connect", metavar="HOST:PORT", help="a pilot server already running")
    ap.add_argument("--backend", default="auto", help="the started server's: auto, torch, ...")
    ap.add_argument("--model", default="f16", help="JSBSim aircraft (surface pass-through)")
    ap.add_argument("--speed", type=float, default=750.0, help="trim speed, ft/s")
    ap.add_argument("--altitude", type=float, default=15000.0, help="trim altitude, ft")
    ap.add_argument("--seconds", type=float, default=SPLIT_S_SECONDS, help="flight time, s")
    ap.add_argument("--jsbsim-hz", type=int, default=100, help="JSBSim's rate, a multiple of 25")
    ap.add_argument("--realtime", action="store_true", help="pace the frames to the wall clock")
    ap.add_argument("--tacview", metavar="FILE", help="write the flight as Tacview ACMI 2.2")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args(argv)
    if args.jsbsim_hz < 25 or args.jsbsim_hz % 25:
        ap.error(f"--jsbsim-hz must be a multiple of 25 (the pilot's rate), got {args.jsbsim_hz}")
    if not (args.seconds >= 0 and math.isfinite(args.seconds)):
        ap.error(f"--seconds must be >= 0, got {args.seconds}")

    try:
        sim = JSBSimF16(args.model, args.jsbsim_hz, args.speed, args.altitude)
    except (jsbsim.TrimFailureError, RuntimeError) as e:
        print(f"error: JSBSim's {args.model} at {args.speed:g} ft/s, {args.altitude:g} ft: {e}")
        return 2
    server = None
    try:
        if args.policy is not None:
            server = Server(args.policy, f"jsbsim:{args.model}:surface", args.backend)
            host, port = server.address
        else:
            host, _, p = args.connect.rpartition(":")
            host, port = host or "127.0.0.1", int(p)
    except (RuntimeError, ValueError) as e:
        print(f"error: {e}")
        return 2

    n = int(round(args.seconds / SAMPLE_DT_S)) + 1
    states, controls, nz = np.full((n, 13), np.nan), np.full((n, 4), np.nan), np.full(n, np.nan)
    rtt = np.full(n, np.nan)
    sent = answered = error_replies = unanswered = late = 0
    errors: list[str] = []
    restarts: list[int] = []
    stopped = None
    client = PilotClient(host, port, timeout_s=0.5, retries=1)
    counters: dict[str, int] | None = None
    start = time.perf_counter()
    try:
        try:
            client.reset()  # a flight of our own, whatever this session did before
        except (NoReplyError, ServerErrorReply) as e:
            stopped = f"no pilot server answers at {host}:{port} ({e})"
            n = 0
        for i in range(n):
            due = start + i * SAMPLE_DT_S
            if args.realtime:
                while (wait := due - time.perf_counter()) > 0:
                    time.sleep(wait)
            x, u = np.array(sim.state()), np.array(sim.applied())
            states[i], controls[i], nz[i] = x, u, sim.load_factor()
            if not np.isfinite(x).all():
                stopped = f"JSBSim's state is not finite at frame {i}"
                break
            t0 = time.perf_counter()
            sent += 1
            try:
                cmd = client.step(i * SAMPLE_DT_S, x, u, load_factor=nz[i])
            except ServerErrorReply as e:  # hold the previous commands
                error_replies += 1
                errors.append(str(e))
            except NoReplyError as e:
                unanswered += 1
                errors.append(str(e))
                if (unanswered >= 5 and answered == 0) or "port closed" in str(e):
                    stopped = f"no pilot server answers at {host}:{port}"
                    break
            else:
                rtt[i] = time.perf_counter() - t0
                answered += 1
                if i and cmd.new_flight:  # the server lost our flight (a timeout)
                    restarts.append(i)
                sim.command(cmd.commands)
            if args.realtime and time.perf_counter() > due + SAMPLE_DT_S:
                late += 1
            if not sim.run_frame():
                stopped = f"JSBSim stopped the run at frame {i}"
                break
        if answered:
            try:
                counters = client.stats()
                client.end()
            except (NoReplyError, ServerErrorReply):
                pass
    finally:
        client.close()
        if server is not None:
            server.stop()
    wall = time.perf_counter() - start
    flown = np.isfinite(states).all(axis=1)
    m = int(flown.sum())
    t = np.arange(n) * SAMPLE_DT_S

    # --- analysis on the client side: the Split-S verdict, Tacview ---------------------
    from pilotclone.maneuvers.split_s import assess_split_s

    verdict = assess_split_s(t[:m], states[:m], nz[:m]) if m > 1 else None
    if args.tacview:
        from pilotclone.interop.acmi import AcmiTrack, tacview_name, trim_callsign, write_acmi
        from pilotclone.interop.geodetic import GeoOrigin

        track = AcmiTrack(
            t[:m], states[:m], "pilotclone server", trim_callsign(args.speed, args.altitude),
            tacview_name(args.model), "Red",
        )  # fmt: skip
        write_acmi(
            args.tacview, [track], origin=GeoOrigin(LATITUDE_DEG, LONGITUDE_DEG),
            title=f"JSBSim {args.model} flown by the pilot server",
        )  # fmt: skip
    ms = rtt[np.isfinite(rtt)] * 1e3
    figures = {
        "aircraft": f"jsbsim:{args.model}:surface",
        "jsbsim_hz": args.jsbsim_hz,
        "trim": {"speed_fps": args.speed, "altitude_ft": args.altitude}
        | state_dict(states[0], controls[0]),
        "frames": m,
        "sent": sent,
        "answered": answered,
        "error_replies": error_replies,
        "unanswered": unanswered,
        "errors": errors[:5],
        "server_errors": None
        if counters is None
        else sum(v for k, v in counters.items() if k.startswith("error_")),
        "new_flights_midway": restarts,
        "stopped": stopped,
        "simulated_s": (m - 1) * SAMPLE_DT_S,
        "wall_s": wall,
        "realtime": args.realtime,
        "deadline_misses": late if args.realtime else None,
        "rtt_ms_p50": float(np.percentile(ms, 50)) if ms.size else None,
        "rtt_ms_p99": float(np.percentile(ms, 99)) if ms.size else None,
        "rtt_ms_max": float(ms.max()) if ms.size else None,
        "first_states": states[: min(m, 3)].tolist(),
        "final": state_dict(states[m - 1], controls[m - 1]) if m else None,
        "split_s": None
        if verdict is None
        else {"success": bool(verdict.success), "failed": verdict.failed()},
        "tacview": args.tacview,
    }
    if args.json:
        print(json.dumps(_finite(figures), allow_nan=False))
    else:
        print(
            f"flew JSBSim's {args.model} from {args.speed:g} ft/s, {args.altitude:g} ft at "
            f"{args.jsbsim_hz} Hz: {answered} of {sent} frames answered "
            f"({error_replies} error replies, {unanswered} unanswered), "
            f"{figures['simulated_s']:.2f} s simulated in {wall:.1f} s"
        )
        if ms.size:
            print(
                f"round trip: p50 {figures['rtt_ms_p50']:.3f} ms, p99 "
                f"{figures['rtt_ms_p99']:.3f} ms, max {figures['rtt_ms_max']:.3f} ms"
                + (f"; {late} frames missed their deadline" if args.realtime else "")
            )
        for e in errors[:3]:
            print(f"  {e}")
        if verdict is not None:
            failed = ", ".join(verdict.failed()) or "none"
            print(f"Split-S: {'success' if verdict.success else 'failure'} (failed: {failed})")
    if stopped:
        print(f"error: {stopped}", file=sys.stderr)
    return 2 if stopped and answered == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
