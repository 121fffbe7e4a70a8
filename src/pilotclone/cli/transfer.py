"""``pilotclone transfer`` (a learned pilot moved to another aircraft with a few
demonstrations) and ``pilotclone compare-models`` (how different the aircraft are)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AsJson, Seed, Xcg


@user_errors()
def transfer(
    policy: Annotated[Path, typer.Option(help="Source policy: checkpoint or run folder.")],
    out: Annotated[Path, typer.Option(help="Folder to write (must be new or empty).")],
    target: Annotated[
        str, typer.Option(help="Target aircraft, e.g. jsbsim:f16:surface, jsbsim:f15:surface.")
    ] = "jsbsim:f16:surface",
    demos: Annotated[
        int, typer.Option(help="Target demonstrations, spread over the envelope.")
    ] = 4,
    points: Annotated[
        str | None,
        typer.Option(help="Trim points of the demonstrations instead: SPEED@ALT,... (ft/s@ft)."),
    ] = None,
    expert: Annotated[
        str | None,
        typer.Option(
            help="Target expert: ndi or indi, or NAME:max-g=G (default: ndi if it has "
            "equations, else indi, at the load-factor limit of the policy's own expert)."
        ),
    ] = None,
    scaling: Annotated[
        str, typer.Option(help="Input scaler: refit (on the target demos) or keep (source's).")
    ] = "keep",
    lr: Annotated[float, typer.Option(help="Fine-tuning learning rate (thesis: 1e-5).")] = 1e-5,
    epochs: Annotated[int, typer.Option(help="Epochs of the transfer (variant a).")] = 200,
    full_epochs: Annotated[int, typer.Option(help="Epochs of full fine-tuning (d).")] = 20,
    scratch_epochs: Annotated[int, typer.Option(help="Epochs from scratch (b).")] = 40,
    variants: Annotated[
        str,
        typer.Option(
            help="Variants: a transfer, b scratch, c unchanged, d full, e a + one DAgger "
            "round (two layers), f a + the Limit-DAgger loop (every layer)."
        ),
    ] = "a,b,c,d",
    grids: Annotated[str, typer.Option(help="Target grids to evaluate on.")] = "thesis56,heldout72",
    every: Annotated[int, typer.Option(help="Evaluate every k-th grid point.")] = 1,
    dagger_grid: Annotated[
        str, typer.Option(help="Variants e, f: the training grid their Limit-DAgger rounds fly.")
    ] = "thesis56",
    loop_iterations: Annotated[
        int, typer.Option(help="Variant f: Limit-DAgger iterations on the target.")
    ] = 1,
    loop_epochs: Annotated[
        int, typer.Option(help="Variant f: epochs of each retraining (closed-loop choice).")
    ] = 10,
    loop_lr: Annotated[
        float | None,
        typer.Option(help="Variant f: learning rate of each retraining (default: --lr)."),
    ] = None,
    figures: Annotated[bool, typer.Option(help="Write the thesis' Figs. 4.2-4.7.")] = True,
    xcg: Xcg = 0.35,
    seed: Seed = 0,
    as_json: AsJson = False,
) -> None:
    """Transfer a learned pilot to another aircraft and compare the variants (docs/transfer.md)."""
    from pilotclone.learn.transfer import TransferConfig, parse_points, run_transfer

    cfg = TransferConfig(
        target=target,
        n_demos=demos,
        points=parse_points(points) if points else None,
        expert=expert,
        scaling=scaling,
        lr=lr,
        epochs=epochs,
        full_epochs=full_epochs,
        scratch_epochs=scratch_epochs,
        seed=seed,
        variants=tuple(v.strip() for v in variants.split(",") if v.strip()),
        eval_grids=tuple(g.strip() for g in grids.split(",") if g.strip()),
        eval_every=every,
        xcg=xcg,
        dagger_grid=dagger_grid,
        loop_iterations=loop_iterations,
        loop_epochs=loop_epochs,
        loop_lr=loop_lr,
    )
    res = run_transfer(policy, out, cfg, progress=None if as_json else typer.echo)
    if figures and "a" in cfg.variants:
        from pilotclone.analysis.transfer_plots import plot_transfer

        for p in plot_transfer(out):
            if not as_json:
                typer.echo(f"figure: {p}")
    if as_json:
        typer.echo(strictjson.dumps({"rows": res.rows}, indent=1))
        return
    typer.echo((out / "comparison.md").read_text())
    typer.echo(f"transferred pilot: {res.policy}")


@user_errors()
def compare_models(
    aircraft: Annotated[
        str, typer.Option(help="Aircraft to compare, comma-separated.")
    ] = "f16,jsbsim:f16:surface,jsbsim:A4:surface",
    speeds: Annotated[str, typer.Option(help="Speeds ft/s (list or start:stop:step).")] = (
        "600,750,900"
    ),
    altitudes: Annotated[str, typer.Option(help="Altitudes ft.")] = "10000,15000,20000",
    expert: Annotated[
        str | None, typer.Option(help="Expert for every aircraft (default: its own).")
    ] = None,
    as_json: AsJson = False,
) -> None:
    """Trim alpha, throttle and elevator and the expert's Split-S altitude loss and duration
    of several aircraft at the same trim points."""
    from pilotclone.analysis.compare_models import compare_models as run
    from pilotclone.analysis.compare_models import format_table
    from pilotclone.sim.grids import grid_points, parse_values

    s, a = grid_points(parse_values(speeds, "speeds"), parse_values(altitudes, "altitudes"))
    names = [n.strip() for n in aircraft.split(",") if n.strip()]
    table = run(names, s.tolist(), a.tolist(), expert=expert)
    typer.echo(strictjson.dumps(table, indent=1) if as_json else format_table(table))
