"""Policy checkpoints: weights, scaler, feature list, config, data schema — a file that flies.

Written atomically (temporary name, then rename). Loading checks that the file is complete,
of this checkpoint schema, of the same data schema, and that its feature list is the one this
version computes for its feature set, and names the mismatch otherwise.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from pilotclone.atomic import atomic_path
from pilotclone.data.features import FEATURE_SETS
from pilotclone.data.files import SCHEMA_VERSION as DATA_SCHEMA_VERSION
from pilotclone.data.windows import MinMaxScaler
from pilotclone.errors import PilotcloneError
from pilotclone.policy.model import CompositeLSTMAutoencoder, PolicyConfig

CHECKPOINT_SCHEMA_VERSION = 1
KIND = "pilotclone-policy"


class CheckpointError(PilotcloneError, ValueError):
    """A checkpoint that is missing, truncated, of another schema, or for other features."""


@dataclass
class PolicyCheckpoint:
    config: PolicyConfig
    features: tuple[str, ...]
    scaler: MinMaxScaler
    state_dict: dict[str, torch.Tensor]
    aircraft: str = "f16"
    training: dict[str, Any] = field(default_factory=dict)

    def build(self) -> CompositeLSTMAutoencoder:
        model = CompositeLSTMAutoencoder(len(self.features), self.config)
        model.load_state_dict(self.state_dict)
        model.eval()
        return model


def save_checkpoint(ckpt: PolicyCheckpoint, path: str | Path, extra: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "kind": KIND,
        "schema_version": CHECKPOINT_SCHEMA_VERSION,
        "data_schema_version": DATA_SCHEMA_VERSION,
        "config": ckpt.config.to_dict(),
        "features": list(ckpt.features),
        "scaler": ckpt.scaler.to_dict(),
        "state_dict": ckpt.state_dict,
        "aircraft": ckpt.aircraft,
        "training": ckpt.training,
        **(extra or {}),
    }
    with atomic_path(path) as tmp:
        torch.save(blob, tmp)
    return path


def read_blob(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint dictionary, with clear errors for missing or damaged files."""
    path = Path(path)
    if path.is_dir():
        best = path / "checkpoints" / "best.pt"
        if not best.is_file():
            raise CheckpointError(f"{path}: a training run folder without checkpoints/best.pt")
        path = best
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    data = path.read_bytes()
    try:
        blob = torch.load(io.BytesIO(data), map_location="cpu", weights_only=False)
    except (
        zipfile.BadZipFile,
        pickle.UnpicklingError,
        RuntimeError,
        EOFError,
        OSError,
        ValueError,
    ) as e:
        raise CheckpointError(
            f"{path}: truncated or not a pilotclone checkpoint ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(blob, dict) or blob.get("kind") != KIND:
        raise CheckpointError(f"{path}: not a pilotclone policy checkpoint")
    if blob.get("schema_version") != CHECKPOINT_SCHEMA_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint schema version {blob.get('schema_version')}, this pilotclone "
            f"reads version {CHECKPOINT_SCHEMA_VERSION}"
        )
    if blob.get("data_schema_version") != DATA_SCHEMA_VERSION:
        raise CheckpointError(
            f"{path}: trained on data schema version {blob.get('data_schema_version')}, this "
            f"pilotclone writes version {DATA_SCHEMA_VERSION}"
        )
    blob["_path"] = str(path)
    return blob


def load_checkpoint(path: str | Path, *, feature_set: str | None = None) -> PolicyCheckpoint:
    """Load a checkpoint file, or a training run folder's best checkpoint."""
    blob = read_blob(path)
    where = blob["_path"]
    unknown = set(blob["config"]) - PolicyConfig.field_names()
    if unknown:
        raise CheckpointError(
            f"{where}: config has options this pilotclone does not know: {sorted(unknown)}"
        )
    try:
        config = PolicyConfig(**blob["config"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{where}: invalid config in checkpoint ({e})") from None
    feats = tuple(blob["features"])
    if feature_set is not None and feature_set != config.feature_set:
        raise CheckpointError(
            f"{where}: trained on feature set {config.feature_set!r}, asked for {feature_set!r}"
        )
    current = FEATURE_SETS.get(config.feature_set)
    if current is None or tuple(current) != feats:
        raise CheckpointError(
            f"{where}: trained on features {list(feats)}; this pilotclone's "
            f"{config.feature_set!r} is {list(current) if current else 'unknown'}"
        )
    return PolicyCheckpoint(
        config=config,
        features=feats,
        scaler=MinMaxScaler.from_dict(blob["scaler"]),
        state_dict=blob["state_dict"],
        aircraft=blob.get("aircraft", "f16"),
        training=blob.get("training", {}),
    )
