"""pilotclone: learn an expert pilot's behaviour from demonstrations and fly it in closed loop."""

import os

# Both torch and the physics kernels (numba, parallel over a batch of 64 aircraft or more) run
# OpenMP thread pools: with the default active wait, the idle workers of one spin on the cores
# the other needs. numpy's OpenBLAS threads the learned pilot's small matrix products, where a
# second thread costs more than it saves. docs/networks.md ("Thread pools") has the
# measurements. Only effective before numpy, torch and numba load their runtimes (the console
# script imports this first); a value the user set stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pilotclone.errors import PilotcloneError

__version__ = "0.1.0"
__all__ = ["PilotcloneError", "__version__"]
