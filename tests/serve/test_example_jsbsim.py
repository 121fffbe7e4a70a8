"""examples/fly_jsbsim.py: JSBSim's own F-16 (raw ``jsbsim`` calls, the surface pass-through
copy) flown by ``pilotclone serve`` over UDP with a pilot transferred to
``jsbsim:f16:surface``.

The pilot is a tiny transfer (:func:`pilotclone.learn.transfer.run_transfer`, one INDI
demonstration, one epoch, from the untrained test policy of ``conftest.py``): it is trained
for the right aircraft, so the server serves it, but it is not expected to fly the Split-S.
What is checked is the recipe: every frame answered, no error reply, the first frame at the
trim point, the example's own trim equal to pilotclone's adapter trim, the flight equal to
the adapter's in-process flight of the same pilot, pacing and the Tacview file."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jsbsim")
pytestmark = pytest.mark.jsbsim

EXAMPLE = Path(__file__).parents[2] / "examples" / "fly_jsbsim.py"


def _example():
    spec = importlib.util.spec_from_file_location("fly_jsbsim", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def transferred(policy_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A pilot for jsbsim:f16:surface: a 1-demonstration, 1-epoch transfer (about 10 s)."""
    from pilotclone.learn.transfer import TransferConfig, run_transfer

    out = tmp_path_factory.mktemp("transfer") / "tr"
    cfg = TransferConfig(
        target="jsbsim:f16:surface",
        points=((750.0, 15000.0),),
        epochs=1,
        variants=("a",),
        eval_grids=("750@15000",),
    )
    res = run_transfer(policy_file, out, cfg)
    dest = tmp_path_factory.mktemp("policy") / "jsbsim_f16_surface.pt"
    shutil.copyfile(res.policy, dest)
    return dest


def test_the_example_samples_at_the_pilots_period() -> None:
    from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S

    ex = _example()
    assert ex.SAMPLE_DT_S == SAMPLE_DT_S
    assert ex.SPLIT_S_SECONDS == pytest.approx((N_SAMPLES - 1) * SAMPLE_DT_S)


def test_the_examples_trim_is_pilotclones_adapter_trim() -> None:
    from pilotclone.aircraft import get_aircraft

    ex = _example()
    sim = ex.JSBSimF16("f16", 100, 750.0, 15000.0)
    x, u = np.array(sim.state()), np.array(sim.applied())
    tp = get_aircraft("jsbsim:f16:surface").trim(750.0, 15000.0)
    # the tolerance a recipe must meet (alpha 0.2 deg, throttle 0.02); the same procedure
    # gives the same numbers, so much less is found
    assert math.degrees(abs(x[1] - tp.state[1])) < 0.2
    assert abs(u[0] - tp.controls[0]) < 0.02
    np.testing.assert_allclose(x, tp.state, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u, tp.controls, rtol=0, atol=1e-9)
    assert sim.load_factor() == pytest.approx(1.0, abs=0.01)  # level flight


def test_jsbsim_flies_through_the_server_and_every_frame_is_answered(
    transferred: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from pilotclone.aircraft import get_aircraft
    from pilotclone.interop.acmi import read_acmi
    from pilotclone.policy import load_checkpoint
    from pilotclone.policy.runtime import PolicyPilot
    from pilotclone.sim.rollout import rollout

    ex = _example()
    base = ["--policy", str(transferred), "--backend", "torch", "--json"]
    acmi = tmp_path / "flight.acmi"
    trim = ["--speed", "700", "--altitude", "14000"]
    rc = ex.main([*base, *trim, "--seconds", "3", "--realtime", "--tacview", str(acmi)])
    out = capsys.readouterr().out
    assert rc == 0, out
    d = json.loads(out.strip().splitlines()[-1], parse_constant=pytest.fail)
    assert d["aircraft"] == "jsbsim:f16:surface" and d["frames"] == 76
    assert d["sent"] == d["answered"] == 76
    assert d["error_replies"] == d["unanswered"] == d["server_errors"] == 0
    assert d["errors"] == [] and d["new_flights_midway"] == [] and d["stopped"] is None
    # the first frame is the trim point: speed and altitude as asked
    first = d["first_states"][0]
    assert abs(first[0] - 700.0) < 1.0 and abs(first[11] - 14000.0) < 10.0
    assert d["trim"]["pn"] == d["trim"]["pe"] == 0.0
    assert d["split_s"] is not None and isinstance(d["split_s"]["success"], bool)
    assert d["wall_s"] >= 3.0 and isinstance(d["deadline_misses"], int)  # paced
    rec = read_acmi(acmi)
    assert len(rec.frame_times) == 76 and rec.frame_times[-1] == pytest.approx(3.0)

    # the same pilot flown in-process on pilotclone's adapter flies the same flight
    ac = get_aircraft("jsbsim:f16:surface")
    tp = ac.trim(700.0, 14000.0)
    pilot = PolicyPilot.for_aircraft(load_checkpoint(transferred), ac)
    traj = rollout(ac, pilot, [tp], n_samples=76)
    np.testing.assert_allclose(d["first_states"], traj.states[0, :3], rtol=1e-9, atol=1e-9)
    fin = d["final"]
    last = traj.states[0, -1]
    assert fin["vt"] == pytest.approx(last[0], abs=1e-6)
    assert fin["alpha_deg"] == pytest.approx(math.degrees(last[1]), abs=1e-6)
    assert fin["h"] == pytest.approx(last[11], abs=1e-6)
    assert fin["elevator_deg"] == pytest.approx(traj.controls[0, -1, 1], abs=1e-6)


def test_a_policy_for_another_aircraft_is_refused_by_the_server(
    policy_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ex = _example()
    rc = ex.main(["--policy", str(policy_file), "--backend", "torch", "--seconds", "1"])
    out = capsys.readouterr().out
    assert rc == 2, out
    assert "error: pilotclone serve exited (2)" in out
    assert "a policy for 'f16', not for 'jsbsim:f16:surface'" in out
    assert ex.main(["--connect", "127.0.0.1:9", "--jsbsim-hz", "100", "--seconds", "1"]) == 2
    assert "no pilot server answers" in capsys.readouterr().err
