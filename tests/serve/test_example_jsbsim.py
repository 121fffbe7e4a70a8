"""examples/fly_jsbsim.py end to end: JSBSim's F-16 (surface mode) flown by the pilot server
over UDP for a few seconds with the native-F-16 test policy (its flight context overridden):
the loop runs and every frame is answered. Whether the maneuver succeeds is not asserted (a
native-F-16 pilot is not trained for JSBSim's F-16)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("jsbsim")
pytestmark = pytest.mark.jsbsim

EXAMPLE = Path(__file__).parents[2] / "examples" / "fly_jsbsim.py"


def _example():
    spec = importlib.util.spec_from_file_location("fly_jsbsim", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_jsbsim_f16_flies_through_the_server_and_every_frame_is_answered(
    policy_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ex = _example()
    base = ["--policy", str(policy_file), "--aircraft", "jsbsim:f16:surface", "--backend", "torch"]
    # the native-F-16 policy is refused for JSBSim's F-16 without the override, naming why
    assert ex.main([*base, "--seconds", "1", "--fast"]) == 2
    out = capsys.readouterr().out
    assert "error: the policy was trained in another flight context" in out
    assert "aircraft: 'f16' -> 'jsbsim:f16:surface'" in out
    # with it: 3 s paced to the wall clock, each frame answered, no error reply
    rc = ex.main([*base, "--allow-context-mismatch", "--seconds", "3", "--json"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "warning: flying outside the policy's flight context" in out
    d = json.loads(out.strip().splitlines()[-1])
    assert d["aircraft"] == "jsbsim:f16:surface" and d["frames"] == 76
    assert d["answered"] == d["frames"] and d["server_errors"] == 0
    assert d["new_flights_midway"] == [] and d["wall_s"] >= 3.0
    assert isinstance(d["deadline_misses"], int) and d["rtt_ms_p50"] > 0
