"""``pilotclone convert-checkpoint`` (a trusted pickled policy file to the safetensors format)
and ``pilotclone ensemble`` (several policies flown as one)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AsJson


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


@user_errors()
def ensemble(
    policies: Annotated[
        list[Path],
        typer.Argument(
            help="Two or more checkpoints or training/DAgger run folders (their best.pt)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Checkpoint file to write.")],
    iterations: Annotated[
        bool,
        typer.Option(
            "--iterations",
            help="Every DAgger loop folder given contributes the policy of each iteration it "
            "completed (iter-1 ... iter-N), not only its kept one: a snapshot ensemble.",
        ),
    ] = False,
    as_json: AsJson = False,
) -> None:
    """Combine learned pilots into one that flies the mean of their commands.

    The members must share features, window, network sizes, feature scaling, aircraft and
    flight context (independent DAgger loops of different seeds on the same demonstrations
    do); the first difference is named otherwise. The result flies wherever a checkpoint
    does (evaluate, fly, serve, export).
    """
    from pilotclone.policy.ensemble import describe, write_ensemble

    ens = write_ensemble(policies, out, iterations=iterations)
    d = {"out": str(out), **describe(ens)}
    if as_json:
        typer.echo(strictjson.dumps(d))
        return
    typer.echo(
        f"{out}: ensemble of {ens.members} {ens.config.feature_set} networks "
        f"(window {ens.config.window}, aircraft {ens.aircraft}), the mean of their commands:"
    )
    for m in d["sources"]:
        typer.echo(f"  {m['source']}  seed {m['seed']}  sha256 {m['sha256'][:16]}...")
