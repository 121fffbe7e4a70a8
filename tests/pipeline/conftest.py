"""The pipeline suite: the tiny configuration and the reliability suite's tools (SIGKILL at a
chosen rename, checks that every file left is whole)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "reliability"))
sys.path.insert(0, str(HERE))

#: the tests' tiny run, read over the quick profile
TINY = HERE / "tiny.toml"


@pytest.fixture
def tiny() -> Path:
    return TINY
