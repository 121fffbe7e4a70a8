"""pilotclone: learn an expert pilot's behaviour from demonstrations and fly it in closed loop."""

import os

# Both torch and the physics kernels (numba, parallel over a batch of 64 aircraft or more) run
# OpenMP thread pools. With the default active wait, the workers of one pool spin on the cores
# the other needs after each of its parallel regions: a closed-loop flight of a learned pilot
# over 72 aircraft then took 7x longer on 2 cores (docs/networks.md, "Thread pools"). Passive
# waiting costs torch's training nothing measurable. Only effective before torch and numba
# start their runtimes (the console script imports this first); a value set by the user stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# numpy's OpenBLAS threads the learned pilot's small matrix products (a batch of up to a few
# hundred aircraft by 64-128 channels), where waking a second thread costs more than it
# saves; with torch training on the other core it made the same flight 3-4x slower.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from pilotclone.errors import PilotcloneError

__version__ = "0.1.0"
__all__ = ["PilotcloneError", "__version__"]
