"""``pilotclone train``: behaviour cloning on a demonstration dataset."""

from __future__ import annotations

from typing import Annotated

import typer

from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import AllowUnsealed, DemosRun, Features, OutTrain, Seed


# The defaults are spelt out (``pilotclone --help`` imports no torch); a test holds them equal
# to PolicyConfig's.
@user_errors()
def train(
    data: DemosRun,
    out: OutTrain,
    features: Features = "thesis18",
    network: Annotated[
        str,
        typer.Option(
            help="Network: lstm-ae (the thesis' composite LSTM autoencoder) or tcn (causal "
            "temporal convolution over the window, trained on chunks of windows)."
        ),
    ] = "lstm-ae",
    window: Annotated[int, typer.Option(help="Window length, samples.")] = 50,
    hidden: Annotated[int, typer.Option(help="Encoder LSTM units (tcn: channels).")] = 64,
    pred_layers: Annotated[int, typer.Option(help="Prediction-branch LSTM layers.")] = 2,
    max_epochs: Annotated[int, typer.Option(help="Epoch limit.")] = 40,
    patience: Annotated[int, typer.Option(help="Early-stopping patience, epochs.")] = 6,
    batch_size: Annotated[int, typer.Option(help="Windows per batch.")] = 256,
    lr: Annotated[float, typer.Option(help="Adam learning rate.")] = 1e-3,
    recon_weight: Annotated[
        float,
        typer.Option(
            help="lstm-ae: weight of the reconstruction loss (0: the decoder is not trained "
            "nor run, about 2.5x cheaper)."
        ),
    ] = 0.1,
    ema: Annotated[
        float,
        typer.Option(help="Keep the moving average of the weights, this decay per step (0: off)."),
    ] = 0.0,
    chunk: Annotated[int, typer.Option(help="tcn: consecutive windows per training chunk.")] = 64,
    seed: Seed = 0,
    include_failed: Annotated[
        bool, typer.Option(help="Train on runs the expert failed too.")
    ] = False,
    limit_weight: Annotated[
        float,
        typer.Option(help="Extra elevator loss weight on samples above 8 g (0: none)."),
    ] = 0.0,
    resume: Annotated[bool, typer.Option(help="Continue the run in OUT.")] = False,
    allow_unsealed: AllowUnsealed = False,
) -> None:
    """Behaviour cloning: train the composite LSTM autoencoder on demonstrations."""
    from pilotclone.data.demos import unsealed_allowed

    with unsealed_allowed(allow_unsealed):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        from pilotclone.aircraft import get_aircraft
        from pilotclone.data.demos import load_manifest
        from pilotclone.evaluate.plots import plot_training_curves
        from pilotclone.evaluate.summary import format_mse
        from pilotclone.learn.bc import check_window, read_metrics
        from pilotclone.learn.bc import train as run_training
        from pilotclone.policy import PolicyConfig

        manifest = load_manifest(data)
        cfg = PolicyConfig(
            network=network,
            feature_set=features,
            window=window,
            hidden=hidden,
            pred_layers=pred_layers,
            max_epochs=max_epochs,
            patience=patience,
            batch_size=batch_size,
            lr=lr,
            chunk=chunk,
            ema=ema,
            recon_weight=recon_weight,
            seed=seed,
            include_failed=include_failed,
            limit_weight=limit_weight,
        )
        limits = get_aircraft(manifest["spec"]["aircraft"]).control_limits
        # the request's errors before the progress bar starts (and before anything is written)
        check_window(cfg, int(manifest["n_samples_per_run"]))
        cols = [
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
        ]
        with Progress(*cols, transient=True) as bar:
            task = bar.add_task("training", total=max_epochs, info="")

            def tick(epoch: int, total: int, rec: dict) -> None:
                bar.update(task, completed=epoch, info=f"epoch {epoch} val {rec['val_loss']:.5f}")

            res = run_training(data, out, cfg, limits, resume=resume, progress=tick)
        if res.excluded_failed:
            typer.echo(
                f"left out {res.excluded_failed} run(s) the expert failed (--include-failed "
                "to keep them)"
            )
        fig = plot_training_curves(read_metrics(out), out / "figures" / "mse_per_actuator.png")
        typer.echo(
            f"{res.epochs} epochs in {res.seconds:.0f} s; best epoch {res.best_epoch}, validation "
            f"loss {res.best_val_loss:.5f} (initial {res.initial_val_loss:.5f})\n"
            f"test-split MSE per actuator: {format_mse(res.test['mse'])}\n"
            f"best checkpoint: {out / 'checkpoints' / 'best.pt'}; curves: {fig}"
        )
