"""Fixtures of the pilot-server tests: a tiny untrained policy written to a file, the F-16,
and servers on a free loopback port (real sockets)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from pilotclone.aircraft import F16
from pilotclone.aircraft.base import TrimPoint
from pilotclone.bench.server import expert_flight, untrained_policy
from pilotclone.policy import PolicyCheckpoint, PolicyConfig, load_checkpoint
from pilotclone.policy.checkpoint import save_checkpoint
from pilotclone.serve import PilotServer, expert_spec, load_served_policy, policy_spec
from pilotclone.sim.trajectory import Trajectory

#: A tiny network on the dcm24 features: quick, and its commands vary with the state.
TINY = PolicyConfig(feature_set="dcm24", window=8, hidden=8, pred_hidden=8)


@pytest.fixture(scope="session")
def expert_split_s() -> Trajectory:
    """The guided expert's Split-S from 750 ft/s, 15,000 ft (the scaler's data)."""
    return expert_flight(F16())


@pytest.fixture(scope="session")
def policy_file(tmp_path_factory: pytest.TempPathFactory, expert_split_s: Trajectory) -> Path:
    """A tiny randomly initialised policy (seeded) saved as a checkpoint file."""
    path = tmp_path_factory.mktemp("policy") / "tiny.pt"
    return save_checkpoint(untrained_policy(TINY, seed=3, flight=expert_split_s), path)


@pytest.fixture(scope="session")
def tiny_policy(policy_file: Path) -> PolicyCheckpoint:
    return load_checkpoint(policy_file)


@pytest.fixture(scope="session")
def trims() -> list[TrimPoint]:
    """Two trim points of the thesis envelope."""
    ac = F16()
    return [ac.trim(750.0, 15000.0), ac.trim(650.0, 12000.0)]


@pytest.fixture
def policy_server(policy_file: Path) -> Iterator[PilotServer]:
    """The tiny policy served on torch, stated (the bit-for-bit comparisons are against the
    torch pilot in-process; the default backend is onnxruntime)."""
    policy = load_served_policy(policy_file, backend="torch")
    with PilotServer(policy_spec(policy, F16()), port=0) as server:
        assert "torch" in server.spec.description
        yield server


@pytest.fixture
def expert_server() -> Iterator[PilotServer]:
    with PilotServer(expert_spec(F16()), port=0) as server:
        yield server
