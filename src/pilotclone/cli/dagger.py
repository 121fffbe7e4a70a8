"""``pilotclone critical-error`` and ``pilotclone dagger``: Limit-DAgger and its baselines."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.demos import ExecutorName, Expert, RayAddress, open_executor
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import (
    Aircraft,
    AllowContextMismatch,
    AllowUnsealed,
    AsJson,
    Seed,
    Workers,
    Xcg,
)


@user_errors()
def critical_error(
    out: Annotated[Path, typer.Option(help="Folder to write critical_error.json to.")],
    aircraft: Aircraft = "f16",
    maneuver: Annotated[str, typer.Option(help="Maneuver: split-s.")] = "split-s",
    grid: Annotated[str | None, typer.Option(help="Named grid (default thesis56).")] = None,
    speeds: Annotated[str | None, typer.Option(help="Speeds ft/s (instead of a grid).")] = None,
    altitudes: Annotated[str | None, typer.Option(help="Altitudes ft (with --speeds).")] = None,
    xcg: Xcg = 0.35,
    iterations: Annotated[int, typer.Option(help="Bisection steps (resolution).")] = 5,
    max_error: Annotated[float, typer.Option(help="Largest error tried, deg/s.")] = 240.0,
    as_json: AsJson = False,
    workers: Workers = 1,
    executor: ExecutorName = "local",
    ray_address: RayAddress = None,
    expert: Expert = "ndi",
) -> None:
    """Find the largest body-rate error the expert recovers from, per phase and overall."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.errors import UnknownNameError
    from pilotclone.evaluate.closed_loop import trim_points
    from pilotclone.learn.critical import search_critical_error
    from pilotclone.sim.grids import resolve_points

    if maneuver != "split-s":
        raise UnknownNameError("maneuver", maneuver, ("split-s",))
    if iterations < 1:
        raise ValueError(f"--iterations must be >= 1, got {iterations}")
    pts = resolve_points(grid, speeds, altitudes, default="thesis56")
    ac = get_aircraft(aircraft, xcg=xcg)
    trims, _ = trim_points(ac, pts.speeds_fps, pts.altitudes_ft)
    with open_executor(executor, workers, ray_address) as ex:
        ce = search_critical_error(
            ac,
            trims,
            iterations=iterations,
            max_error_dps=max_error,
            grid_name=pts.name,
            executor=ex,
            expert=expert,
        )
    path = ce.write(out)
    if as_json:
        summary = {k: v for k, v in ce.to_dict().items() if k != "cases"}
        typer.echo(strictjson.dumps(summary, indent=1))
        return
    typer.echo(f"{'phase':<10} {'min':>7} {'p10':>7} {'median':>7}  deg/s")
    for ph, v in ce.per_phase.items():
        typer.echo(f"{ph:<10} {v['min_dps']:7.1f} {v['p10_dps']:7.1f} {v['median_dps']:7.1f}")
    typer.echo(f"critical limit {ce.limit_dps:.1f} deg/s -> {path}")


@user_errors()
def dagger(
    policy: Annotated[Path, typer.Option(help="Starting policy (checkpoint or training run).")],
    demos: Annotated[Path, typer.Option(help="Run folder with demos/ (`pilotclone demos`).")],
    out: Annotated[Path, typer.Option(help="Folder of the loop (rounds, iterations).")],
    method: Annotated[
        str,
        typer.Option(help="limit (Limit-DAgger), dagger, dart or limit+dart (both each round)."),
    ] = "limit",
    iterations: Annotated[int, typer.Option(help="DAgger iterations.")] = 3,
    critical: Annotated[
        Path | None, typer.Option(help="critical_error.json (or its folder) for the gate.")
    ] = None,
    limit: Annotated[
        float | None, typer.Option(help="Gate limit, deg/s (instead of --critical).")
    ] = None,
    margin: Annotated[float, typer.Option(help="Gate threshold = limit x margin.")] = 1.0,
    hand_back: Annotated[
        float, typer.Option(help="Hand back below this fraction of the threshold (0: never).")
    ] = 0.3,
    reference: Annotated[
        str,
        typer.Option(
            help="Gate reference: guided, same-time or nearest (the nearer of the two: for "
            "aircraft whose surfaces saturate, where the expert itself falls behind the "
            "guided ideal response)."
        ),
    ] = "guided",
    envelope_guard: Annotated[
        bool,
        typer.Option(help="The gate also hands over outside the load-factor / alpha band."),
    ] = True,
    guard_max_g: Annotated[
        float, typer.Option(help="Envelope guard: the expert takes over above this load factor, g.")
    ] = 8.7,
    guard_back_g: Annotated[
        float, typer.Option(help="Envelope guard: hand back only this far inside the band, g.")
    ] = 0.5,
    limit_weight: Annotated[
        float | None,
        typer.Option(
            help="Retraining: extra elevator loss weight on samples above 8 g (default: the "
            "starting policy's own)."
        ),
    ] = None,
    recovery_limit: Annotated[
        float,
        typer.Option(help="Gate threshold from the recovery phase on, deg/s (0: the limit)."),
    ] = 10.0,
    lead_in: Annotated[float, typer.Option(help="Seconds before a hand-over kept.")] = 1.0,
    beta0: Annotated[float, typer.Option(help="DAgger: expert share, iteration 1.")] = 0.5,
    beta_schedule: Annotated[
        str,
        typer.Option(
            help="DAgger: the expert share's schedule over the iterations: exponential "
            "(beta0 x decay^(i-1)) or linear (to 0 after the last iteration)."
        ),
    ] = "exponential",
    noise: Annotated[float, typer.Option(help="DART: noise, fraction of limits.")] = 0.05,
    epochs: Annotated[int, typer.Option(help="Epoch limit of each retraining.")] = 10,
    lr: Annotated[
        float | None,
        typer.Option(
            help="Retraining: Adam learning rate (default: the starting policy's own, 1e-5 "
            "for a transferred pilot)."
        ),
    ] = None,
    window_budget: Annotated[
        int | None,
        typer.Option(
            help="Windows each retraining epoch draws from the aggregate (default: every window)."
        ),
    ] = None,
    newest_weight: Annotated[
        float,
        typer.Option(help="Draw weight of the newest round's windows (1: all alike); 1..1000."),
    ] = 1.0,
    ema: Annotated[
        float | None,
        typer.Option(
            help="Retraining: keep the moving average of the weights, this decay per step "
            "(0: off; default: the starting policy's own)."
        ),
    ] = None,
    select: Annotated[
        str,
        typer.Option(
            help="Epoch kept from each retraining: closed-loop (training-grid success) or "
            "validation (lowest MSE)."
        ),
    ] = "closed-loop",
    offsets: Annotated[
        int,
        typer.Option(
            help="Extra runs per training trim point in each round, from seeded random starts "
            "off the trim (attitude +-5 deg, rates +-10 deg/s, speed +-5 %); 0..16."
        ),
    ] = 0,
    turbulence: Annotated[
        str,
        typer.Option(
            help="Fly each round in this turbulence (turbulence-light|moderate|severe, seeded "
            "per round; evaluation stays undisturbed) or none."
        ),
    ] = "none",
    train_grid: Annotated[
        str,
        typer.Option(
            help="Grid the rounds are flown on (a name, or SPEEDS@ALTITUDES such as "
            "600:900:50@10000,20000); it also chooses each retraining's epoch and the final "
            "iteration."
        ),
    ] = "thesis56",
    eval_grid: Annotated[
        list[str] | None,
        typer.Option(help="Grids the pure learned pilot is evaluated on (repeat the option)."),
    ] = None,
    from_scratch: Annotated[
        bool, typer.Option(help="Retrain from scratch instead of a warm start.")
    ] = False,
    aircraft: Aircraft = "f16",
    xcg: Xcg = 0.35,
    seed: Seed = 0,
    resume: Annotated[bool, typer.Option(help="Continue the loop in OUT.")] = False,
    allow_context_mismatch: AllowContextMismatch = False,
    allow_unsealed: AllowUnsealed = False,
) -> None:
    """Limit-DAgger (and classic DAgger / DART): fly, aggregate, retrain, evaluate. The
    starting policy is refused on another aircraft, xcg, sample period, control mode or
    expert (the loop's labels are those of the demonstrations' expert) than it was trained
    in, unless --allow-context-mismatch."""
    from pilotclone.data.demos import unsealed_allowed

    with unsealed_allowed(allow_unsealed):
        from pilotclone.data.demos import load_manifest
        from pilotclone.learn.critical import read_critical_error
        from pilotclone.learn.dagger import METHOD_CLASSES, DaggerConfig, DaggerError, run_dagger
        from pilotclone.policy.checkpoint import load_checkpoint
        from pilotclone.sim.experts import check_expert

        needs_limit = method in METHOD_CLASSES and METHOD_CLASSES[method].needs_limit
        if needs_limit and critical is None and limit is None:
            raise DaggerError(
                "Limit-DAgger needs the critical limit: --critical FILE (from `pilotclone "
                "critical-error`) or --limit DEG_PER_S"
            )
        # the loop's expert (learn.dagger.run_dagger) is the demonstrations': it labels the rounds
        who = check_expert(load_manifest(demos)["spec"].get("expert") or "ndi")
        if critical is not None:
            limit = read_critical_error(
                critical, aircraft=aircraft, maneuver="split-s", expert=who
            ).limit_dps
        cfg = DaggerConfig(
            method=method,
            iterations=iterations,
            limit_dps=limit,
            margin=margin,
            hand_back=hand_back,
            reference=reference,
            envelope_guard=envelope_guard,
            guard_max_g=guard_max_g,
            guard_back_g=guard_back_g,
            limit_weight=limit_weight,
            recovery_limit_dps=recovery_limit or None,
            lead_in_s=lead_in,
            beta0=beta0,
            beta_schedule=beta_schedule,
            dart_noise=noise,
            offsets=offsets,
            round_disturbance=turbulence,
            max_epochs=epochs,
            lr=lr,
            window_budget=window_budget,
            newest_weight=newest_weight,
            ema=ema,
            select=select,
            train_grid=train_grid,
            eval_grids=tuple(eval_grid) if eval_grid else ("thesis56", "heldout72"),
            warm_start=not from_scratch,
            seed=seed,
        )
        from pilotclone.aircraft import get_aircraft
        from pilotclone.policy.context import check_policy_context

        # a clear error before any flying: missing, damaged or unsafe, or of another context
        check_policy_context(
            load_checkpoint(policy),
            get_aircraft(aircraft, xcg=xcg),
            allow_mismatch=allow_context_mismatch,
            expert=who,
            where=policy,
        )
        res = run_dagger(
            policy, demos, out, cfg, aircraft=aircraft, xcg=xcg, resume=resume, progress=typer.echo
        )
        grids = list(cfg.eval_grids)
        typer.echo(f"{'iter':>4} " + " ".join(f"{g:>10}" for g in grids) + "  labels  hand-overs")
        for r in res.rows:
            cells = " ".join(
                f"{str(r[g + '_success']) + '/' + str(r[g + '_runs']):>10}" for g in grids
            )
            typer.echo(
                f"{r['iteration']:>4} {cells} {r.get('labels_aggregated') or 0:>7} "
                f"{r.get('hand_overs') or 0:>10}"
            )
        typer.echo(f"final policy: {res.final_policy} (iteration {res.selected})")
