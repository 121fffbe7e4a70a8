"""``pilotclone convert-checkpoint``: a trusted pickled policy file to the safetensors format."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone.cli.errors import user_errors


@user_errors()
def convert_checkpoint(
    old: Annotated[
        Path,
        typer.Argument(
            help="Pickled checkpoint (torch.save) of a pilotclone before checkpoint format 2."
        ),
    ],
    new: Annotated[Path, typer.Argument(help="Checkpoint file to write, in the current format.")],
) -> None:
    """Convert a trusted pickled policy checkpoint OLD to the current format at NEW.

    NEW holds safetensors weights and JSON metadata; a last.pt keeps its resume state.

    OLD is read with torch.load(weights_only=True), tensors and plain data only; trust it.
    """
    from pilotclone.policy.checkpoint import FORMAT_VERSION, convert_legacy_checkpoint

    dst = convert_legacy_checkpoint(old, new)
    typer.echo(f"{old} -> {dst} (checkpoint format {FORMAT_VERSION})")
