"""Policy layer: the composite LSTM autoencoder, its checkpoint, and the step-wise runtime."""

from pilotclone.policy.checkpoint import CheckpointError, PolicyCheckpoint, load_checkpoint
from pilotclone.policy.model import CompositeLSTMAutoencoder, PolicyConfig
from pilotclone.policy.runtime import PolicyPilot

__all__ = [
    "CheckpointError",
    "CompositeLSTMAutoencoder",
    "PolicyCheckpoint",
    "PolicyConfig",
    "PolicyPilot",
    "load_checkpoint",
]
