"""Simulation layer: rollouts of pilots and open-loop inputs on aircraft; the Trajectory."""

from pilotclone.sim.openloop import OpenLoopInput, fly_open_loop
from pilotclone.sim.trajectory import Trajectory

__all__ = ["OpenLoopInput", "Trajectory", "fly_open_loop"]
