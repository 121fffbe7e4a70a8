"""Reading a run folder: which stages ran, and what each one wrote.

A run folder (``runs/NAME``) holds what the commands wrote. A stage is recognised by the
files its command writes, in the run folder itself or in a subfolder up to
:data:`MAX_DEPTH` levels down:

========================  ======================================  ==============================
stage                     recognised by                           written by
========================  ======================================  ==============================
demonstrations            ``demos/manifest.json`` (+ ``figures/``)  ``pilotclone demos --out``
training run              ``config.json`` + ``metrics.jsonl``     ``pilotclone train --out``
critical error            ``critical_error.json``                 ``pilotclone critical-error``
DAgger loop               ``dagger.json``                         ``pilotclone dagger --out``
evaluation                ``evaluation.json`` with ``grids``      ``pilotclone evaluate --save``
========================  ======================================  ==============================

An evaluation of another aircraft than the demonstrations' is a *transfer* evaluation, one
flown in disturbances (``evaluate --disturbance``) a *robustness* evaluation.

What is missing is not an error: a stage that did not run is simply absent, a stage that
stopped part-way is read as far as it got (:attr:`DaggerStage.complete` and friends say
so). A file that is there but cannot be read (not JSON, or not the structure its command
writes) becomes a :class:`Problem` naming the file; with ``strict`` it raises
:class:`ReportInputError` instead. Nothing here flies, trains or plots.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pilotclone.errors import PilotcloneError

#: How many folder levels below the run folder stages are looked for.
MAX_DEPTH = 2
#: Folders never searched for stages (the commands' own sub-folders).
SKIP_FOLDERS = frozenset({"checkpoints", "figures", "rounds", "demos", "__pycache__"})
#: The figures ``pilotclone plot demos`` writes into ``RUN/figures``, with their captions.
DEMO_FIGURES = {
    "fig3_2_actuator_commands.png": "Actuator commands over every trim point (thesis Fig. 3.2)",
    "fig3_3_angular_rates.png": "Angular rates over every trim point (thesis Fig. 3.3)",
    "fig3_4_split_s_commands.png": "Split-S commands at 15,000 ft, 750 ft/s (thesis Fig. 3.4)",
    "trajectories_3d.png": "The expert's Split-S trajectories in 3-D",
}
#: How the report names the run folder itself among its stages' folders.
ROOT_LABEL = "(run folder)"
#: DAgger methods by the name ``pilotclone dagger --method`` takes.
METHOD_LABELS = {
    "limit": "Limit-DAgger",
    "dagger": "DAgger",
    "dart": "DART",
    "limit+dart": "Limit-DAgger + DART",
}


class ReportInputError(PilotcloneError, ValueError):
    """A run folder that cannot be reported: missing, holding no stage, or (with
    ``strict``) holding a file that cannot be read; the message names the folder or file."""


@dataclass(frozen=True)
class Problem:
    """A file that is there but cannot be read; ``message`` names it and says why."""

    path: Path
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass
class DemosStage:
    """``pilotclone demos --out FOLDER``: the checked manifest and the dataset's figures."""

    folder: Path
    manifest: dict[str, Any] | None
    figures: dict[str, Path] = field(default_factory=dict)

    @property
    def data(self) -> Path:
        return self.folder / "demos" / "demos.parquet"

    @property
    def spec(self) -> dict[str, Any]:
        return (self.manifest or {}).get("spec") or {}

    @property
    def runs(self) -> list[dict[str, Any]]:
        return list((self.manifest or {}).get("runs") or [])


@dataclass
class TrainingStage:
    """``pilotclone train --out FOLDER`` (or a DAgger iteration's retraining)."""

    folder: Path
    config: dict[str, Any] | None
    metrics: list[dict[str, Any]]
    test: dict[str, Any] | None
    figure: Path | None

    @property
    def complete(self) -> bool:
        """A training run writes ``test_metrics.json`` last."""
        return self.test is not None

    @property
    def behaviour_cloning(self) -> bool:
        """Trained on demonstrations only (no DAgger rounds)."""
        return self.config is not None and not self.config.get("rounds")

    @property
    def seconds(self) -> float | None:
        """The epochs' recorded time (``metrics.jsonl``), None when none is recorded."""
        s = [m.get("seconds") for m in self.metrics if isinstance(m.get("seconds"), int | float)]
        return float(sum(s)) if s else None


@dataclass
class CriticalStage:
    """``pilotclone critical-error --out FOLDER``."""

    folder: Path
    data: dict[str, Any]


@dataclass
class IterationRecord:
    """One iteration of a DAgger loop: iteration 0 is the starting policy; iteration ``k``
    is trained on the rounds ``0..k-1`` (round ``k-1`` flown by iteration ``k-1``'s pilot)."""

    index: int
    #: grid name -> the pure learned pilot's evaluation (``Evaluation.to_dict``)
    evaluation: dict[str, dict[str, Any]] | None = None
    #: the row of ``summary.json``
    summary: dict[str, Any] | None = None
    #: the manifest of the round this iteration was trained on last
    round: dict[str, Any] | None = None
    training: TrainingStage | None = None
    figures: dict[str, Path] = field(default_factory=dict)


@dataclass
class DaggerStage:
    """``pilotclone dagger --out FOLDER``: the request, its summary and every iteration."""

    folder: Path
    request: dict[str, Any]
    summary: list[dict[str, Any]] | None
    final: dict[str, Any] | None
    iterations: list[IterationRecord]

    @property
    def config(self) -> dict[str, Any]:
        return self.request.get("config") or {}

    @property
    def method(self) -> str:
        return str(self.config.get("method", "limit"))

    @property
    def method_label(self) -> str:
        return METHOD_LABELS.get(self.method, self.method)

    @property
    def planned_iterations(self) -> int | None:
        n = self.config.get("iterations")
        return n if isinstance(n, int) else None

    @property
    def complete(self) -> bool:
        """The loop writes ``final.json`` last."""
        return self.final is not None

    @property
    def final_iteration(self) -> int | None:
        it = (self.final or {}).get("iteration")
        return it if isinstance(it, int) else None


@dataclass
class EvaluationStage:
    """``pilotclone evaluate --policy P --save FOLDER``: the report per grid, the saved
    trajectories and figures."""

    folder: Path
    report: dict[str, Any]
    #: grid name -> (learned pilot's, expert's) trajectory files, where both were saved
    trajectories: dict[str, tuple[Path, Path]] = field(default_factory=dict)
    #: grid name -> {figure file name -> path}
    figures: dict[str, dict[str, Path]] = field(default_factory=dict)
    #: "evaluation", "transfer" or "robustness"
    kind: str = "evaluation"

    @property
    def grids(self) -> dict[str, dict[str, Any]]:
        return self.report.get("grids") or {}


@dataclass
class RunFolder:
    """Every stage found in a run folder, and the files that could not be read."""

    root: Path
    demos: list[DemosStage] = field(default_factory=list)
    trainings: list[TrainingStage] = field(default_factory=list)
    criticals: list[CriticalStage] = field(default_factory=list)
    daggers: list[DaggerStage] = field(default_factory=list)
    evaluations: list[EvaluationStage] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)

    def label(self, folder: Path) -> str:
        """``folder`` relative to the run folder (:data:`ROOT_LABEL` for the run folder)."""
        try:
            rel = folder.resolve().relative_to(self.root.resolve())
        except ValueError:
            return str(folder)
        return str(rel) if str(rel) != "." else ROOT_LABEL

    @property
    def empty(self) -> bool:
        return not (
            self.demos or self.trainings or self.criticals or self.daggers or self.evaluations
        )

    @property
    def aircraft(self) -> str | None:
        """The demonstrations' aircraft (the one the pilot learned on), if known."""
        for d in self.demos:
            if d.spec.get("aircraft"):
                return str(d.spec["aircraft"])
        for g in self.daggers:
            if g.request.get("aircraft"):
                return str(g.request["aircraft"])
        return None


class _Reader:
    """Reads files, turning unreadable ones into problems (or errors, when strict)."""

    def __init__(self, strict: bool) -> None:
        self.strict = strict
        self.problems: list[Problem] = []

    def problem(self, path: Path, message: str) -> None:
        if self.strict:
            raise ReportInputError(message)
        self.problems.append(Problem(path, message))

    def json(self, path: Path, what: str, check: Callable[[Any], str | None] | None = None) -> Any:
        """The JSON in ``path``; None when the file is missing or cannot be read (a problem
        then names it). ``check`` returns what is wrong with the structure, or None."""
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_bytes().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            self.problem(path, f"{path}: damaged, not valid JSON ({e}); {what}")
            return None
        except OSError as e:
            self.problem(path, f"{path}: cannot be read ({e})")
            return None
        why = check(data) if check else None
        if why is not None:
            self.problem(path, f"{path}: not {what} ({why})")
            return None
        return data


# --- structure checks: what each command writes, at the level the report relies on ---------
def _is_dict(d: Any) -> str | None:
    return None if isinstance(d, dict) else f"a JSON {type(d).__name__}, expected an object"


def _needs(*keys: str) -> Callable[[Any], str | None]:
    def check(d: Any) -> str | None:
        if (why := _is_dict(d)) is not None:
            return why
        missing = [k for k in keys if k not in d]
        return f"no {', '.join(repr(k) for k in missing)}" if missing else None

    return check


def _grid_reports(grids: Any) -> str | None:
    if not isinstance(grids, dict):
        return "the grids are not an object"
    for name, g in grids.items():
        if not isinstance(g, dict) or not isinstance(g.get("runs"), list):
            return f"grid {name!r} has no list of runs"
        for r in g["runs"]:
            if not (isinstance(r, dict) and {"speed_fps", "altitude_ft", "success"} <= set(r)):
                return f"grid {name!r} has a run without speed_fps, altitude_ft and success"
    return None


def _evaluation_file(d: Any) -> str | None:
    return _needs("grids")(d) or _grid_reports(d["grids"])


def _summary_file(d: Any) -> str | None:
    if not isinstance(d, list):
        return f"a JSON {type(d).__name__}, expected a list of iterations"
    if not all(isinstance(r, dict) and isinstance(r.get("iteration"), int) for r in d):
        return "a row without an integer 'iteration'"
    return None


# --- the stages ------------------------------------------------------------------------------
def _demos(folder: Path, rd: _Reader) -> DemosStage:
    from pilotclone.data.demos import DemosNotFoundError, load_manifest

    manifest = None
    try:
        manifest = load_manifest(folder)  # checks that the data file is the one described
    except DemosNotFoundError:
        pass  # half a dataset: reported as incomplete
    except (PilotcloneError, OSError) as e:
        rd.problem(folder / "demos" / "manifest.json", str(e))
    figs = {n: folder / "figures" / n for n in DEMO_FIGURES if (folder / "figures" / n).is_file()}
    return DemosStage(folder, manifest, figs)


def read_training(folder: Path, rd: _Reader | None = None) -> TrainingStage:
    """A training run folder, as far as it got (unreadable files are left out quietly when
    no reader ``rd`` collects them)."""
    from pilotclone.learn.bc import read_metrics
    from pilotclone.policy.checkpoint import CheckpointError

    rd = rd or _Reader(strict=False)
    config = rd.json(folder / "config.json", "a training run's config.json", _needs("config"))
    metrics: list[dict[str, Any]] = []
    if (folder / "metrics.jsonl").is_file():
        try:
            metrics = [m for m in read_metrics(folder) if isinstance(m, dict)]
        except CheckpointError as e:
            rd.problem(folder / "metrics.jsonl", str(e))
    test = rd.json(folder / "test_metrics.json", "a training run's test_metrics.json", _is_dict)
    fig = folder / "figures" / "mse_per_actuator.png"
    return TrainingStage(folder, config, metrics, test, fig if fig.is_file() else None)


def _critical(folder: Path, rd: _Reader) -> CriticalStage | None:
    d = rd.json(
        folder / "critical_error.json",
        "a critical-error file (`pilotclone critical-error`)",
        _needs("limit_dps", "per_phase"),
    )
    return None if d is None else CriticalStage(folder, d)


_ITER = re.compile(r"^iter-(\d+)$")
_ROUND = re.compile(r"^round-(\d+)\.json$")


def _dagger(folder: Path, rd: _Reader) -> DaggerStage | None:
    request = rd.json(folder / "dagger.json", "a DAgger loop's request", _needs("config"))
    if request is None:
        return None
    summary = rd.json(folder / "summary.json", "a DAgger loop's summary", _summary_file)
    final = rd.json(folder / "final.json", "a DAgger loop's final.json", _needs("iteration"))
    its: dict[int, IterationRecord] = {}

    def it(k: int) -> IterationRecord:
        return its.setdefault(k, IterationRecord(k))

    for row in summary or []:
        it(row["iteration"]).summary = row
    for sub in sorted(folder.iterdir()) if folder.is_dir() else []:
        m = _ITER.match(sub.name)
        if m is None or not sub.is_dir():
            continue
        rec = it(int(m.group(1)))
        rec.evaluation = rd.json(
            sub / "evaluation.json", "a DAgger iteration's evaluation", _grid_reports
        )
        if (sub / "train").is_dir():
            rec.training = read_training(sub / "train", rd)
        figs = sub / "figures"
        rec.figures = {p.name: p for p in sorted(figs.glob("*.png"))} if figs.is_dir() else {}
    rounds = folder / "rounds"
    for p in sorted(rounds.glob("round-*.json")) if rounds.is_dir() else []:
        m = _ROUND.match(p.name)
        if m is not None:
            man = rd.json(p, "a DAgger round's manifest", _needs("round"))
            if man is not None:
                it(int(m.group(1)) + 1).round = man
    return DaggerStage(folder, request, summary, final, [its[k] for k in sorted(its)])


def _evaluation(folder: Path, rd: _Reader, aircraft: str | None) -> EvaluationStage | None:
    rep = rd.json(
        folder / "evaluation.json",
        "an evaluation report (`pilotclone evaluate --policy P --save DIR`)",
        _evaluation_file,
    )
    if rep is None:
        return None
    ev = EvaluationStage(folder, rep)
    for g in ev.grids:
        pol, exp = folder / f"{g}_policy.parquet", folder / f"{g}_expert.parquet"
        if pol.is_file() and exp.is_file():
            ev.trajectories[g] = (pol, exp)
        ev.figures[g] = {
            n: folder / "figures" / n
            for n in (f"{g}_trajectories_3d.png", f"{g}_states_commands.png")
            if (folder / "figures" / n).is_file()
        }
    if rep.get("disturbance"):
        ev.kind = "robustness"
    elif aircraft is not None and rep.get("aircraft") not in (None, aircraft):
        ev.kind = "transfer"
    return ev


def collect_run(
    root: str | Path, *, strict: bool = False, skip: tuple[Path, ...] = ()
) -> RunFolder:
    """Every stage in the run folder ``root`` (see the module docstring); folders in ``skip``
    (e.g. the report's own figure folder) are not searched. Raises
    :class:`ReportInputError` when ``root`` is not a folder or holds no stage at all, and,
    with ``strict``, at the first file that cannot be read."""
    root = Path(root)
    if not root.is_dir():
        raise ReportInputError(
            f"{root}: no such folder; give a run folder (what `pilotclone demos --out`, "
            "`train --out`, `dagger --out` or `evaluate --save` wrote)"
        )
    rd = _Reader(strict)
    run = RunFolder(root)
    skipped = {p.resolve() for p in skip}
    found: list[tuple[str, Path]] = []

    def walk(d: Path, depth: int) -> None:
        if d.resolve() in skipped:
            return
        if (d / "dagger.json").is_file():
            found.append(("dagger", d))
            return
        if (d / "config.json").is_file() and (d / "metrics.jsonl").is_file():
            found.append(("training", d))
            return
        if (d / "critical_error.json").is_file():
            found.append(("critical", d))
            return
        if (d / "transfer.json").is_file():  # pilotclone transfer: each variant's evaluation
            # (its target/ demonstrations are the target's, not this run's)
            for sub in sorted(d.glob("variant-*")):
                if (sub / "evaluation.json").is_file():
                    found.append(("evaluation", sub))
            return
        if (d / "evaluation.json").is_file():
            found.append(("evaluation", d))
            return
        if (d / "demos" / "manifest.json").is_file() or (d / "demos" / "demos.parquet").is_file():
            found.append(("demos", d))
        if depth >= MAX_DEPTH:
            return
        for sub in sorted(d.iterdir()):
            if sub.is_dir() and not sub.name.startswith(".") and sub.name not in SKIP_FOLDERS:
                walk(sub, depth + 1)

    walk(root, 0)
    for kind, d in found:  # demonstrations first: an evaluation's kind needs their aircraft
        if kind == "demos":
            run.demos.append(_demos(d, rd))
    for kind, d in found:
        if kind == "training":
            run.trainings.append(read_training(d, rd))
        elif kind == "critical" and (c := _critical(d, rd)) is not None:
            run.criticals.append(c)
        elif kind == "dagger" and (g := _dagger(d, rd)) is not None:
            run.daggers.append(g)
    for kind, d in found:
        if kind == "evaluation" and (e := _evaluation(d, rd, run.aircraft)) is not None:
            run.evaluations.append(e)
    run.problems = rd.problems
    if run.empty and not run.problems:
        raise ReportInputError(
            f"{root}: holds no output of a pilotclone command (looked for demos/manifest.json, "
            "config.json + metrics.jsonl, critical_error.json, dagger.json and evaluation.json "
            f"up to {MAX_DEPTH} folders down)"
        )
    return run


__all__ = [
    "DEMO_FIGURES",
    "MAX_DEPTH",
    "METHOD_LABELS",
    "ROOT_LABEL",
    "CriticalStage",
    "DaggerStage",
    "DemosStage",
    "EvaluationStage",
    "IterationRecord",
    "Problem",
    "ReportInputError",
    "RunFolder",
    "TrainingStage",
    "collect_run",
    "read_training",
]
