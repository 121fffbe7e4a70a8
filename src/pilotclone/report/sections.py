"""The report's sections, one function each (:data:`BUILDERS`, in the order of
:data:`SECTIONS`): each takes the :class:`~pilotclone.report.context.ReportContext` and
returns the section's HTML blocks. A part of the run that is missing becomes a "not run"
line, never an error.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone import strictjson
from pilotclone.report.collect import (
    DEMO_FIGURES,
    METHOD_LABELS,
    DaggerStage,
    IterationRecord,
    TrainingStage,
)
from pilotclone.report.context import (
    PilotEntry,
    ReportContext,
    expert_grids,
    iteration_name,
    n_runs,
    n_success,
    starting_training,
)
from pilotclone.report.figures import Figure
from pilotclone.report.html import (
    Raw,
    columns,
    esc,
    fraction,
    heading,
    key_values,
    not_run,
    num,
    para,
    table,
)
from pilotclone.sim.trajectory import Trajectory

#: The report's sections: anchor and title, in order.
SECTIONS: tuple[tuple[str, str], ...] = (
    ("stages", "Stages"),
    ("setup", "Setup"),
    ("results", "Success rates and errors"),
    ("labels", "Expert labels and hand-overs"),
    ("timings", "Timings"),
    ("figures", "Figures per stage"),
    ("small-multiples", "Expert vs learned pilot per trim point"),
    ("success-maps", "Success over the envelope"),
    ("failures", "What failed and why"),
    ("trajectories-3d", "3-D trajectories"),
)
#: Samples kept per run in the interactive 3-D view (every n-th): 0.2 s at 0.04 s.
VIEW_DECIMATION = 5
#: The thesis' goal for the learned pilot on held-out trim points (issue 11's acceptance).
TARGET_SUCCESS = 0.95
#: The goals each pilot of a run is held to on ``heldout72``: (what, pilot kind, presets that
#: must all be among the evaluation's disturbances, success goal). The transfer's is on the
#: target aircraft's held-out points; robustness is asked under moderate turbulence and from
#: the initial-offset preset, each on its own.
GOALS: tuple[tuple[str, str, tuple[str, ...], float], ...] = (
    ("learned pilot, held-out points", "evaluation", (), TARGET_SUCCESS),
    ("transfer, the target's held-out points", "transfer", (), 0.90),
    ("robustness, moderate turbulence", "robustness", ("turbulence-moderate",), 0.90),
    ("robustness, initial offsets", "robustness", ("offsets",), 0.90),
)
GOAL_GRID = "heldout72"


def _axis(values: Iterable[Any]) -> str:
    """Distinct values of a grid axis, compactly."""
    v = sorted({float(x) for x in values if isinstance(x, int | float)})
    if not v:
        return "–"
    if len(v) <= 8:
        return ", ".join(f"{x:,.0f}" for x in v)
    return f"{v[0]:,.0f} – {v[-1]:,.0f} ({len(v)} values)"


def _value(v: Any) -> str:
    """A setting's value as text (long lists summarised)."""
    if isinstance(v, list | tuple):
        if len(v) > 8:
            return f"{len(v)} values: " + ", ".join(map(str, v[:6])) + ", ..."
        return ", ".join(map(str, v)) if v else "(none)"
    if isinstance(v, dict):
        return "; ".join(f"{k} {_value(x)}" for k, x in v.items()) or "(none)"
    if isinstance(v, float):
        return f"{v:.6g}"
    if v is None:
        return "(none)"
    return str(v)


def _status(text: str, good: bool | None) -> Raw:
    cls = {True: "ok", False: "bad", None: "not-run"}[good]
    return Raw(f'<span class="{cls}">{esc(text)}</span>')


# --- sections --------------------------------------------------------------------------------
def _stages(ctx: ReportContext) -> list[str]:
    run = ctx.run
    rows: list[list[Any]] = []
    for d in run.demos:
        if d.manifest is None:
            rows.append(
                [
                    "demonstrations",
                    ctx.label(d.folder),
                    _status("incomplete: no readable manifest", False),
                    "pilotclone demos --out RUN",
                ]
            )
        else:
            ok = sum(bool(r.get("success")) for r in d.runs)
            rows.append(
                [
                    "demonstrations",
                    ctx.label(d.folder),
                    _status(
                        f"complete: {d.manifest.get('n_runs', len(d.runs))} runs, expert "
                        f"{ok}/{len(d.runs)}",
                        True,
                    ),
                    "pilotclone demos",
                ]
            )
    for t in run.trainings:
        what = "behaviour cloning" if t.behaviour_cloning else "training (on DAgger rounds)"
        rows.append([what, ctx.label(t.folder), _training_status(t), "pilotclone train"])
    for c in run.criticals:
        rows.append(
            [
                "critical error",
                ctx.label(c.folder),
                _status(f"complete: limit {num(c.data.get('limit_dps'))} deg/s", True),
                "pilotclone critical-error",
            ]
        )
    for g in run.daggers:
        done = [r.index for r in g.iterations if r.evaluation is not None and r.index > 0]
        planned = g.planned_iterations
        if g.complete:
            st = _status(
                f"complete: {len(done)} iteration(s), final policy from iteration "
                f"{g.final_iteration}",
                True,
            )
        else:
            st = _status(
                f"incomplete: {len(done)} iteration(s) evaluated (dagger.json asks for "
                f"{planned}), no final.json (interrupted or still running)",
                False,
            )
        rows.append(
            [g.method_label, ctx.label(g.folder), st, f"pilotclone dagger --method {g.method}"]
        )
        start = starting_training(g, run)
        if start is not None and all(start is not t for t in run.trainings):
            what = "behaviour cloning" if start.behaviour_cloning else "starting policy"
            rows.append(
                [what, str(start.folder), _training_status(start, outside=True), "pilotclone train"]
            )
    for e in run.evaluations:
        grids = ", ".join(f"{k} {n_success(v)}/{n_runs(v)}" for k, v in e.grids.items())
        rows.append(
            [
                e.kind,
                ctx.label(e.folder),
                _status(f"complete: {grids}", True),
                "pilotclone evaluate --policy P --save DIR",
            ]
        )
    have = {r[0] for r in rows}
    expected = [
        ("demonstrations", "pilotclone demos --out RUN"),
        ("behaviour cloning", "pilotclone train --data RUN --out RUN/train"),
        ("critical error", "pilotclone critical-error --out RUN/critical"),
        *((m, f"pilotclone dagger --method {k}") for k, m in METHOD_LABELS.items()),
        ("evaluation", "pilotclone evaluate --policy P --save RUN/evaluation"),
        ("transfer", "pilotclone evaluate --aircraft OTHER --policy P --save DIR"),
        ("robustness", "pilotclone evaluate --disturbance NAMES --policy P --save DIR"),
    ]
    for what, how in expected:
        if what not in have:
            rows.append([what, "–", _status("not run", None), how])
    body = [table(("stage", "folder", "status", "command"), rows)]
    body.append(
        para(
            f"Run folder: {run.root}. Stages are found by the files their commands "
            "write (docs/report.md)."
        )
    )
    return body


def _training_status(t: TrainingStage, *, outside: bool = False) -> Raw:
    where = ", outside the run folder: the DAgger loop's starting policy" if outside else ""
    if t.config is None:
        return _status("unreadable config.json" + where, False)
    if not t.complete:
        return _status(
            f"incomplete: {len(t.metrics)} epoch(s), no test_metrics.json (interrupted or "
            f"still training){where}",
            False,
        )
    best = t.test.get("best_epoch") if t.test else "?"
    return _status(f"complete: {len(t.metrics)} epoch(s), best epoch {best}{where}", True)


def _setup(ctx: ReportContext) -> list[str]:
    run = ctx.run
    body: list[str] = []
    spec: dict[str, Any] = {}
    for d in run.demos:
        if d.spec:
            spec = d.spec
            break
    items: list[tuple[str, Any]] = []
    if spec:
        items += [
            ("aircraft", f"{spec.get('aircraft')} (xcg {spec.get('xcg')})"),
            ("maneuver", spec.get("maneuver")),
            (
                "expert",
                f"NDI rate controller, {spec.get('mode')} mode"
                + (f", rates {spec['rates_csv']}" if spec.get("rates_csv") else ""),
            ),
            (
                "sample period",
                f"{spec.get('sample_dt_s')} s ({spec.get('substeps')} "
                "integration steps per sample)",
            ),
            ("samples per run", spec.get("n_samples")),
        ]
    elif run.daggers:
        req = run.daggers[0].request
        items += [("aircraft", f"{req.get('aircraft')} (xcg {req.get('xcg')})")]
    grids = table(
        ("grid", "used for", "points", "speeds (ft/s)", "altitudes (ft)"),
        _grid_rows(ctx),
        caption="Trim-point grids",
    )
    if items:
        body.append(columns([key_values(items, caption="Aircraft and maneuver"), grids]))
    else:
        body += [not_run("demonstrations: aircraft and maneuver unknown"), grids]
    blocks: list[str] = []
    base: dict[str, Any] = {}
    for t in run.trainings:
        if t.config is not None:
            cfg = t.config.get("config") or {}
            base = base or cfg
            items = [(k, _value(v)) for k, v in cfg.items()]
            items += [
                ("features", _value(t.config.get("features"))),
                ("data", t.config.get("data")),
            ]
            blocks.append(key_values(items, caption=f"Training ({ctx.label(t.folder)})"))
    for g in run.daggers:
        items = [(k, _value(v)) for k, v in g.config.items()]
        items += [(k, _value(g.request.get(k))) for k in ("policy", "demos", "aircraft", "xcg")]
        start = starting_training(g, run)
        ref = ((start.config or {}).get("config") if start else None) or base
        retrain = next((r.training for r in g.iterations if r.training and r.training.config), None)
        if retrain is not None and retrain.config is not None:
            cfg = retrain.config.get("config") or {}
            diff = [k for k, v in cfg.items() if ref.get(k) != v] if ref else list(cfg)
            items += [(f"retraining: {k}", _value(cfg[k])) for k in diff]
        blocks.append(key_values(items, caption=f"{g.method_label} loop ({ctx.label(g.folder)})"))
    for c in run.criticals:
        per = c.data.get("per_phase") or {}
        keys = ("min_dps", "p5_dps", "p10_dps", "median_dps", "n_cases")
        rows = [[ph, *(v.get(k) for k in keys)] for ph, v in per.items() if isinstance(v, dict)]
        blocks.append(
            table(
                ("phase", "min", "5th pct", "10th pct", "median", "cases"),
                rows,
                caption=f"Critical rate-tracking error by phase, deg/s ({ctx.label(c.folder)}): "
                f"limit {num(c.data.get('limit_dps'))} deg/s, the smallest 10th percentile",
            )
        )
    if blocks:
        body.append(columns(blocks))
    else:
        body.append(not_run("training, critical-error search and DAgger: no configuration"))
    return body


def _grid_rows(ctx: ReportContext) -> list[list[Any]]:
    rows: list[list[Any]] = []
    seen: set[tuple[str, str]] = set()

    def add(name: str, use: str, sp: list[Any], al: list[Any]) -> None:
        if (name, use) not in seen:
            seen.add((name, use))
            rows.append([name, use, len(sp), _axis(sp), _axis(al)])

    for d in ctx.run.demos:
        if d.spec:
            add(
                str(d.spec.get("grid") or "custom"),
                f"demonstrations ({ctx.label(d.folder)})",
                list(d.spec.get("speeds_fps") or []),
                list(d.spec.get("altitudes_ft") or []),
            )
    for c in ctx.run.criticals:
        pts = [p for p in (c.data.get("grid") or {}).get("points") or [] if len(p) == 2]
        add(
            str((c.data.get("grid") or {}).get("name", "custom")),
            "critical-error search",
            [p[0] for p in pts],
            [p[1] for p in pts],
        )
    for g in ctx.run.daggers:
        grids = {}
        for r in g.iterations:
            grids.update(r.evaluation or {})
        tg = str(g.config.get("train_grid", "?"))
        runs = (grids.get(tg) or {}).get("runs") or []
        add(
            tg,
            f"{g.method_label} rounds",
            [r.get("speed_fps") for r in runs],
            [r.get("altitude_ft") for r in runs],
        )
        for name, rep in grids.items():
            add(
                name,
                f"{g.method_label} evaluation",
                [r.get("speed_fps") for r in rep["runs"]],
                [r.get("altitude_ft") for r in rep["runs"]],
            )
    for e in ctx.run.evaluations:
        for name, rep in e.grids.items():
            add(
                name,
                f"{e.kind} ({ctx.label(e.folder)})",
                [r.get("speed_fps") for r in rep["runs"]],
                [r.get("altitude_ft") for r in rep["runs"]],
            )
    return rows


def _results(ctx: ReportContext) -> list[str]:
    rows: list[list[Any]] = []
    for p in ctx.pilots:
        for g, rep in p.grids.items():
            n = n_runs(rep)
            skipped = len(rep.get("skipped_points") or [])
            if p.kind == "expert":
                rows.append(
                    [p.name, p.stage, g, fraction(n_success(rep), n)] + [None] * 8 + [skipped]
                )
                continue
            exp_ok = sum(bool(r.get("expert_success")) for r in rep["runs"])
            rows.append(
                [
                    p.name,
                    p.stage,
                    g,
                    fraction(n_success(rep), n),
                    fraction(exp_ok, n),
                    rep.get("departed_runs"),
                    rep.get("median_departure_time_s"),
                    rep.get("median_position_rmse_ft"),
                    rep.get("median_attitude_rmse_deg"),
                    rep.get("median_rate_rmse_dps"),
                    rep.get("median_command_rmse"),
                    rep.get("diverged_runs"),
                    skipped,
                ]
            )
    body: list[str] = []
    if rows:
        body.append(
            table(
                (
                    "pilot",
                    "stage",
                    "grid",
                    "success",
                    "expert success",
                    "departed",
                    "median departure (s)",
                    "position RMSE (ft)",
                    "attitude RMSE (deg)",
                    "rate RMSE (deg/s)",
                    "command RMSE",
                    "diverged",
                    "not trimmed",
                ),
                rows,
                caption="Closed loop: the Split-S verdict from every trim point, and the "
                "distance to the guided expert from the same point (medians over runs)",
            )
        )
        body.append(
            para(
                "A learned pilot departs when its attitude differs from the expert's by more than "
                "30 deg or its body rates by more than 60 deg/s; it diverges when its state leaves "
                "the model's physical range. Distances are over the samples before that. The "
                f"thesis' goal: {TARGET_SUCCESS:.0%} success on held-out points."
            )
        )
        for p in ctx.pilots:
            if p.note:
                body.append(para(f"{p.name}: {p.note}"))
        goals = _goal_rows(ctx)
        if goals:
            body.append(
                table(
                    ("goal", "pilot", "success", "goal success", "met"),
                    goals,
                    caption=f"Goals on {GOAL_GRID}: each pilot of the run that one applies to",
                )
            )
    else:
        body.append(not_run("no pilot was flown and judged (demonstrations, DAgger or evaluation)"))
    trainings = [
        (ctx.label(t.folder), "behaviour cloning" if t.behaviour_cloning else "training", t)
        for t in ctx.run.trainings
    ]
    for g in ctx.run.daggers:
        trainings += [
            (ctx.label(r.training.folder), f"{g.method_label} iteration {r.index}", r.training)
            for r in g.iterations
            if r.training is not None
        ]
    rows = []
    for lab, what, t in trainings:
        test = t.test or {}
        mse = test.get("mse") or {}
        rows.append(
            [
                lab,
                what,
                len(t.metrics),
                test.get("best_epoch"),
                test.get("loss"),
                mse.get("throttle"),
                mse.get("elevator"),
                mse.get("aileron"),
                mse.get("rudder"),
                test.get("recon"),
                len(test["test_runs"]) if isinstance(test.get("test_runs"), list) else None,
            ]
        )
    body.append(
        table(
            (
                "training",
                "what",
                "epochs",
                "best epoch",
                "test loss",
                "MSE throttle",
                "MSE elevator",
                "MSE aileron",
                "MSE rudder",
                "reconstruction",
                "test runs",
            ),
            rows,
            caption="Open loop: the test split's mean squared error per actuator "
            "(normalised commands)",
        )
    )
    for g in ctx.run.daggers:
        body.append(ctx.fig(_progress_figure(ctx, g)))
    return body


def _goal_rows(ctx: ReportContext) -> list[list[Any]]:
    """One row per (goal, pilot) that applies: the pilot of the goal's kind evaluated on
    :data:`GOAL_GRID` (in every preset the goal names), its success and whether it meets it."""
    rows: list[list[Any]] = []
    for what, kind, presets, goal in GOALS:
        for p in ctx.pilots:
            rep = p.grids.get(GOAL_GRID)
            # exactly the goal's presets: a composed disturbance is not the goal's
            if p.kind != kind or rep is None or set(p.disturbances) != set(presets):
                continue
            n, ok = n_runs(rep), n_success(rep)
            met = n > 0 and ok >= goal * n - 1e-9
            rows.append([what, p.name, fraction(ok, n), f"{goal:.0%}", "yes" if met else "no"])
    return rows


def _iteration_success(rec: IterationRecord, grid: str) -> float | None:
    if rec.evaluation and grid in rec.evaluation:
        rep = rec.evaluation[grid]
        return n_success(rep) / max(1, n_runs(rep))
    s = rec.summary or {}
    ok, n = s.get(f"{grid}_success"), s.get(f"{grid}_runs")
    return ok / n if isinstance(ok, int) and isinstance(n, int) and n > 0 else None


def _progress_figure(ctx: ReportContext, g: DaggerStage) -> Figure | None:
    from pilotclone.evaluate.plots import plot_dagger_progress
    from pilotclone.learn.dagger import total_labels

    recs = [r for r in g.iterations if r.evaluation or r.summary]
    grids = list(dict.fromkeys(k for r in recs for k in (r.evaluation or {})))
    if not recs or not grids:
        return None
    its = [r.index for r in recs]
    success = {k: [_iteration_success(r, k) for r in recs] for k in grids}
    labels = total_labels([r.round or {} for r in recs])
    name = f"{ctx.prefix(g.folder)}_progress"
    return ctx.store.draw(
        name,
        f"{g.method_label} ({ctx.label(g.folder)}): the pure learned pilot's success after "
        "each iteration and the expert labels aggregated so far",
        str(g.folder),
        lambda path: plot_dagger_progress(
            its, success, path, labels=labels, title=f"{g.method_label}: success per iteration"
        ),
    )


def _labels(ctx: ReportContext) -> list[str]:
    body: list[str] = []
    for d in ctx.run.demos:
        if d.manifest is not None:
            body.append(
                para(
                    f"Demonstrations ({ctx.label(d.folder)}): {d.manifest.get('n_rows', 0):,} "
                    f"expert-labelled samples, {d.manifest.get('n_runs', 0)} runs of "
                    f"{d.manifest.get('n_samples_per_run', 0)} samples (behaviour cloning trains "
                    "on those the expert flew successfully)."
                )
            )
    from pilotclone.learn.dagger import total_labels

    for g in ctx.run.daggers:
        recs = [r for r in g.iterations if r.index > 0]
        cum = total_labels([r.round or {} for r in recs])
        rows = []
        for r, c in zip(recs, cum):
            m = r.round or {}
            extra = m.get("beta", m.get("noise"))
            rows.append(
                [
                    r.index,
                    m.get("round"),
                    "+".join(m.get("pilot_names") or []) or None,
                    m.get("n_runs"),
                    m.get("samples_flown"),
                    m.get("labels_aggregated"),
                    c,
                    m.get("expert_flown_fraction"),
                    m.get("hand_overs"),
                    m.get("hand_overs_envelope"),
                    fraction(m.get("gated_success"), m.get("n_runs")),
                    m.get("threshold_dps"),
                    extra,
                ]
            )
        body.append(
            table(
                (
                    "iteration",
                    "round",
                    "flown by",
                    "runs",
                    "samples flown",
                    "expert labels aggregated",
                    "cumulative",
                    "expert-flown fraction",
                    "hand-overs",
                    "by the envelope guard",
                    "round flights that succeeded",
                    "gate threshold (deg/s)",
                    "beta / noise",
                ),
                rows,
                caption=f"{g.method_label} ({ctx.label(g.folder)}): what each round flew and "
                "aggregated; iteration k is trained on rounds 0..k-1",
            )
        )
    if not ctx.run.daggers:
        body.append(not_run("DAgger: no rounds, no hand-overs", "pilotclone dagger"))
    return body


def _timings(ctx: ReportContext) -> list[str]:
    rows: list[list[Any]] = []
    for d in ctx.run.demos:
        rows.append([ctx.label(d.folder), "demonstrations", None, "not recorded by the command"])
    for t in ctx.run.trainings:
        rows.append(
            [
                ctx.label(t.folder),
                f"training, {len(t.metrics)} epoch(s)",
                t.seconds,
                "metrics.jsonl (time of each epoch)",
            ]
        )
    for c in ctx.run.criticals:
        rows.append(
            [ctx.label(c.folder), "critical-error search", None, "not recorded by the command"]
        )
    for g in ctx.run.daggers:
        total = 0.0
        for r in g.iterations:
            if r.index == 0:
                continue
            sim = (r.round or {}).get("seconds")
            k = (
                f"{r.round['round']:03d}"
                if r.round and isinstance(r.round.get("round"), int)
                else "?"
            )
            rows.append(
                [
                    ctx.label(g.folder),
                    f"iteration {r.index}: round flown",
                    sim,
                    f"rounds/round-{k}.json",
                ]
            )
            tr, src = None, "not recorded"
            if r.training is not None and r.training.seconds is not None:
                tr, src = r.training.seconds, f"iter-{r.index}/train/metrics.jsonl"
            elif isinstance((r.summary or {}).get("seconds_training"), int | float):
                tr, src = r.summary["seconds_training"], "summary.json"
            rows.append([ctx.label(g.folder), f"iteration {r.index}: retraining", tr, src])
            total += (sim or 0.0) + (tr or 0.0)
        rows.append(
            [
                ctx.label(g.folder),
                f"{g.method_label}: rounds + retrainings",
                total,
                "sum of the above (the evaluation flights are not recorded)",
            ]
        )
    for e in ctx.run.evaluations:
        rows.append([ctx.label(e.folder), e.kind, None, "not recorded by the command"])
    return [
        table(
            ("stage", "step", "seconds", "source"),
            rows,
            caption="Wall-clock time where the commands record it",
        )
    ]


def _figures(ctx: ReportContext) -> list[str]:
    from pilotclone.evaluate.plots import plot_demos, plot_policy_vs_expert

    body: list[str] = []
    run = ctx.run
    for d in run.demos:
        body.append(heading(f"Demonstrations ({ctx.label(d.folder)})"))
        prefix = ctx.prefix(d.folder) + "_"
        figs: list[Figure | None] = []
        if len(d.figures) == len(DEMO_FIGURES):
            figs = [ctx.store.copy(p, prefix + n, DEMO_FIGURES[n]) for n, p in d.figures.items()]
        elif d.data.is_file() and d.manifest is not None:
            figs = list(
                ctx.store.draw_many(
                    prefix,
                    DEMO_FIGURES,
                    str(d.data),
                    lambda tmp, data=d.data: plot_demos(data, tmp),
                )
            )
        body += [ctx.fig(f) for f in figs] or [not_run("dataset figures: no readable dataset")]
    for t in run.trainings:
        body.append(heading(f"Training ({ctx.label(t.folder)})"))
        f = _training_figure(
            ctx, t, "Per-actuator train and validation MSE over epochs (thesis Fig. 3.7)"
        )
        body.append(ctx.fig(f) if f else not_run("training curves: no metrics.jsonl"))
    for g in run.daggers:
        body.append(heading(f"{g.method_label} ({ctx.label(g.folder)})"))
        for r in g.iterations:
            if r.training is None:
                continue
            f = _training_figure(
                ctx,
                r.training,
                f"{g.method_label} iteration {r.index}: "
                "per-actuator MSE of the retraining (thesis Figs. 3.10, 3.12, "
                "3.14 for iterations 1-3)",
                r.figures.get("mse_per_actuator.png"),
            )
            body.append(ctx.fig(f) if f else not_run(f"iteration {r.index}: training curves"))
    for e in run.evaluations:
        body.append(heading(f"{e.kind.capitalize()} ({ctx.label(e.folder)})"))
        for grid in e.grids:
            caps = {
                f"{grid}_trajectories_3d.png": f"{grid}: expert (solid) vs learned pilot "
                "(dashed) in 3-D (thesis Fig. 3.8)",
                f"{grid}_states_commands.png": f"{grid}: states and commands, expert vs "
                "learned pilot, first run",
            }
            prefix = ctx.prefix(e.folder) + "_"
            have = e.figures.get(grid) or {}
            if len(have) == len(caps):
                figs = [ctx.store.copy(p, prefix + n, caps[n]) for n, p in have.items()]
            elif (pair := ctx.flights(e, grid)) is not None:
                figs = list(
                    ctx.store.draw_many(
                        prefix,
                        caps,
                        str(e.trajectories[grid][0]),
                        lambda tmp, pair=pair, grid=grid: plot_policy_vs_expert(
                            pair[0], pair[1], tmp, prefix=grid
                        ),
                    )
                )
            else:
                figs = []
            body += [ctx.fig(f) for f in figs] or [
                not_run(f"{grid}: no figures and no saved trajectories")
            ]
    if not (run.demos or run.trainings or run.daggers or run.evaluations):
        body.append(not_run("no stage with figures"))
    return body


def _training_figure(
    ctx: ReportContext, t: TrainingStage, caption: str, existing: Path | None = None
) -> Figure | None:
    from pilotclone.evaluate.plots import plot_training_curves

    name = ctx.prefix(t.folder) + "_mse_per_actuator"
    src = existing or t.figure
    if src is not None:
        return ctx.store.copy(src, name, caption)
    if t.metrics:
        return ctx.store.draw(
            name,
            caption,
            str(t.folder / "metrics.jsonl"),
            lambda p: plot_training_curves(t.metrics, p),
        )
    return None


def _small_multiples(ctx: ReportContext) -> list[str]:
    from pilotclone.evaluate.plots import plot_split_s_small_multiples

    body: list[str] = [
        para(
            "One panel per trim point: the vertical profile of the Split-S (distance along the "
            "initial heading against altitude), the learned pilot green where its verdict passed "
            "and red where it failed, over the expert's from the same point (grey)."
        )
    ]
    drew = False
    for g in ctx.run.daggers:
        for r in g.iterations:
            if not r.evaluation:
                continue
            name = iteration_name(g, r, ctx)
            for grid, rep in r.evaluation.items():
                src = r.figures.get(f"split_s_{grid}.png")
                cap = f"{name}, {grid}: {n_success(rep)}/{n_runs(rep)} succeeded"
                if src is None:
                    body.append(not_run(f"{cap}: the loop saved no figure for this iteration"))
                    continue
                body.append(
                    ctx.fig(
                        ctx.store.copy(
                            src,
                            f"{ctx.prefix(g.folder)}_iter-{r.index}_split_s_{grid}",
                            cap,
                        )
                    )
                )
                drew = True
    for e in ctx.run.evaluations:
        for grid, rep in e.grids.items():
            pair = ctx.flights(e, grid)
            cap = (
                f"{e.kind} ({ctx.label(e.folder)}), {grid}: {n_success(rep)}/{n_runs(rep)} "
                "succeeded"
            )
            if pair is None:
                body.append(not_run(f"{cap}: no saved trajectories"))
                continue
            ok = [bool(r.get("success")) for r in rep["runs"]]
            short = f"{n_success(rep)}/{n_runs(rep)} succeeded"
            body.append(
                ctx.fig(
                    ctx.store.draw(
                        f"{ctx.prefix(e.folder)}_{grid}_small_multiples",
                        cap,
                        str(e.trajectories[grid][0]),
                        lambda p, pair=pair, ok=ok, short=short: plot_split_s_small_multiples(
                            pair[0], pair[1], ok, p, title=short
                        ),
                    )
                )
            )
            drew = True
    if not drew and not ctx.run.daggers and not ctx.run.evaluations:
        body.append(not_run("no learned pilot was flown", "pilotclone dagger / evaluate"))
    return body


def _success_maps(ctx: ReportContext) -> list[str]:
    from pilotclone.evaluate.plots import plot_success_maps

    panels: dict[str, dict[str, list[dict[str, Any]]]] = {}
    expert = expert_grids(ctx)
    if expert:
        panels["expert (guided)"] = expert
    for p in ctx.pilots:
        if p.kind != "expert":
            panels[p.name] = {g: rep["runs"] for g, rep in p.grids.items()}
    if not panels:
        return [not_run("no pilot was flown and judged")]
    f = ctx.store.draw(
        "success_maps",
        "Split-S verdict at every trim point, one panel per "
        "pilot (ringed: the expert failed there too)",
        str(ctx.run.root),
        lambda p: plot_success_maps(panels, p),
    )
    return [ctx.fig(f)]


def _criterion_requirements() -> dict[str, str]:
    """What each criterion of the Split-S verdict requires, from its thresholds."""
    from pilotclone.maneuvers.split_s import SplitSCriteria

    c = SplitSCriteria()
    lo, hi = c.altitude_loss_band
    return {
        "finite": "every state finite",
        "heading_change_deg": f"heading change {c.heading_change_deg:g} ± "
        f"{c.heading_tol_deg:g} deg",
        "final_phi_deg": f"final |bank| <= {c.final_phi_deg:g} deg",
        "final_theta_deg": f"final |pitch| <= {c.final_theta_deg:g} deg",
        "final_gamma_deg": f"final |flight-path angle| <= {c.final_gamma_deg:g} deg",
        "max_load_factor_g": f"load factor <= {c.n_max_g:g} g throughout",
        "alpha_max_deg": f"alpha <= {c.alpha_range_deg[1]:g} deg throughout",
        "alpha_min_deg": f"alpha >= {c.alpha_range_deg[0]:g} deg throughout",
        "min_altitude_ft": f"altitude >= {c.min_altitude_ft:,.0f} ft throughout",
        "inverted_before_dive": f"bank within {c.inverted_tol_deg:g} deg of inverted before "
        f"the flight path passes {c.dive_gamma_deg:g} deg",
        "min_flight_path_angle_deg": f"dives to {c.max_min_gamma_deg:g} deg or steeper",
        "pulled_through": "upright again with the flight path above "
        f"{c.pulled_through_gamma_deg:g} deg",
        "altitude_loss_ft": f"altitude loss {lo:g}-{hi:g} half-loop diameters at "
        f"{c.n_max_g:g} g (at least {c.min_altitude_loss_ft:g} ft)",
        "final_body_rate_dps": f"body rates <= {c.max_final_rate_dps:g} deg/s over the last "
        f"{c.settle_window_s:g} s",
        "inverted_episodes": "inverted exactly once",
        "total_rotation_deg": f"total body rotation <= {c.max_total_rotation_deg:g} deg",
        "finished": f"pulled through, then held level for {c.recovery_s:g} s",
    }


def _failure_counts(rep: dict[str, Any]) -> dict[str, int]:
    fbc = rep.get("failures_by_criterion")
    if isinstance(fbc, dict):
        return {str(k): int(v) for k, v in fbc.items() if isinstance(v, int)}
    out: dict[str, int] = {}
    for r in rep.get("runs", []):
        for k in r.get("failed") or []:
            out[k] = out.get(k, 0) + 1
    return out


def _failures(ctx: ReportContext) -> list[str]:
    from pilotclone.maneuvers.split_s import TRACK_PHASES

    req = _criterion_requirements()
    grids = list(dict.fromkeys(g for p in ctx.pilots for g in p.grids))
    if not grids:
        return [not_run("no pilot was flown and judged")]
    body: list[str] = [
        para(
            "Runs that broke each criterion of the Split-S verdict (a run usually breaks several; "
            "a run that diverged to non-finite states is judged on 'finite' alone)."
        )
    ]
    for g in grids:
        pilots = [p for p in ctx.pilots if g in p.grids]
        counts = [_failure_counts(p.grids[g]) for p in pilots]
        order = list(req) + sorted({k for c in counts for k in c} - set(req))
        rows: list[list[Any]] = [
            ["runs", ""] + [n_runs(p.grids[g]) for p in pilots],
            ["succeeded", ""] + [n_success(p.grids[g]) for p in pilots],
        ]
        for k in order:
            if any(c.get(k) for c in counts):
                rows.append(
                    [k, req.get(k, "")]
                    + [Raw(f'<span class="bad">{c[k]}</span>') if c.get(k) else 0 for c in counts]
                )
        body.append(
            table(
                ["criterion", "requires"] + [p.name for p in pilots],
                rows,
                caption=f"{g}: runs that failed each criterion",
            )
        )
        learned = [p for p in pilots if p.kind != "expert"]
        if learned:
            rows = []
            for p in learned:
                ph = p.grids[g].get("departure_phases") or {}
                rows.append(
                    [
                        p.name,
                        p.grids[g].get("departed_runs"),
                        p.grids[g].get("median_departure_time_s"),
                    ]
                    + [ph.get(k, 0) for k in TRACK_PHASES]
                )
            body.append(
                table(
                    ["pilot", "departed", "median time (s)", *TRACK_PHASES],
                    rows,
                    caption=f"{g}: the expert's phase when the learned pilot departed from it",
                )
            )
            body.append(_failure_detail(learned[-1], g, req))
    return body


def _failure_detail(p: PilotEntry, grid: str, req: dict[str, str]) -> Raw:
    """For one pilot and grid: each failed criterion's values over the runs that failed it."""
    runs = p.grids[grid]["runs"]
    rows = []
    for k, n in sorted(_failure_counts(p.grids[grid]).items(), key=lambda kv: -kv[1]):
        bad = [r for r in runs if k in (r.get("failed") or [])]
        vals = [(r.get("criteria") or {}).get(k, {}).get("value") for r in bad]
        vals = [v for v in vals if isinstance(v, int | float)]
        where = ", ".join(
            f"{r.get('speed_fps', 0):.0f}/{r.get('altitude_ft', 0):,.0f}" for r in bad[:4]
        ) + (", ..." if len(bad) > 4 else "")
        rng = f"{num(min(vals), '.4g')} .. {num(max(vals), '.4g')}" if vals else None
        rows.append([k, req.get(k, ""), n, rng, where])
    return table(
        ("criterion", "requires", "failed runs", "their values", "e.g. at ft/s / ft"),
        rows,
        caption=f"{p.name}, {grid}: the failed criteria's values",
    )


def _view_runs(
    flown: Trajectory, expert: Trajectory, runs: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The 3-D view's data of one grid: per run, (east, north, up) in feet from the run's
    start, every :data:`VIEW_DECIMATION`-th sample up to where the run left the physical
    range."""
    from pilotclone.evaluate.closed_loop import physical_samples

    out = []
    for i, r in enumerate(runs):
        x0 = expert.states[i, 0, [10, 9, 11]]

        def pts(x: np.ndarray, x0: np.ndarray = x0) -> list[list[int]]:
            x = x[physical_samples(x)][::VIEW_DECIMATION]
            return np.rint(x[:, [10, 9, 11]] - x0).astype(int).tolist()

        speed, alt = r.get("speed_fps", 0.0), r.get("altitude_ft", 0.0)
        out.append(
            {
                "label": f"{speed:.0f} ft/s, {alt:,.0f} ft",
                "success": bool(r.get("success")),
                "expert": pts(expert.states[i]),
                "learned": pts(flown.states[i]),
            }
        )
    return out


def _trajectories_3d(ctx: ReportContext) -> list[str]:
    order = {"evaluation": 0, "transfer": 1, "robustness": 2}
    for e in sorted(ctx.run.evaluations, key=lambda e: order.get(e.kind, 3)):
        grids = []
        for grid, rep in e.grids.items():
            pair = ctx.flights(e, grid)
            if pair is not None:
                grids.append({"name": grid, "runs": _view_runs(*pair, rep["runs"])})
        if grids:
            data = strictjson.dumps({"grids": grids}, indent=None).replace("</", "<\\/")
            options = "".join(f"<option>{esc(g['name'])}</option>" for g in grids)
            return [
                para(
                    f"{e.kind.capitalize()} ({ctx.label(e.folder)}): the saved trajectories, "
                    f"every {VIEW_DECIMATION}th sample, feet from the start of each run."
                ),
                Raw(
                    '<div id="traj3d"><label>grid <select name="grid">' + options + "</select>"
                    '</label><label>run <select name="run"></select></label><br>'
                    '<canvas width="960" height="600" aria-label="3-D trajectories"></canvas>'
                    f'</div><script type="application/json" id="traj3d-data">{data}</script>'
                ),
            ]
    return [
        not_run("no evaluation saved its trajectories", "pilotclone evaluate --policy P --save DIR")
    ]


BUILDERS: dict[str, Callable[[ReportContext], list[str]]] = {
    "stages": _stages,
    "setup": _setup,
    "results": _results,
    "labels": _labels,
    "timings": _timings,
    "figures": _figures,
    "small-multiples": _small_multiples,
    "success-maps": _success_maps,
    "failures": _failures,
    "trajectories-3d": _trajectories_3d,
}


__all__ = ["BUILDERS", "SECTIONS", "TARGET_SUCCESS", "VIEW_DECIMATION"]
