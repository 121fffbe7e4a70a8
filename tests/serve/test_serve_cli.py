"""``pilotclone serve`` and ``pilotclone bench server``: errors, a real server process."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pilotclone import strictjson
from pilotclone.aircraft import F16
from pilotclone.cli import app
from pilotclone.serve import PilotClient

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "msg"),
    [
        ([], "--pilot policy needs --policy CKPT"),
        (["--pilot", "pilot9"], "unknown pilot 'pilot9'; valid: policy, expert"),
        (["--policy", "{missing}"], "no such checkpoint file"),
        (["--pilot", "expert", "--policy", "{policy}"], "--policy is for --pilot policy"),
        (["--policy", "{policy}", "--aircraft", "f99"], "a policy for 'f16', not for 'f99'"),
        (["--pilot", "expert", "--session-timeout", "0"], "session timeout must be > 0 s"),
        (["--pilot", "expert", "--port", "70000"], "port must be 0..65535"),
        (["--policy", "{policy}", "--backend", "tf"], "unknown backend 'tf'; valid: auto, torch"),
        (["--pilot", "expert", "--backend", "torch"], "--backend is for --pilot policy"),
        (["--policy", "{onnx}", "--backend", "torch"], "runs on onnxruntime, not torch"),
        (["--pilot", "expert", "--expert", "ndi:max-g=10"], "max-g 10 is outside 2..9 g"),
        (["--policy", "{policy}", "--expert", "ndi:max-g=8"], "--expert is for --pilot expert"),
    ],
)
def test_serve_bad_input(args: list[str], msg: str, policy_file: Path, tmp_path: Path) -> None:
    subst = {
        "{missing}": str(tmp_path / "missing.pt"),
        "{policy}": str(policy_file),
        "{onnx}": str(tmp_path / "p.onnx"),
    }
    r = runner.invoke(app, ["serve", *(subst.get(a, a) for a in args)])
    assert r.exit_code == 2, r.output
    assert msg in r.output


def test_serve_port_in_use() -> None:
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        r = runner.invoke(app, ["serve", "--pilot", "expert", "--port", str(port)])
    finally:
        taken.close()
    assert r.exit_code == 2
    assert f"error: UDP port {port} on 127.0.0.1 is in use" in r.output
    assert "--port" in r.output


@pytest.mark.parametrize(
    ("stop", "pilot", "banner"),
    [
        (signal.SIGINT, "policy", r"the learned pilot \(dcm24, window 8, torch\) on f16"),
        (signal.SIGTERM, "expert", r"the NDI expert, guided Split-S, on f16"),
    ],
)
def test_serve_command_answers_and_stops_on_signal(
    policy_file: Path, stop: int, pilot: str, banner: str
) -> None:
    cmd = [sys.executable, "-c", "from pilotclone.cli import app; app()", "serve"]
    cmd += ["--pilot", pilot, "--port", "0"]
    # the torch backend stated: the default (onnxruntime) exports first (test_serve_backend)
    cmd += ["--policy", str(policy_file), "--backend", "torch"] if pilot == "policy" else []
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=dict(os.environ)
    )
    try:
        line = proc.stderr.readline()
        m = re.search(rf"serving {banner} on udp://(.+):(\d+) \(wire format version 2", line)
        assert m, line
        tp = F16().trim(750.0, 15000.0)
        client = PilotClient(m.group(1), int(m.group(2)), timeout_s=5.0)
        cmd0 = client.step(0.0, tp.state, tp.controls, load_factor=1.0)
        assert cmd0.new_flight and cmd0.phase == (-1 if pilot == "policy" else 0)
        assert client.stats()["steps"] == 1
        client.close()
        time.sleep(0.1)
        proc.send_signal(stop)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "stopped: 2 datagrams, 1 steps, 1 flights, 0 timeouts, 0 late, 0 errors" in err


@pytest.mark.slow  # a spawned server process importing torch: ~20 s on a loaded 2-core machine
def test_bench_server_json(policy_file: Path) -> None:
    r = runner.invoke(
        app, ["bench", "server", "--policy", str(policy_file), "--seconds", "0.3", "--json"]
    )
    assert r.exit_code == 0, r.output
    d = strictjson.loads(r.stdout)
    assert d["latency_frames"] == 30
    assert 0 < d["rtt_p50_ms"] <= d["rtt_p99_ms"] <= d["rtt_max_ms"]
    assert d["latency_errors"] == 0
    rows = {(w["pilot"], w["rate_hz"]): w for w in d["rates"]}
    assert set(rows) == {(p, hz) for p in ("learned pilot", "expert") for hz in (100, 1000, 5000)}
    for w in rows.values():
        assert w["sent"] == round(0.3 * w["rate_hz"]) and w["other_errors"] == 0
        # every frame the server read got a command or SUPERSEDED, none both
        assert w["served"] + w["superseded"] + w["missed"] == w["sent"]
        assert w["lost"] <= w["missed"] and w["served"] > 0
        assert w["server_cpu_ms_per_frame"] > 0
    assert "dcm24, window 8, hidden 8" in d["pilot"]
