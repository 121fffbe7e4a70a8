"""Control layer: angular-rate controllers (model-based NDI) and their limit handling."""

from pilotclone.control.ndi import NDIConfig, NDIRateController

__all__ = ["NDIConfig", "NDIRateController"]
