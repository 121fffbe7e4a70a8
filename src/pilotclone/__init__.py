"""pilotclone: learn an expert pilot's behaviour from demonstrations and fly it in closed loop."""

from pilotclone.errors import PilotcloneError

__version__ = "0.1.0"
__all__ = ["PilotcloneError", "__version__"]
