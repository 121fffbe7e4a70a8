"""What importing the package does to the process."""

import os
import subprocess
import sys

import pytest


@pytest.mark.parametrize(
    ("name", "given", "expected"),
    [
        # torch's and numba's OpenMP pools share the cores: spinning workers starve the other's
        ("OMP_WAIT_POLICY", None, "PASSIVE"),
        ("OMP_WAIT_POLICY", "ACTIVE", "ACTIVE"),
        # numpy's BLAS on the learned pilot's small products: one thread
        ("OPENBLAS_NUM_THREADS", None, "1"),
        ("OPENBLAS_NUM_THREADS", "2", "2"),
    ],
)
def test_thread_pools_default_for_a_shared_machine_unless_the_user_says_otherwise(
    name, given, expected
):
    env = {k: v for k, v in os.environ.items() if k != name}
    if given is not None:
        env[name] = given
    code = f"import pilotclone, os; print(os.environ[{name!r}])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == expected
