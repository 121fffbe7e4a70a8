"""Policy files of either kind, and the pilot that flies one: :func:`load_policy` reads an
exported ONNX model (a path ending in :data:`ONNX_SUFFIX`) or a checkpoint (anything else: a
file or a training run folder), and :func:`learned_pilot` builds the pilot for it on an
aircraft (torch for a checkpoint, onnxruntime for an ONNX model)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint
from pilotclone.policy.onnx import OnnxPilot, OnnxPolicy, load_onnx_policy
from pilotclone.policy.runtime import PolicyPilot, WindowedPilot

#: The suffix that makes :func:`load_policy` read an exported ONNX model.
ONNX_SUFFIX = ".onnx"


def load_policy(path: str | Path) -> PolicyCheckpoint | OnnxPolicy:
    """A policy file of either kind: a path ending in ``.onnx`` is read as an exported ONNX
    model (:func:`pilotclone.policy.onnx.load_onnx_policy`), anything else as a checkpoint or
    a training run folder (:func:`~pilotclone.policy.checkpoint.load_checkpoint`)."""
    if Path(path).suffix.lower() == ONNX_SUFFIX:
        return load_onnx_policy(path)
    return load_checkpoint(path)


def learned_pilot(policy: PolicyCheckpoint | OnnxPolicy, aircraft, **kwargs: Any) -> WindowedPilot:
    """The pilot flying ``policy`` on ``aircraft`` (its limits and load factor): a
    :class:`PolicyPilot` (torch) for a checkpoint, an
    :class:`~pilotclone.policy.onnx.OnnxPilot` (onnxruntime) for an ONNX policy. ``kwargs``
    go to the pilot (``threads``)."""
    if isinstance(policy, PolicyCheckpoint):
        return PolicyPilot.for_aircraft(policy, aircraft, **kwargs)
    if isinstance(policy, OnnxPolicy):
        return OnnxPilot.for_aircraft(policy, aircraft, **kwargs)
    raise TypeError(
        f"a learned pilot flies a PolicyCheckpoint or an OnnxPolicy, not a {type(policy).__name__}"
    )
