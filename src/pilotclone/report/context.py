"""What every section of the report works from: the collected run, the figure store, the
problems so far, and every pilot whose verdicts the run holds (:func:`collect_pilots`), in the
order of the story: the expert, behaviour cloning, each DAgger iteration, each evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pilotclone import strictjson
from pilotclone.errors import PilotcloneError
from pilotclone.report.collect import (
    ROOT_LABEL,
    DaggerStage,
    EvaluationStage,
    IterationRecord,
    Problem,
    ReportInputError,
    RunFolder,
    TrainingStage,
    read_training,
)
from pilotclone.report.figures import Figure, FigureStore, read_trajectory, safe_name
from pilotclone.report.html import Raw, figure
from pilotclone.sim.trajectory import Trajectory


@dataclass
class PilotEntry:
    """One pilot's verdicts: ``grids`` maps a grid name to its report (``Evaluation.to_dict``
    or, for the demonstrations' expert, ``runs`` and ``skipped_points`` of the manifest)."""

    name: str
    stage: str
    kind: str  # "expert", "iteration", "evaluation", "transfer", "robustness"
    grids: dict[str, dict[str, Any]]
    note: str = ""
    #: the preset names a robustness evaluation was flown in (empty otherwise)
    disturbances: tuple[str, ...] = ()


@dataclass
class ReportContext:
    """The collected ``run``, the figures written into ``figures_dir`` (:attr:`store`),
    the files that could not be read (``problems``; with ``strict`` the first one raises
    :class:`~pilotclone.report.collect.ReportInputError`), the pilots (set by the builder:
    :func:`collect_pilots`) and the saved trajectories read so far."""

    run: RunFolder
    figures_dir: Path
    strict: bool = False
    problems: list[Problem] = field(default_factory=list)
    pilots: list[PilotEntry] = field(default_factory=list)
    trajectories: dict[tuple[str, str], tuple[Trajectory, Trajectory] | None] = field(
        default_factory=dict
    )
    n_figures: int = 0
    store: FigureStore = field(init=False)

    def __post_init__(self) -> None:
        self.problems = [*self.run.problems, *self.problems]
        self.store = FigureStore(self.figures_dir, self.problem)

    def problem(self, path: Path, message: str) -> None:
        """Record a file that cannot be read (``message`` names it); strict: raise."""
        if self.strict:
            raise ReportInputError(message)
        self.problems.append(Problem(path, message))

    def fig(self, f: Figure | None) -> Raw:
        """The embedded figure ``f`` with a unique anchor (nothing for None)."""
        if f is None:
            return Raw("")
        self.n_figures += 1
        return figure(f, f"fig-{self.n_figures}")

    def label(self, folder: Path) -> str:
        """``folder`` as the report names it (relative to the run folder)."""
        return self.run.label(folder)

    def prefix(self, folder: Path) -> str:
        """A file-name prefix for the figures of the stage in ``folder``."""
        lab = self.run.label(folder)
        return safe_name("run" if lab == ROOT_LABEL else lab)

    def flights(self, ev: EvaluationStage, grid: str) -> tuple[Trajectory, Trajectory] | None:
        """The saved (learned pilot, expert) trajectories of ``grid``, read once."""
        key = (str(ev.folder), grid)
        if key not in self.trajectories:
            pair = None
            if grid in ev.trajectories:
                pol, exp = ev.trajectories[grid]
                try:
                    pair = (read_trajectory(pol), read_trajectory(exp))
                except PilotcloneError as e:
                    self.problem(pol, str(e))
                if pair is not None and pair[0].batch_size != len(ev.grids[grid]["runs"]):
                    self.problem(
                        pol,
                        f"{pol}: {pair[0].batch_size} runs, {ev.folder / 'evaluation.json'} "
                        f"judges {len(ev.grids[grid]['runs'])}; its figures are left out",
                    )
                    pair = None
            self.trajectories[key] = pair
        return self.trajectories[key]


def n_success(rep: dict[str, Any]) -> int:
    """Runs of a grid report that passed the verdict."""
    if isinstance(rep.get("n_success"), int):
        return rep["n_success"]
    return sum(bool(r.get("success")) for r in rep.get("runs", []))


def n_runs(rep: dict[str, Any]) -> int:
    """Runs of a grid report."""
    return rep["n_runs"] if isinstance(rep.get("n_runs"), int) else len(rep.get("runs", []))


def iteration_name(loop: DaggerStage, rec: IterationRecord, ctx: ReportContext) -> str:
    if rec.index == 0:
        name = "behaviour cloning" if starts_from_bc(loop, ctx.run) else "starting policy"
    else:
        name = f"{loop.method_label} iteration {rec.index}"
    if sum(g.method == loop.method for g in ctx.run.daggers) > 1 or (
        rec.index == 0 and len(ctx.run.daggers) > 1
    ):
        name += f" ({ctx.label(loop.folder)})"
    if loop.final_iteration == rec.index:
        name += " [final]"
    return name


def starting_training(loop: DaggerStage, run: RunFolder) -> TrainingStage | None:
    """The training run of the loop's starting policy, if it can be found: among the run's
    own training runs, or where ``dagger.json`` says (absolute, or from the working
    folder)."""
    recorded = Path(str(loop.request.get("policy", "")))
    folder = recorded.parent.parent if recorded.suffix in (".pt", ".onnx") else recorded
    if not str(folder) or str(folder) == ".":
        return None
    for t in run.trainings:
        if t.folder.resolve() == folder.resolve() or str(t.folder).endswith(str(folder)):
            return t
    if (folder / "config.json").is_file():
        return read_training(folder)
    return None


def starts_from_bc(loop: DaggerStage, run: RunFolder) -> bool:
    """Whether the loop's starting policy is a behaviour-cloning run (no DAgger rounds)."""
    t = starting_training(loop, run)
    return t is not None and t.behaviour_cloning


def collect_pilots(ctx: ReportContext) -> list[PilotEntry]:
    """Every pilot whose verdicts the run holds, in the order of the story."""
    out: list[PilotEntry] = []
    for d in ctx.run.demos:
        if d.manifest is not None:
            grid = str(d.spec.get("grid") or "demonstrations")
            rep = {"runs": d.runs, "skipped_points": d.manifest.get("skipped_points") or []}
            mode = d.spec.get("mode", "guided")
            out.append(PilotEntry(f"expert ({mode})", ctx.label(d.folder), "expert", {grid: rep}))
    for loop in ctx.run.daggers:
        for rec in loop.iterations:
            if rec.evaluation:
                out.append(
                    PilotEntry(
                        iteration_name(loop, rec, ctx),
                        ctx.label(loop.folder),
                        "iteration",
                        rec.evaluation,
                    )
                )
    for ev in ctx.run.evaluations:
        rep = ev.report
        note = f"policy {rep.get('policy', '?')}, aircraft {rep.get('aircraft', '?')}"
        if rep.get("disturbance"):
            note += f", disturbance {_describe_disturbance(rep['disturbance'])}"
        name = {
            "evaluation": "evaluated policy",
            "transfer": "transfer",
            "robustness": "robustness",
        }[ev.kind] + f" ({ctx.label(ev.folder)})"
        presets = _disturbance_names(rep.get("disturbance"))
        out.append(PilotEntry(name, ctx.label(ev.folder), ev.kind, ev.grids, note, presets))
    return _distinct_grids(out)


def _points(rep: dict[str, Any]) -> tuple[tuple[float, float], ...]:
    return tuple(
        sorted(
            (float(r.get("speed_fps", 0.0)), float(r.get("altitude_ft", 0.0)))
            for r in rep.get("runs", [])
        )
    )


def _distinct_grids(pilots: list[PilotEntry]) -> list[PilotEntry]:
    """Grids of one name but other points (every ``--speeds/--altitudes`` grid is named
    ``custom``) renamed ``NAME [stage folder]`` (``NAME [demonstrations]`` for the expert's
    demonstrations), so that no table puts them side by side."""
    sets: dict[str, set[tuple[tuple[float, float], ...]]] = {}
    for p in pilots:
        for g, rep in p.grids.items():
            sets.setdefault(g, set()).add(_points(rep))
    clash = {g for g, v in sets.items() if len(v) > 1}
    for p in pilots:
        if clash & set(p.grids):
            tag = "demonstrations" if p.kind == "expert" else p.stage
            p.grids = {(f"{g} [{tag}]" if g in clash else g): r for g, r in p.grids.items()}
    return pilots


def _disturbance_names(d: Any) -> tuple[str, ...]:
    """The preset names of an evaluation's recorded ``disturbance`` (empty when none)."""
    names = (d.get("names") or d.get("disturbances")) if isinstance(d, dict) else None
    return tuple(map(str, names)) if isinstance(names, list) else ()


def _describe_disturbance(d: Any) -> str:
    names = _disturbance_names(d)
    if names:
        seed = d.get("seed")
        return ", ".join(names) + (f" (seed {seed})" if seed is not None else "")
    return strictjson.dumps(d, indent=None)


def expert_grids(ctx: ReportContext) -> dict[str, list[dict[str, Any]]]:
    """The guided expert's verdicts on every grid the run flew: the demonstrations' and, for
    the evaluation grids, the expert flights every evaluation compares with."""
    grids: dict[str, list[dict[str, Any]]] = {}
    for p in ctx.pilots:
        for g, rep in p.grids.items():
            if p.kind == "expert":
                grids.setdefault(g, rep["runs"])
            elif p.kind in ("iteration", "evaluation") and all(
                "expert_success" in r for r in rep["runs"]
            ):  # the expert on the same aircraft, in still air
                grids.setdefault(
                    g,
                    [
                        {**r, "success": r["expert_success"], "expert_success": None}
                        for r in rep["runs"]
                    ],
                )
    return grids


__all__ = [
    "PilotEntry",
    "ReportContext",
    "collect_pilots",
    "expert_grids",
    "iteration_name",
    "n_runs",
    "n_success",
    "starting_training",
    "starts_from_bc",
]
