"""pilotclone: learn an expert pilot's behaviour from demonstrations and fly it in closed loop."""

import os

# Both torch and the physics kernels (numba, parallel over a batch of 64 aircraft or more) run
# OpenMP thread pools. With the default active wait, the workers of one pool spin on the cores
# the other needs after each of its parallel regions: a closed-loop flight of a learned pilot
# over 72 aircraft then took 7x longer on 2 cores (docs/networks.md, "Thread pools"). Passive
# waiting costs torch's training nothing measurable. Only effective before torch and numba
# start their runtimes (the console script imports this first); a value set by the user stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from pilotclone.errors import PilotcloneError

__version__ = "0.1.0"
__all__ = ["PilotcloneError", "__version__"]
