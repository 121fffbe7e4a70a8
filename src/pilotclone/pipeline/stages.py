"""The stages of ``pilotclone run``: small objects, each a name, the configuration sections it
reads, the stages whose outputs it reads, the paths it writes and the function that writes
them.

Every stage calls the library function behind the command that does the same alone, and
writes the run folder exactly as that command does, so ``pilotclone report --run DIR``
reads a ``pilotclone run`` folder like the ``make run`` chain's:

==============  ======================================  =====================================
stage           writes (in the run folder)              the command it replaces
==============  ======================================  =====================================
``demos``       ``demos/``, ``figures/``                ``demos --out RUN``, ``plot demos RUN``
``train``       ``train/``                              ``train --data RUN --out RUN/train``
``critical``    ``critical/``                           ``critical-error --out RUN/critical``
``dagger``      ``dagger/``                             ``dagger --out RUN/dagger``
``ensemble``    ``ensemble/``                           ``train``/``dagger`` with seeds +I,
                                                        ``ensemble``, ``evaluate --save``
``baselines``   ``baselines/<method>/``                 ``dagger --method dagger|dart``
``transfer``    ``transfer/<target>/``                  ``transfer --policy RUN/dagger``
``evaluate``    ``evaluation/``                         ``evaluate --policy RUN/dagger --save``
``robustness``  ``robustness/<pilot>-<dist>-seed<N>/``  ``evaluate --disturbance D --seed N``
``report``      ``report.html``, ``report_figures/``    ``report --run RUN``
==============  ======================================  =====================================

Extension point: a stage is one :class:`Stage` entry in :data:`STAGES`, placed after the
stages whose outputs it reads, with its settings a section of
:class:`~pilotclone.pipeline.config.PipelineConfig` (as ``transfer`` reads ``[transfer]``,
takes ``inputs=("dagger",)`` and writes ``transfer/``; the report lists it among its inputs).
The runner (:mod:`pilotclone.pipeline.runner`) needs no change: it stamps, skips and resumes
any stage.

A stage's ``run`` receives a :class:`StageContext`: the run folder, the configuration,
``resume`` (True when an interrupted attempt of this stage, of the same configuration and
inputs, left its outputs: a stage with ``resumable`` continues them; the runner clears the
outputs of any other stage before it runs) and a :class:`Progress` to report to.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pilotclone.pipeline.config import PipelineConfig


class Progress:
    """What a stage reports while it runs; this base class shows nothing (the CLI's draws a
    rich bar). ``update`` sets the stage's bar (``total`` None: no known end), ``message``
    says what the stage is doing."""

    def update(self, completed: float, total: float | None = None, what: str = "") -> None:
        """The stage's progress: ``completed`` of ``total`` units (``what``: their name)."""

    def message(self, text: str) -> None:
        """A line about what the stage does now."""


@dataclass(frozen=True)
class ExecutorSpec:
    """Where a stage runs its independent loops (``pilotclone run --executor --workers
    --ray-address``; docs/executors.md): ``local`` with ``workers`` processes (1: one after
    another in this process), or ``ray`` at ``address``. Not part of the configuration: it
    changes where a loop runs, not what it computes (each loop on a worker runs its network
    on one thread, so its figures can differ from an in-process loop's in the last bits)."""

    name: str = "local"
    workers: int = 1
    address: str | None = None

    def __post_init__(self) -> None:
        # the executors' own checks, before a stage runs (Ray missing is said here too); an
        # executor starts no worker and connects to no cluster until it is given work
        from pilotclone.executors import get_executor

        get_executor(self.name, workers=self.workers, address=self.address).close()

    @property
    def parallel(self) -> bool:
        """Whether the loops go to worker processes or a cluster, not this process."""
        return self.name != "local" or self.workers > 1


@dataclass
class StageContext:
    """What a stage's ``run`` gets."""

    run: Path
    config: PipelineConfig
    resume: bool = False
    progress: Progress = field(default_factory=Progress)
    executor: ExecutorSpec = field(default_factory=ExecutorSpec)

    def path(self, rel: str) -> Path:
        return self.run / rel


@dataclass(frozen=True)
class Stage:
    """One stage: see the module docstring.

    ``outputs(cfg)`` are paths relative to the run folder (files or folders); the stage is
    complete when ``run`` returned and the runner stamped them. ``enabled(cfg)`` False skips
    the stage and removes what an earlier run of it left (e.g. no baselines asked for)."""

    name: str
    title: str
    sections: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: Callable[[PipelineConfig], tuple[str, ...]]
    run: Callable[[StageContext], None]
    enabled: Callable[[PipelineConfig], bool] = lambda _cfg: True
    #: the stage continues its own interrupted outputs (train, DAgger loops, robustness)
    resumable: bool = False


# --- the stages' functions -------------------------------------------------------------


def run_demos(ctx: StageContext) -> None:
    """``pilotclone demos --out RUN`` then ``pilotclone plot demos RUN``."""
    from pilotclone.data.demos import check_demos_folder, generate_demos, with_expert, write_demos
    from pilotclone.evaluate.plots import plot_demos
    from pilotclone.evaluate.runs import expert_demo_spec
    from pilotclone.pipeline.config import grid_points_of

    c = ctx.config
    points = grid_points_of(c.demos.grid, "demos.grid")
    spec = expert_demo_spec(points, aircraft=c.aircraft.name, xcg=c.aircraft.xcg, mode=c.demos.mode)
    spec = with_expert(spec, c.demos.expert)
    check_demos_folder(ctx.run, spec)

    def tick(done: int, total: int) -> None:
        ctx.progress.update(done, total, "trim points")

    res = generate_demos(spec, workers=c.demos.workers, progress=tick)
    for sk in res.skipped:
        ctx.progress.message(f"skipped: {sk['error']}")
    write_demos(res, ctx.run, refuse_other=True)
    ok = sum(bool(r["success"]) for r in res.runs)
    ctx.progress.message(f"expert succeeded in {ok}/{res.n_runs} runs")
    ctx.progress.message("drawing the dataset's figures")
    plot_demos(ctx.run / "demos" / "demos.parquet", ctx.run / "figures")


def policy_config(ctx: StageContext) -> Any:
    """The :class:`~pilotclone.policy.PolicyConfig` of ``[train]``."""
    from pilotclone.policy import PolicyConfig

    t = ctx.config.train
    return PolicyConfig(
        network=t.network,
        feature_set=t.features,
        window=t.window,
        hidden=t.hidden,
        pred_layers=t.pred_layers,
        max_epochs=t.max_epochs,
        patience=t.patience,
        batch_size=t.batch_size,
        lr=t.lr,
        seed=t.seed,
        include_failed=t.include_failed,
        limit_weight=t.limit_weight,
        chunk=t.chunk,
        recon_weight=t.recon_weight,
        ema=t.ema,
    )


def run_train(ctx: StageContext) -> None:
    """``pilotclone train --data RUN --out RUN/train`` (``--resume`` when it was started)."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.demos import load_manifest
    from pilotclone.evaluate.plots import plot_training_curves
    from pilotclone.learn.bc import read_metrics, train

    out = ctx.path("train")
    manifest = load_manifest(ctx.run)
    cfg = policy_config(ctx)
    limits = get_aircraft(manifest["spec"]["aircraft"]).control_limits
    resume = ctx.resume and (out / "checkpoints" / "last.pt").is_file()
    if resume:
        ctx.progress.message("continuing the interrupted training from checkpoints/last.pt")

    def tick(epoch: int, total: int, rec: dict) -> None:
        ctx.progress.update(epoch, total, f"epochs (val {rec['val_loss']:.5f})")

    res = train(ctx.run, out, cfg, limits, resume=resume, progress=tick)
    plot_training_curves(read_metrics(out), out / "figures" / "mse_per_actuator.png")
    ctx.progress.message(
        f"{res.epochs} epochs; best epoch {res.best_epoch}, validation loss {res.best_val_loss:.5f}"
    )


def run_critical(ctx: StageContext) -> None:
    """``pilotclone critical-error --out RUN/critical --speeds .. --altitudes ..``."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.evaluate.closed_loop import trim_points
    from pilotclone.executors import get_executor
    from pilotclone.learn.critical import search_critical_error
    from pilotclone.pipeline.config import grid_points_of

    c = ctx.config
    pts = grid_points_of(c.critical.grid, "critical.grid")
    ac = get_aircraft(c.aircraft.name, xcg=c.aircraft.xcg)
    trims, _ = trim_points(ac, pts.speeds_fps, pts.altitudes_ft)
    ctx.progress.update(0, None, f"bisecting over {len(trims)} trim points")
    kw = dict(iterations=c.critical.iterations, max_error_dps=c.critical.max_error_dps,
              grid_name=pts.name, expert=c.demos.expert)  # fmt: skip
    if c.critical.workers > 1:
        with get_executor("local", workers=c.critical.workers) as ex:
            ce = search_critical_error(ac, trims, executor=ex, **kw)  # type: ignore[arg-type]
    else:
        ce = search_critical_error(ac, trims, **kw)  # type: ignore[arg-type]
    ce.write(ctx.path("critical"))
    ctx.progress.message(f"critical limit {ce.limit_dps:.1f} deg/s")


def dagger_config(ctx: StageContext, method: str | None = None) -> Any:
    """The :class:`~pilotclone.learn.dagger.DaggerConfig` of ``[dagger]`` (with ``method``
    instead of its own for a baseline); the gate limit from the critical stage unless
    ``dagger.limit_dps`` is given."""
    from pilotclone.learn.critical import read_critical_error
    from pilotclone.learn.dagger import DaggerConfig

    c = ctx.config
    d = c.dagger
    limit = (
        d.limit_dps
        or read_critical_error(
            ctx.path("critical"),
            aircraft=c.aircraft.name,
            maneuver="split-s",
            expert=c.demos.expert,
        ).limit_dps
    )
    return DaggerConfig(
        method=method or d.method,
        iterations=d.iterations,
        limit_dps=limit,
        margin=d.margin,
        hand_back=d.hand_back,
        reference=d.reference,
        envelope_guard=d.envelope_guard,
        guard_max_g=d.guard_max_g,
        guard_back_g=d.guard_back_g,
        limit_weight=d.limit_weight or None,  # 0: the trained policy's own
        recovery_limit_dps=d.recovery_limit_dps or None,
        lead_in_s=d.lead_in_s,
        beta0=d.beta0,
        dart_noise=d.dart_noise,
        offsets=d.offsets,
        round_disturbance=d.turbulence,
        max_epochs=d.epochs,
        window_budget=d.window_budget or None,  # 0: every window
        newest_weight=d.newest_weight,
        ema=None if d.ema < 0 else d.ema,  # -1: the trained policy's own
        select=d.select,
        warm_start=not d.from_scratch,
        train_grid=d.train_grid,
        eval_grids=tuple(d.eval_grids),
        seed=d.seed,
    )


def _loop(
    ctx: StageContext,
    out: Path,
    cfg: Any,
    label: str,
    done: int,
    total: int,
    policy: Path | None = None,
) -> None:
    """One DAgger loop into ``out`` from ``policy`` (default ``RUN/train``), resumed when it
    was started, its iterations on the stage's bar from ``done`` of ``total``."""
    from pilotclone.learn.dagger import run_dagger

    c = ctx.config
    resume = ctx.resume and (out / "dagger.json").is_file()
    ctx.progress.update(done, total, "iterations")
    run_dagger(
        policy or ctx.path("train"),
        ctx.run,
        out,
        cfg,
        aircraft=c.aircraft.name,
        xcg=c.aircraft.xcg,
        resume=resume,
        progress=_iterations_on_bar(ctx, label, done, total),
    )
    ctx.progress.update(done + cfg.iterations, total, "iterations")


def _iterations_on_bar(
    ctx: StageContext, label: str, done: int, total: int
) -> Callable[[str], None]:
    """A loop's progress callback: its messages under ``label``, its iterations on the stage's
    bar from ``done`` of ``total``."""

    def say(text: str) -> None:
        ctx.progress.message(f"{label}: {text}")
        head = text.split(":", 1)[0].split()
        if len(head) == 2 and head[0] == "iteration" and head[1].isdigit():
            ctx.progress.update(done + int(head[1]) - 1, total, "iterations")

    return say


def run_dagger_stage(ctx: StageContext) -> None:
    """``pilotclone dagger --policy RUN/train --demos RUN --critical RUN/critical --out
    RUN/dagger`` (resumed when it was started)."""
    cfg = dagger_config(ctx)
    _loop(ctx, ctx.path("dagger"), cfg, cfg.method, 0, cfg.iterations)


def ensemble_member_folder(i: int) -> str:
    """``ensemble/member-I``: behaviour cloning (``train/``) and the loop (``dagger/``) of the
    ensemble's member ``I`` (1, 2, ...; member 0 is the run's own ``train/`` and ``dagger/``)."""
    return f"ensemble/member-{i}"


def run_ensemble(ctx: StageContext) -> None:
    """``[ensemble] members = N``: N - 1 more members, each ``train`` and ``dagger`` as the
    run's own with seeds ``train.seed + I`` and ``dagger.seed + I`` in
    ``ensemble/member-I/``; then ``pilotclone ensemble RUN/dagger RUN/ensemble/member-1/dagger
    ... --out RUN/ensemble/checkpoints/best.pt`` and ``evaluate --policy RUN/ensemble --save
    RUN/ensemble/evaluation`` on ``evaluate.grids``. Interrupted members resume."""
    from pilotclone.policy.ensemble import write_ensemble

    c = ctx.config
    n = c.ensemble.members
    loop = dagger_config(ctx)
    task = LoopTask(ctx.run, policy_config(ctx), loop, c.aircraft.name, c.aircraft.xcg,
                    ctx.resume)  # fmt: skip
    members = [ctx.path("dagger")]
    if ctx.executor.parallel:
        members += _member_loops(ctx, task, list(range(1, n)))
    else:  # one after another here, each loop's iterations on the stage's bar
        total = (n - 1) * loop.iterations
        for i in range(1, n):
            done = (i - 1) * loop.iterations
            ctx.progress.message(f"member {i}: behaviour cloning, seed {c.train.seed + i}")
            ctx.progress.update(done, total, "iterations")
            say = _iterations_on_bar(ctx, f"member {i}", done, total)
            members.append(Path(loop_member(task, i, progress=say, one_thread=False)))
            ctx.progress.update(done + loop.iterations, total, "iterations")
    out = ctx.path("ensemble")
    write_ensemble(members, out / "checkpoints" / "best.pt")
    _evaluate(ctx, out, out / "evaluation", f"ensemble of {n}: ")


@dataclass(frozen=True)
class LoopTask:
    """What an executor's worker needs to train and loop ensemble members of one run: the
    run folder (its demonstrations; members go into its :func:`ensemble_member_folder`), the
    behaviour-cloning and loop configurations (member ``I`` seeded ``+I``), the
    aircraft and whether to continue what an interrupted attempt left. Picklable: a worker
    process or a Ray task gets it as it is, and writes into the same folders a member run in
    this process writes (a cluster needs the run folder on storage every node sees)."""

    run: Path
    policy: Any
    loop: Any
    aircraft: str
    xcg: float
    resume: bool


def loop_member(
    task: LoopTask,
    i: int,
    *,
    progress: Callable[[str], None] | None = None,
    one_thread: bool = True,
) -> str:
    """Behaviour cloning and the DAgger loop of ensemble member ``i`` into
    ``RUN/ensemble/member-I/{train,dagger}``, each continued where an interrupted attempt left
    it; the loop folder. ``one_thread``: torch on one thread (an executor's worker is one
    core). Module-level: what an executor's chunk runs (``loop_member(task, i)``)."""
    from dataclasses import replace

    import torch

    from pilotclone.aircraft import get_aircraft
    from pilotclone.data.demos import load_manifest
    from pilotclone.learn.bc import train
    from pilotclone.learn.dagger import run_dagger

    if one_thread:
        torch.set_num_threads(1)
    base = task.run / ensemble_member_folder(i)
    limits = get_aircraft(load_manifest(task.run)["spec"]["aircraft"]).control_limits
    resume = task.resume and (base / "train" / "checkpoints" / "last.pt").is_file()
    train(task.run, base / "train", replace(task.policy, seed=task.policy.seed + i), limits,
          resume=resume)  # fmt: skip
    loop = replace(task.loop, seed=task.loop.seed + i)
    run_dagger(
        base / "train",
        task.run,
        base / "dagger",
        loop,
        aircraft=task.aircraft,
        xcg=task.xcg,
        resume=task.resume and (base / "dagger" / "dagger.json").is_file(),
        progress=progress,
    )
    return str(base / "dagger")


def _member_loops(ctx: StageContext, task: LoopTask, members: list[int]) -> list[Path]:
    """``loop_member`` for each of ``members`` on the run's executor, one loop per worker;
    the loop folders in member order."""
    from pilotclone.executors import get_executor

    spec = ctx.executor
    workers = min(spec.workers, len(members)) if spec.name == "local" else spec.workers
    ctx.progress.message(
        f"members {members[0]}-{members[-1]}: behaviour cloning and loop, one task each on "
        f"the {spec.name} executor"
    )
    ctx.progress.update(0, len(members), "members")
    with get_executor(spec.name, workers=workers, address=spec.address) as ex:
        done = ex.map_chunks(
            loop_member,
            members,
            shared=(task,),
            progress=lambda k, n: ctx.progress.update(k, n, "members"),
        )
    return [Path(d) for d in done]


def run_baselines(ctx: StageContext) -> None:
    """``pilotclone dagger --method M --out RUN/baselines/M`` for each baseline method."""
    methods = ctx.config.baselines.methods
    n = ctx.config.dagger.iterations
    for i, m in enumerate(methods):
        _loop(ctx, ctx.path(f"baselines/{m}"), dagger_config(ctx, m), m, i * n, len(methods) * n)


def _evaluate(ctx: StageContext, policy: Path, save: Path, label: str = "") -> None:
    """``pilotclone evaluate --policy POLICY --save SAVE`` on ``evaluate.grids``; the summary
    lines as messages (prefixed by ``label``)."""
    from pilotclone.evaluate.runs import evaluate_policy_grids
    from pilotclone.evaluate.summary import format_policy_summary
    from pilotclone.pipeline.config import grid_points_of
    from pilotclone.policy.loading import load_policy

    c = ctx.config
    sets = [grid_points_of(g, "evaluate.grids") for g in c.evaluate.grids]
    ctx.progress.update(0, None, f"flying {sum(len(s.speeds_fps) for s in sets)} points")
    report = evaluate_policy_grids(
        load_policy(policy),
        sets,
        policy_path=policy,
        aircraft=c.aircraft.name,
        xcg=c.aircraft.xcg,
        save=save,
    )
    for line in format_policy_summary(report).splitlines():
        ctx.progress.message(label + line)


def run_evaluate(ctx: StageContext) -> None:
    """``pilotclone evaluate --policy RUN/dagger --save RUN/evaluation`` on ``evaluate.grids``."""
    _evaluate(ctx, ctx.path("dagger"), ctx.path("evaluation"))


def robustness_folder(pilot: str, disturbance: str, seed: int) -> str:
    """``robustness/<pilot>-<disturbance>-seed<N>`` (a composed ``A,B`` as ``A+B``)."""
    return f"robustness/{pilot}-{disturbance.replace(',', '+')}-seed{seed}"


def robustness_cases(cfg: PipelineConfig) -> list[tuple[str, str, int]]:
    """(pilot, disturbance, seed) of every robustness evaluation, in the order flown."""
    r = cfg.robustness
    return [(p, d, s) for p in r.pilots for d in r.disturbances for s in r.seeds]


def run_robustness(ctx: StageContext) -> None:
    """``pilotclone evaluate --policy RUN/<pilot> --grid G --disturbance D --seed N --save
    RUN/robustness/...`` for each case; an interrupted stage keeps the cases whose
    ``evaluation.json`` (written last) is there."""
    from pilotclone.evaluate.runs import evaluate_policy_grids
    from pilotclone.pipeline.config import grid_points_of
    from pilotclone.policy.loading import load_policy
    from pilotclone.sim.disturbances import parse_disturbances

    c = ctx.config
    pts = grid_points_of(c.robustness.grid, "robustness.grid")
    cases = robustness_cases(c)
    for i, (pilot, dist, seed) in enumerate(cases):
        ctx.progress.update(i, len(cases), "evaluations")
        out = ctx.path(robustness_folder(pilot, dist, seed))
        if ctx.resume and (out / "evaluation.json").is_file():
            continue
        policy = ctx.path(pilot)
        report = evaluate_policy_grids(
            load_policy(policy),
            [pts],
            policy_path=policy,
            aircraft=c.aircraft.name,
            xcg=c.aircraft.xcg,
            save=out,
            disturbance=parse_disturbances(dist, seed=seed),
        )
        g = next(iter(report["grids"].values()))
        ctx.progress.message(
            f"{pilot} in {dist} (seed {seed}): {g.get('n_success')}/{g.get('n_runs')} on {pts.name}"
        )
    ctx.progress.update(len(cases), len(cases), "evaluations")


def transfer_folder(target: str) -> str:
    """The run folder's sub-folder of one transfer target (``transfer/jsbsim-f16-surface``)."""
    return "transfer/" + target.strip().replace(":", "-")


def run_transfer_stage(ctx: StageContext) -> None:
    """``pilotclone transfer --policy RUN/dagger --target T --demos N --out
    RUN/transfer/<T>`` for each target of ``[transfer]``."""
    from pilotclone.learn.transfer import TransferConfig, run_transfer

    c = ctx.config
    t = c.transfer
    for i, target in enumerate(t.targets):
        ctx.progress.update(i, len(t.targets), "targets")
        cfg = TransferConfig(
            target=target,
            n_demos=t.demos,
            scaling=t.scaling,
            epochs=t.epochs,
            variants=tuple(t.variants),
            eval_grids=tuple(t.grids),
            eval_every=t.every,
            seed=t.seed,
        )
        res = run_transfer(
            ctx.path("dagger") / "checkpoints" / "best.pt",
            ctx.path(transfer_folder(target)),
            cfg,
            progress=ctx.progress.message,
        )
        for row in res.rows:
            cells = ", ".join(
                f"{g} {row.get(g + '_success')}/{row.get(g + '_runs')}" for g in t.grids
            )
            ctx.progress.message(f"{target} variant {row.get('variant')}: {cells}")
    ctx.progress.update(len(t.targets), len(t.targets), "targets")


def run_report(ctx: StageContext) -> None:
    """``pilotclone report --run RUN``."""
    from pilotclone.report import build_report

    ctx.progress.update(0, None, "reading the run, drawing figures")
    res = build_report(ctx.run, strict=ctx.config.report.strict)
    for p in res.problems:
        ctx.progress.message(f"warning: {p}")
    ctx.progress.message(f"report: {res.html} ({len(res.figures)} figures)")


def _fixed(*paths: str) -> Callable[[PipelineConfig], tuple[str, ...]]:
    return lambda _cfg: paths


#: The stages, in the order they run. Extension point: see the module docstring.
STAGES: list[Stage] = [
    Stage("demos", "demonstrations", ("aircraft", "demos"), (), _fixed("demos", "figures"),
          run_demos),
    Stage("train", "behaviour cloning", ("train",), ("demos",), _fixed("train"), run_train,
          resumable=True),
    Stage("critical", "critical-error search", ("aircraft", "critical"), (),
          _fixed("critical"), run_critical),
    Stage("dagger", "DAgger loop", ("aircraft", "dagger"), ("demos", "train", "critical"),
          _fixed("dagger"), run_dagger_stage, resumable=True),
    Stage("ensemble", "ensemble of loops", ("aircraft", "train", "dagger", "ensemble",
                                             "evaluate"),
          ("demos", "train", "critical", "dagger"),
          _fixed("ensemble"), run_ensemble,
          enabled=lambda cfg: cfg.ensemble.members > 1, resumable=True),
    Stage("baselines", "baseline loops", ("aircraft", "dagger", "baselines"),
          ("demos", "train", "critical"),
          _fixed("baselines"), run_baselines,
          enabled=lambda cfg: bool(cfg.baselines.methods), resumable=True),
    Stage("transfer", "transfer to other aircraft", ("transfer",), ("dagger",),
          _fixed("transfer"), run_transfer_stage,
          enabled=lambda cfg: bool(cfg.transfer.targets)),
    Stage("evaluate", "evaluation", ("aircraft", "evaluate"), ("dagger",),
          _fixed("evaluation"), run_evaluate),
    Stage("robustness", "robustness evaluation", ("aircraft", "robustness"),
          ("train", "dagger", "ensemble"),
          _fixed("robustness"), run_robustness,
          enabled=lambda cfg: bool(robustness_cases(cfg)), resumable=True),
    Stage("report", "report", ("report",),
          ("demos", "train", "critical", "dagger", "ensemble", "baselines", "transfer",
           "evaluate", "robustness"),
          _fixed("report.html", "report_figures"), run_report),
]  # fmt: skip


def stage_names() -> list[str]:
    return [s.name for s in STAGES]


def with_stage(stage: Stage, *, after: str) -> list[Stage]:
    """:data:`STAGES` with ``stage`` inserted after the stage named ``after`` (for a stage
    defined outside this module, e.g. in a test or a plug-in)."""
    names = stage_names()
    i = names.index(after)
    return [*STAGES[: i + 1], stage, *STAGES[i + 1 :]]


__all__ = [
    "STAGES",
    "Progress",
    "Stage",
    "StageContext",
    "stage_names",
    "with_stage",
]
