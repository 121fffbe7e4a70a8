"""``pilotclone export``: a policy checkpoint to an ONNX model (docs/interop.md, "Export")."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AsJson


@user_errors()
def export(
    policy: Annotated[Path, typer.Option(help="Checkpoint, or a training run folder.")],
    onnx: Annotated[Path, typer.Option(help="ONNX file to write (FILE.onnx).")],
    opset: Annotated[
        int | None, typer.Option(help="ONNX opset (the exporter's default if not given).")
    ] = None,
    as_json: AsJson = False,
) -> None:
    """Export a policy's flying network (encoder and prediction branch) to ONNX.

    The batch axis is dynamic; the feature scaling, features, window and control limits are
    recorded in the model's metadata. The file is written only if onnxruntime's commands
    match torch's within 1e-5 on random windows. Fly it with `evaluate --policy FILE.onnx`.
    """
    from pilotclone.policy.checkpoint import load_checkpoint
    from pilotclone.policy.loading import ONNX_SUFFIX
    from pilotclone.policy.onnx import OnnxPolicyError, export_onnx

    if policy.suffix.lower() == ONNX_SUFFIX:
        raise OnnxPolicyError(
            f"{policy}: already an ONNX model; --policy takes a checkpoint or a training run"
        )
    created = next((p for p in reversed(onnx.parents) if not p.exists()), None)
    r = export_onnx(load_checkpoint(policy), onnx, opset=opset)
    if as_json:
        extra = {"created_folder": str(created)} if created is not None else {}
        typer.echo(strictjson.dumps({"policy": str(policy), **r.as_dict(), **extra}))
        return
    if created is not None:
        typer.echo(f"created the folder {created}")
    typer.echo(
        f"{policy} -> {r.path} ({r.bytes:,} bytes, opset {r.opset}, {r.n_parameters:,} "
        f"parameters): windows (batch, {r.window}, {r.n_features}) -> commands (batch, 4)\n"
        f"onnxruntime vs torch on random windows (batch {', '.join(map(str, r.parity_batches))}):"
        f" max |difference| {r.parity_max_abs_diff:.2g}"
    )
