"""``pilotclone evaluate``: fly the expert or a learned policy and print the verdicts."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pilotclone import strictjson
from pilotclone.cli.demos import (
    ExecutorName,
    Expert,
    RayAddress,
    fly_with_progress,
    open_executor,
)
from pilotclone.cli.errors import user_errors
from pilotclone.cli.options import (
    Aircraft,
    AllowContextMismatch,
    AltitudesEvaluate,
    AsJson,
    DemosRun,
    ExpertModeEvaluate,
    GridEvaluate,
    Maneuver,
    Policy,
    RatesEvaluate,
    Save,
    SpeedsEvaluate,
    Workers,
    XcgEvaluate,
)

if TYPE_CHECKING:
    from contextlib import AbstractContextManager

    from pilotclone.data.demos import DemoSpec
    from pilotclone.executors import Executor
    from pilotclone.sim.disturbances import Disturbances


def _check_save(save: Path | None) -> None:
    """Refuse a ``--save`` folder that cannot be written (a file there, an unwritable or
    non-folder parent) before anything is flown."""
    import os

    if save is None:
        return
    save = Path(save)
    if save.exists() and not save.is_dir():
        raise ValueError(f"--save {save}: exists and is not a folder; give a folder to write into")
    near = save
    while not near.exists():
        near = near.parent
    if not near.is_dir():
        raise ValueError(f"--save {save}: {near} is a file, not a folder")
    if not os.access(near, os.W_OK | os.X_OK):
        raise ValueError(f"--save {save}: {near} is not writable")


@user_errors()
def evaluate(
    pilot: Annotated[str, typer.Option(help="Pilot to fly: expert (or give --policy).")] = "expert",
    policy: Policy = None,
    aircraft: Aircraft = "f16",
    maneuver: Maneuver = "split-s",
    mode: ExpertModeEvaluate = "guided",
    rates: RatesEvaluate = None,
    grid: GridEvaluate = None,
    speeds: SpeedsEvaluate = None,
    altitudes: AltitudesEvaluate = None,
    xcg: XcgEvaluate = 0.35,
    save: Save = None,
    as_json: AsJson = False,
    disturbance: Annotated[
        str | None,
        typer.Option(
            help="Fly in disturbances, comma-separated: offsets, turbulence-light, "
            "turbulence-moderate, sensor-noise, elevator-loss-50, cg-aft, ... "
            "(docs/robustness.md)."
        ),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the disturbances' random draws (default 0).")
    ] = None,
    expert: Expert = "ndi",
    workers: Workers = 1,
    executor: ExecutorName = "local",
    ray_address: RayAddress = None,
    allow_context_mismatch: AllowContextMismatch = False,
) -> None:
    """Fly a pilot at trim points and print the maneuver verdicts (and, for a learned
    policy, its distance to the expert from the same points). A policy is refused on another
    aircraft, xcg, sample period or control mode than it was trained in, unless
    --allow-context-mismatch (a --disturbance is not a context change)."""
    _check_save(save)  # before anything is flown
    dist = None
    chosen = _chosen_executor(executor, workers, ray_address)
    if disturbance is not None:
        from pilotclone.sim.disturbances import DisturbanceError, parse_disturbances

        dist = parse_disturbances(disturbance, seed=0 if seed is None else seed)
        if chosen is not None:
            raise DisturbanceError(
                "--disturbance flies every point in one batch (its random draws are made for "
                "the whole batch, so chunks would fly other draws from the same seed): drop "
                "--executor / --workers"
            )
    elif seed is not None:
        raise ValueError("--seed seeds the disturbances: give --disturbance NAME[,NAME...]")
    if policy is not None:
        if expert != "ndi":
            raise ValueError(
                "--expert chooses the expert flown with --pilot expert; a --policy is compared "
                "with the expert it was trained on (its flight context), or the aircraft's own "
                "(NDI where it has equations of motion, else INDI)"
            )
        args = (policy, aircraft, xcg, grid, speeds, altitudes, save, as_json)
        if dist is not None:
            evaluate_policy(*args, disturbance=dist, allow_context_mismatch=allow_context_mismatch)
            return
        with _opened(chosen) as ex:
            evaluate_policy(*args, executor=ex, allow_context_mismatch=allow_context_mismatch)
        return
    if allow_context_mismatch:
        raise ValueError("--allow-context-mismatch is for --policy: the expert has no context")
    from pilotclone.data.demos import with_expert, write_demos
    from pilotclone.evaluate.runs import expert_demo_spec
    from pilotclone.evaluate.summary import expert_report, format_expert_summary
    from pilotclone.sim.grids import resolve_points

    if pilot != "expert":
        raise ValueError(f"unknown pilot {pilot!r}; valid: expert, or --policy CKPT")
    points = resolve_points(grid, speeds, altitudes)
    spec = expert_demo_spec(
        points, aircraft=aircraft, xcg=xcg, maneuver=maneuver, mode=mode, rates=rates
    )
    spec = with_expert(spec, expert)
    if dist is not None:
        evaluate_expert_disturbed(spec, save, as_json, dist)
        return
    with _opened(chosen) as ex:
        res = fly_with_progress(spec, quiet=as_json, executor=ex)
    if save is not None:
        write_demos(res, save)
    who = spec.expert
    report = expert_report(res, pilot=_expert_label(pilot, who))
    report["expert"] = who
    typer.echo(strictjson.dumps(report, indent=2) if as_json else format_expert_summary(report))


def _chosen_executor(name: str, workers: int, ray_address: str | None) -> Executor | None:
    """The executor the options ask for (not yet started: no pool, no Ray connection), or
    None for the default, this process flying each grid in one batch."""
    if name == "local" and workers == 1 and ray_address is None:
        return None
    return open_executor(name, workers, ray_address)


def _opened(ex: Executor | None) -> AbstractContextManager[Executor | None]:
    """``ex`` as a context manager that closes it (nothing for None)."""
    from contextlib import nullcontext

    return nullcontext() if ex is None else ex


def evaluate_policy(
    policy: Path,
    aircraft: str,
    xcg: float,
    grid: str | None,
    speeds: str | None,
    altitudes: str | None,
    save: Path | None,
    as_json: bool,
    executor: Executor | None = None,
    disturbance: Disturbances | None = None,
    allow_context_mismatch: bool = False,
) -> None:
    """``evaluate --policy``: the policy against the expert on the grids asked for (by
    default the training grid and the held-out one); with ``executor``, each grid's points in
    chunks on it; with ``disturbance``, both flown in it; its flight context checked first
    (:func:`pilotclone.evaluate.runs.evaluate_policy_grids`)."""
    from pilotclone.evaluate.runs import evaluate_policy_grids, policy_point_sets
    from pilotclone.evaluate.summary import format_policy_summary
    from pilotclone.policy.loading import load_policy

    ckpt = load_policy(policy)  # FILE.onnx: flown on onnxruntime
    sets = policy_point_sets(grid, speeds, altitudes)
    report = evaluate_policy_grids(
        ckpt,
        sets,
        policy_path=policy,
        aircraft=aircraft,
        xcg=xcg,
        save=save,
        executor=executor,
        disturbance=disturbance,
        allow_context_mismatch=allow_context_mismatch,
    )
    text = format_policy_summary(report)
    if disturbance is not None:
        text = _disturbance_line(disturbance) + "\n" + text
    typer.echo(strictjson.dumps(report, indent=2) if as_json else text)


def _expert_label(pilot: str, who: str) -> str:
    """``expert`` for the default NDI expert, else ``expert (INDI)``, ``expert (ndi:max-g=8)``."""
    from pilotclone.sim.experts import expert_label

    return expert_label(who).replace("expert", pilot, 1)


def _disturbance_line(dist: Disturbances) -> str:
    return f"disturbances: {', '.join(dist.names)} (seed {dist.seed})"


def evaluate_expert_disturbed(
    spec: DemoSpec, save: Path | None, as_json: bool, dist: Disturbances
) -> None:
    """``evaluate --disturbance`` for the expert: the guided expert flown once in ``dist`` on
    its plant, judged by the verdict; ``--save DIR`` writes ``DIR/expert.parquet``."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.files import write_trajectory
    from pilotclone.evaluate.closed_loop import expert_reference, trim_points
    from pilotclone.evaluate.summary import format_expert_summary
    from pilotclone.maneuvers import assess_split_s
    from pilotclone.sim.disturbances import DisturbanceError
    from pilotclone.sim.experts import expert_kind, guided_expert
    from pilotclone.sim.rollout import rollout

    if spec.mode != "guided":
        raise DisturbanceError(
            f"--disturbance flies the guided expert (the reference a pilot is compared with); "
            f"--mode {spec.mode} is not supported with it"
        )
    nominal = get_aircraft(spec.aircraft, xcg=spec.xcg)
    who = spec.expert
    # INDI's table is identified on the nominal aircraft: the expert does not know the plant
    pilot = None if expert_kind(who) == "ndi" else guided_expert(nominal, who)
    ac = dist.plant(nominal)
    trims, skipped = trim_points(ac, list(spec.speeds_fps), list(spec.altitudes_ft))
    if pilot is None:
        flown = expert_reference(ac, trims, disturbance=dist, expert=who)
    else:
        flown = rollout(ac, pilot, trims, maneuver="split-s", disturbance=dist)
    runs = []
    for i, tp in enumerate(trims):
        v = assess_split_s(flown.time_s, flown.states[i], flown.load_factor[i])
        runs.append(
            {
                "speed_fps": tp.speed_fps,
                "altitude_ft": tp.altitude_ft,
                "success": v.success,
                "failed": v.failed(),
                "criteria": v.to_dict()["criteria"],
            }
        )
    ok = [r["success"] for r in runs]
    report = {
        "pilot": _expert_label("expert", who),
        "expert": who,
        "aircraft": spec.aircraft,
        "maneuver": spec.maneuver,
        "mode": spec.mode,
        "disturbance": dist.describe(),
        "success_rate": sum(ok) / len(ok) if ok else 0.0,
        "skipped_points": skipped,
        "runs": runs,
    }
    if save is not None:
        write_trajectory(flown, Path(save) / "expert.parquet")
    text = _disturbance_line(dist) + "\n" + format_expert_summary(report)
    typer.echo(strictjson.dumps(report, indent=2) if as_json else text)


@user_errors()
def sensitivity(
    policy: Annotated[Path, typer.Option(help="Checkpoint, or a training run folder.")],
    data: DemosRun,
    samples: Annotated[
        int, typer.Option(help="Windows to average over (drawn with --seed).")
    ] = 2000,
    seed: Annotated[int, typer.Option(help="Seed of the windows' draw.")] = 0,
    skip: Annotated[
        float, typer.Option(help="Leave out samples before this time, s (the trim state).")
    ] = 0.0,
    top: Annotated[int, typer.Option(help="Inputs listed per command.")] = 8,
    as_json: AsJson = False,
) -> None:
    """Which inputs a policy's commands depend on along the demonstrations: per command, the
    mean |d command / d scaled input| summed over the window (and at its newest sample),
    largest first (README, "Features: the copycat problem")."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.analysis.sensitivity import COMMANDS, SensitivityError, input_sensitivity
    from pilotclone.data.demos import load_manifest
    from pilotclone.data.windows import load_runs
    from pilotclone.policy.checkpoint import load_checkpoint

    if top < 1:
        raise SensitivityError(f"--top must be >= 1, got {top}")
    ckpt = load_checkpoint(policy)
    manifest = load_manifest(data)
    flown_on = manifest["spec"]["aircraft"]
    if flown_on != ckpt.aircraft:
        raise SensitivityError(
            f"the demonstrations in {data} were flown on {flown_on!r}, the policy was trained "
            f"on {ckpt.aircraft!r}: give demonstrations of {ckpt.aircraft!r}"
        )
    runs = load_runs(data, ckpt.config.feature_set, get_aircraft(flown_on).control_limits)
    sens = input_sensitivity(ckpt, runs, samples=samples, seed=seed, skip_s=skip)
    if as_json:
        typer.echo(strictjson.dumps({"policy": str(policy), **sens.to_dict(top)}, indent=2))
        return
    typer.echo(
        f"{ckpt.config.feature_set} policy {policy}: {sens.windows} windows of {sens.runs} "
        f"runs ({data}); |d command / d scaled input|, summed over the window (newest sample)"
    )
    for c in COMMANDS:
        row = ", ".join(f"{f} {w:.3f} ({n:.3f})" for f, w, n in sens.ranking(c, top))
        typer.echo(f"  {c:9s} {row}")
