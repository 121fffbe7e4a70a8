from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pilotclone.data.demos import DemoSpec, generate_demos, write_demos


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def small_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight guided Split-S runs (4 speeds x 2 altitudes)."""
    out = tmp_path_factory.mktemp("demos")
    sp = (650.0, 700.0, 750.0, 800.0) * 2
    al = (12000.0,) * 4 + (16000.0,) * 4
    write_demos(generate_demos(DemoSpec(sp, al)), out)
    return out


@pytest.fixture(scope="session")
def failing_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("faildemos")
    sp, al = (700.0, 750.0, 800.0, 900.0), (15000.0, 15000.0, 15000.0, 10000.0)
    write_demos(generate_demos(DemoSpec(sp, al, mode="replay")), out)
    return out
