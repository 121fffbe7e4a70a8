"""Pilot-server speed on loopback: round-trip latency at 100 Hz, and a 1,000 Hz client.

The server runs in its own process (spawned, as ``pilotclone serve`` would run beside a
simulator) with the learned pilot on torch or onnxruntime (``backend``; a checkpoint is
exported to ONNX for onnxruntime): ``--policy CKPT`` (or an exported ``.onnx`` model), or by
default an untrained network of the default size (:class:`~pilotclone.policy.PolicyConfig`,
``dcm24`` features) whose scaler is fitted on one expert Split-S, since latency depends on
the network's size, not on its weights. The frames sent are that expert flight's states,
applied controls and load factor (705 samples at 0.04 s; at 100 Hz a RESET starts the
flight again after the last one, at 1,000 Hz the frames cycle while the flight's time goes
on).

* **Latency** (goal p99 < 2 ms, issue 10): :class:`~pilotclone.serve.client.PilotClient`
  sends one frame every 10 ms (100 Hz) for ``latency_seconds`` and waits for each reply;
  the round trip is timed from before the send to after the reply is decoded. The same
  pilot's in-process ``act`` on the same frames is timed as the peer figure (what the
  server adds is the difference), and so is :meth:`PilotServer.handle` on the same frames
  (decoding, the session's rules, the pilot, encoding: the server's work without sockets);
  the rest of the round trip is the two sockets and the scheduler waking each process.
* **1,000 Hz** (goal: nothing lost, nothing missed): a raw socket sends one frame every
  1 ms for ``burst_seconds`` without waiting, and collects replies in between. *Packets
  lost*: frames sent that the server did not receive (its STATS counter before and after).
  *Replies missed*: frames sent that got no reply by 0.5 s after the last one; *late*: replies
  that came after the next frame was due. *Server CPU a frame*: the server process's CPU
  time over the run divided by the frames it answered (what a free core must give it: below
  1 ms, a 1,000 Hz client can be kept up with).

Both processes inherit the caller's CPU affinity (``taskset -c 1`` puts them on one core).
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pilotclone.aircraft import F16
from pilotclone.policy import PolicyCheckpoint, PolicyConfig
from pilotclone.sim.trajectory import Trajectory

LATENCY_RATE_HZ = 100.0
#: the client rates of the sweep (frames/s), each for ``burst_seconds``
SWEEP_RATES_HZ = (100.0, 1000.0, 5000.0)
GOAL_P99_MS = 2.0
_DRAIN_S = 0.5


@dataclass(frozen=True)
class RateRow:
    """A client sending frames at ``rate_hz`` without waiting, for ``seconds``: how the server
    answered. *lost*: sent frames the server never received (its STATS counter); *served*:
    COMMAND replies; *superseded*: SUPERSEDED replies (a newer frame of the session was read
    with it); *missed*: frames with no reply by 0.5 s after the last; *late*: replies the
    server flagged past its deadline. Ages: the server's own (``age_us``) of the COMMAND
    replies, and the round trip the client saw (send to reply). CPU: the server process's
    CPU time over the run per frame it received."""

    pilot: str
    rate_hz: float
    seconds: float
    sent: int
    achieved_hz: float
    lost: int
    served: int
    superseded: int
    other_errors: int
    missed: int
    late: int
    age_p50_ms: float | None
    age_p99_ms: float | None
    age_max_ms: float | None
    rtt_p50_ms: float | None
    rtt_p99_ms: float | None
    rtt_max_ms: float | None
    server_cpu_ms_per_frame: float | None


@dataclass(frozen=True)
class ServerBenchResult:
    pilot: str
    latency_rate_hz: float
    latency_frames: int
    rtt_p50_ms: float
    rtt_p99_ms: float
    rtt_max_ms: float
    in_process_p50_ms: float
    in_process_p99_ms: float
    handle_p50_ms: float
    handle_p99_ms: float
    latency_errors: int
    goal_p99_ms: float
    goal_met: bool
    #: one row per pilot and client rate (:class:`RateRow` as a dict)
    rates: list[dict]

    def as_dict(self) -> dict:
        return asdict(self)


def untrained_policy(
    config: PolicyConfig | None = None, *, seed: int = 0, flight: Trajectory | None = None
) -> PolicyCheckpoint:
    """A policy of ``config`` (default: the default network on ``dcm24`` features) with
    random weights (torch seeded with ``seed``), its scaler fitted on the features of
    ``flight`` (default: the guided expert's Split-S from 750 ft/s, 15,000 ft). For speed
    figures and tests of the plumbing, never for flying well."""
    import torch

    from pilotclone.data.features import compute_features, feature_names
    from pilotclone.data.windows import MinMaxScaler
    from pilotclone.policy import CompositeLSTMAutoencoder

    cfg = config or PolicyConfig(feature_set="dcm24")
    ac = F16()
    if flight is None:
        flight = expert_flight(ac)
    x = np.array(flight.states)
    x[..., 3] = np.unwrap(x[..., 3], axis=1)
    x[..., 5] = np.unwrap(x[..., 5], axis=1)
    u = ac.control_limits.normalise(flight.controls)
    f = compute_features(cfg.feature_set, x, u, flight.load_factor, flight.time_s, x[:, :1])
    names = feature_names(cfg.feature_set)
    with torch.random.fork_rng():  # seeded here, the caller's torch RNG left as it was
        torch.manual_seed(seed)
        model = CompositeLSTMAutoencoder(len(names), cfg)
    return PolicyCheckpoint(cfg, names, MinMaxScaler.fit(f), model.state_dict())


def expert_flight(
    aircraft: F16 | None = None, speed_fps: float = 750.0, altitude_ft: float = 15000.0
) -> Trajectory:
    """The guided expert's Split-S from one trim point (705 samples)."""
    from pilotclone.evaluate.closed_loop import expert_reference

    ac = aircraft or F16()
    return expert_reference(ac, [ac.trim(speed_fps, altitude_ft)])


def _serve_child(policy: str, conn) -> None:  # runs in the spawned process
    import threading

    import torch

    from pilotclone.policy.loading import load_policy
    from pilotclone.serve.server import PilotServer, policy_spec

    torch.set_num_threads(1)
    if policy == "expert":
        from pilotclone.serve.server import expert_spec

        spec = expert_spec(F16())
    else:
        spec = policy_spec(load_policy(policy), F16(), threads=1)
    server = PilotServer(spec, port=0)
    conn.send(server.address)

    def control() -> None:  # "cpu": this process's CPU seconds so far; anything else: stop
        while conn.recv() == "cpu":
            conn.send(time.process_time())
        server.stop()

    threading.Thread(target=control, daemon=True).start()
    server.serve_forever()


def _pctl(ms: np.ndarray, q: float) -> float:
    return float(np.percentile(ms, q))


def _frames(flight: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return flight.time_s, flight.states[0], flight.controls[0], flight.load_factor[0]


def run_server_benchmark(
    *,
    policy: str | Path | None = None,
    backend: str = "torch",
    latency_seconds: float = 10.0,
    burst_seconds: float = 10.0,
    rates: tuple[float, ...] = SWEEP_RATES_HZ,
) -> ServerBenchResult:
    """Start a server process, measure, stop it (see the module's description). ``backend``:
    ``torch`` or ``onnxruntime`` (a checkpoint is exported first); an ``.onnx`` ``policy``
    runs on onnxruntime whatever ``backend`` says."""
    import torch

    from pilotclone.policy.loading import ONNX_SUFFIX, load_policy
    from pilotclone.serve.client import PilotClient
    from pilotclone.serve.server import PilotServer, policy_spec
    from pilotclone.serve.wire import MessageType, encode_request

    if backend not in ("torch", "onnxruntime"):
        raise ValueError(f"unknown backend {backend!r}; valid: torch, onnxruntime")
    ac = F16()
    flight = expert_flight(ac)
    ts, xs, us, ans = _frames(flight)
    n_frames = ts.size
    with tempfile.TemporaryDirectory() as tmp:
        untrained = policy is None
        if policy is None:
            from pilotclone.policy.checkpoint import save_checkpoint

            policy = save_checkpoint(untrained_policy(flight=flight), Path(tmp) / "p.pt")
        if backend == "onnxruntime" and Path(policy).suffix.lower() != ONNX_SUFFIX:
            from pilotclone.policy.onnx import export_onnx

            onnx_path = Path(tmp) / "p.onnx"
            export_onnx(load_policy(policy), onnx_path)
            policy = onnx_path
        loaded = load_policy(policy)
        spec = policy_spec(loaded, ac, threads=1)
        cfg = loaded.config
        desc = spec.description.replace(
            f"window {cfg.window},",
            f"window {cfg.window}, hidden {cfg.hidden}{', untrained' if untrained else ''},",
        )
        ctx = mp.get_context("spawn")
        proc, parent = _start_child(ctx, str(policy))
        try:
            host, port = parent.recv()
            # --- peer: the same pilot in-process ---
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            try:
                an_now = ans[:1].copy()
                local = spec.make(lambda: an_now)
                inproc = []
                local.reset([ac.trim(750.0, 15000.0)])
                for i in range(1, n_frames):
                    an_now[0] = ans[i]
                    t0 = time.perf_counter()
                    local.act(ts[i], xs[i : i + 1], us[i : i + 1])
                    inproc.append(time.perf_counter() - t0)
                # the server's own work per frame, without the sockets: PilotServer.handle
                local_server = PilotServer(spec, port=0)
                handled = []
                for i in range(n_frames):
                    packet = encode_request(MessageType.STEP, 1, 1 + i, ts[i], xs[i], us[i], ans[i])
                    t0 = time.perf_counter()
                    local_server.handle(packet, ("127.0.0.1", 1), time.monotonic())
                    handled.append(time.perf_counter() - t0)
                local_server.stop()
            finally:
                torch.set_num_threads(threads)
            inproc_ms = np.array(inproc) * 1e3
            handle_ms = np.array(handled[1:]) * 1e3  # less the flight's first frame (reset)
            # --- latency at 100 Hz through the client library ---
            client = PilotClient(host, port, session_id=1, timeout_s=0.5, retries=0)
            rtts, errors = [], 0
            period = 1.0 / LATENCY_RATE_HZ
            n_lat = int(round(latency_seconds * LATENCY_RATE_HZ))
            start = time.perf_counter()
            for k in range(n_lat + 20):  # the first 20 warm the path and are not counted
                i = k % n_frames
                if i == 0 and k:
                    client.reset()
                delay = start + k * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                t0 = time.perf_counter()
                try:
                    client.step(ts[i], xs[i], us[i], load_factor=ans[i])
                except Exception:
                    errors += 1
                    continue
                if k >= 20:
                    rtts.append(time.perf_counter() - t0)
            client.reset()
            rtt_ms = np.array(rtts) * 1e3
            rows = [
                _sweep(host, port, parent, "learned pilot", rate, burst_seconds, (ts, xs, us, ans))
                for rate in rates
            ]
            client.end()
            client.close()
        finally:
            _stop_child(proc, parent)
        # --- the same rates to the expert, in a server of its own ---
        eproc, eparent = _start_child(ctx, "expert")
        try:
            ehost, eport = eparent.recv()
            rows += [
                _sweep(ehost, eport, eparent, "expert", rate, burst_seconds, (ts, xs, us, ans))
                for rate in rates
            ]
        finally:
            _stop_child(eproc, eparent)
    p99 = _pctl(rtt_ms, 99) if rtt_ms.size else float("nan")
    return ServerBenchResult(
        pilot=desc,
        latency_rate_hz=LATENCY_RATE_HZ,
        latency_frames=int(rtt_ms.size),
        rtt_p50_ms=_pctl(rtt_ms, 50),
        rtt_p99_ms=p99,
        rtt_max_ms=float(rtt_ms.max()),
        in_process_p50_ms=_pctl(inproc_ms, 50),
        in_process_p99_ms=_pctl(inproc_ms, 99),
        handle_p50_ms=_pctl(handle_ms, 50),
        handle_p99_ms=_pctl(handle_ms, 99),
        latency_errors=errors,
        goal_p99_ms=GOAL_P99_MS,
        goal_met=bool(p99 < GOAL_P99_MS),
        rates=[asdict(r) for r in rows],
    )


def _start_child(ctx, policy: str):
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_serve_child, args=(policy, child), daemon=True)
    proc.start()
    waited = time.monotonic()
    while not parent.poll(0.2):
        if not proc.is_alive():
            raise RuntimeError(
                f"the benchmark's pilot server process exited (code {proc.exitcode}) before it "
                "listened"
            )
        if time.monotonic() - waited > 300.0:
            raise RuntimeError("the benchmark's pilot server did not start within 300 s")
    return proc, parent


def _stop_child(proc, parent) -> None:
    try:
        parent.send("stop")
    except (BrokenPipeError, OSError):
        pass
    proc.join(timeout=10.0)
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout=5.0)


def _ms(v: np.ndarray, q: float | None) -> float | None:
    if not v.size:
        return None
    return float(v.max()) if q is None else _pctl(v, q)


def _sweep(host: str, port: int, conn, pilot: str, rate: float, seconds: float, frames) -> RateRow:
    """One :class:`RateRow`: a fresh session sends at ``rate`` without waiting."""
    from pilotclone.serve.client import PilotClient
    from pilotclone.serve.wire import (
        ErrorCode,
        MessageType,
        ReplyFlag,
        decode_reply,
        encode_request,
    )

    ts, xs, us, ans = frames
    n_frames = ts.size
    stats = PilotClient(host, port, session_id=99, timeout_s=30.0, retries=1)
    before = stats.stats()
    conn.send("cpu")
    cpu_before = conn.recv()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    sock.connect((host, port))
    sid = 1000 + int(rate)
    n = max(1, int(round(seconds * rate)))
    dt = float(ts[1] - ts[0])  # the flight's time goes on at 0.04 s a frame; the states cycle
    packets = [
        encode_request(
            MessageType.STEP, sid, 1 + k, k * dt, *(a[k % n_frames] for a in (xs, us, ans))
        )
        for k in range(n)
    ]
    sent_at, got_at = np.full(n, np.nan), np.full(n, np.nan)
    age = np.full(n, np.nan)
    kind = np.zeros(n, dtype=np.int8)  # 1 served, 2 superseded, 3 other error
    late = 0
    sock.setblocking(False)

    def collect(until: float) -> None:
        nonlocal late
        while True:
            try:
                data = sock.recv(4096)
            except BlockingIOError:
                if time.perf_counter() >= until:
                    return
                continue
            now = time.perf_counter()
            try:
                r = decode_reply(data)
            except Exception:
                continue
            if r.session != sid or not 1 <= r.seq <= n:
                continue
            j = r.seq - 1
            got_at[j] = now
            if r.flags & ReplyFlag.LATE:
                late += 1
            if r.type == MessageType.COMMAND:
                kind[j], age[j] = 1, r.age_us / 1e3
            elif r.error == ErrorCode.SUPERSEDED:
                kind[j] = 2
            else:
                kind[j] = 3

    period = 1.0 / rate
    start = time.perf_counter()
    for k in range(n):
        collect(start + k * period)
        sent_at[k] = time.perf_counter()
        sock.send(packets[k])
    collect(time.perf_counter() + _DRAIN_S)
    sock.close()
    after = stats.stats()
    conn.send("cpu")
    cpu_s = conn.recv() - cpu_before
    stats.close()
    received = after["received"] - before["received"] - 1  # less the STATS request itself
    served = kind == 1
    rtt = (got_at[served] - sent_at[served]) * 1e3
    ages = age[served]
    elapsed = sent_at[-1] - sent_at[0]
    return RateRow(
        pilot=pilot,
        rate_hz=float(rate),
        seconds=float(seconds),
        sent=n,
        achieved_hz=float((n - 1) / elapsed) if elapsed > 0 else float("nan"),
        lost=int(n - received),
        served=int(served.sum()),
        superseded=int((kind == 2).sum()),
        other_errors=int((kind == 3).sum()),
        missed=int(np.sum(~np.isfinite(got_at))),
        late=late,
        age_p50_ms=_ms(ages, 50),
        age_p99_ms=_ms(ages, 99),
        age_max_ms=_ms(ages, None),
        rtt_p50_ms=_ms(rtt, 50),
        rtt_p99_ms=_ms(rtt, 99),
        rtt_max_ms=_ms(rtt, None),
        server_cpu_ms_per_frame=1e3 * cpu_s / received if received > 0 else None,
    )


def format_server_benchmark(r: ServerBenchResult) -> str:
    goal = "met" if r.goal_met else "NOT met"

    def f(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    lines = [
        f"pilot server on loopback, {r.pilot}",
        f"round trip at {r.latency_rate_hz:.0f} Hz ({r.latency_frames} frames): p50 "
        f"{r.rtt_p50_ms:.3f} ms, p99 {r.rtt_p99_ms:.3f} ms, max {r.rtt_max_ms:.3f} ms "
        f"(goal p99 < {r.goal_p99_ms:g} ms: {goal}); {r.latency_errors} errors",
        f"  same pilot in-process: p50 {r.in_process_p50_ms:.3f} ms, "
        f"p99 {r.in_process_p99_ms:.3f} ms; the server's handling of a frame without "
        f"sockets: p50 {r.handle_p50_ms:.3f} ms, p99 {r.handle_p99_ms:.3f} ms",
        "clients sending without waiting (a fresh session each; ms; age: the server's, "
        "round trip: the client's):",
        f"{'pilot':14s} {'Hz':>5s} {'sent':>6s} {'lost':>5s} {'served':>6s} {'supers.':>7s} "
        f"{'missed':>6s} {'late':>5s} {'age p50/p99/max':>18s} {'round trip p50/p99/max':>23s} "
        f"{'cpu/frame':>9s}",
    ]
    for w in r.rates:
        lines.append(
            f"{w['pilot']:14s} {w['rate_hz']:5.0f} {w['sent']:6d} {w['lost']:5d} "
            f"{w['served']:6d} {w['superseded']:7d} {w['missed']:6d} {w['late']:5d} "
            f"{f(w['age_p50_ms']) + '/' + f(w['age_p99_ms']) + '/' + f(w['age_max_ms']):>18s} "
            f"{f(w['rtt_p50_ms']) + '/' + f(w['rtt_p99_ms']) + '/' + f(w['rtt_max_ms']):>23s} "
            f"{f(w['server_cpu_ms_per_frame']):>9s}"
        )
    return "\n".join(lines)
