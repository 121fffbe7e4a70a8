"""Running the stages into one run folder: stamps, skipping, recomputing, resuming.

Each stage ``S`` of :data:`~pilotclone.pipeline.stages.STAGES` leaves two records in
``RUN/stages/`` (both JSON, written atomically):

* ``S.started.json`` before it runs: the hash of the configuration sections it reads and the
  output hashes of the stages it reads (its *key*);
* ``S.stamp.json`` after its outputs are complete: its key, the content hash of its outputs
  (every file under each output path, by relative path) and its time.

A stage is **skipped** when its stamp's key is the stage's key now and its outputs still hash
to what the stamp records. Otherwise it is **recomputed**: its stamp and started record are
removed, then its outputs, then it writes a new started record and runs; since its outputs
(and so their hash) change, every stage that reads them is recomputed in turn, and no other.
A stage **interrupted** (a started record of the same key, no valid stamp) is continued with
``resume``: the train and DAgger stages resume from their folders, the robustness stage keeps
its finished evaluations, the others run again from nothing. Without ``resume`` such a run is
refused, naming the stage (the commands' own ``--resume`` rule). A disabled stage (nothing
asked of it) is removed if an earlier run of it left outputs.

The folder itself: a folder that exists, is not empty and holds no ``config.toml`` and no
``stages/`` is not a run folder, and is refused before anything is written; one process at
a time writes a run folder (a second is refused while the first holds it).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pilotclone import __version__
from pilotclone.atomic import write_text_atomic
from pilotclone.errors import PilotcloneError
from pilotclone.pipeline.config import PipelineConfig, to_toml
from pilotclone.pipeline.stages import STAGES, ExecutorSpec, Progress, Stage, StageContext

try:  # POSIX; elsewhere a run folder is not locked
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

#: The resolved configuration, beside the results.
CONFIG_FILE = "config.toml"
#: The stages' records.
STAGES_DIR = "stages"
#: A disabled stage's output hash, as its readers see it.
DISABLED = "disabled"


class PipelineError(PilotcloneError, ValueError):
    """A run that cannot start or go on; the message names the folder or stage and what to
    do."""


class Reporter(Progress):
    """What the runner tells about the stages (nothing, here); the CLI's prints and draws."""

    def stage_start(self, stage: Stage, index: int, n: int, why: str) -> None:
        """``stage`` (``index`` of ``n``, 1-based) starts; ``why``: what made it run."""

    def stage_end(self, stage: Stage, status: str, seconds: float) -> None:
        """``stage`` ended: ``status`` is ``done``, ``skipped`` or ``disabled``."""


@dataclass
class StageOutcome:
    name: str
    status: str  # done, skipped, disabled
    seconds: float
    why: str = ""


@dataclass
class PipelineResult:
    out: Path
    stages: list[StageOutcome] = field(default_factory=list)

    def status(self, name: str) -> str:
        return next(s.status for s in self.stages if s.name == name)


# --- hashes and records -------------------------------------------------------------------


def tree_hash(root: Path, rels: Sequence[str]) -> str:
    """sha256 over every file under the paths ``rels`` of ``root`` (relative path, size and
    bytes, in sorted order); the atomic writers' temporaries (names starting with a dot) are
    left out. A missing path hashes as missing."""
    h = hashlib.sha256()
    for rel in rels:
        p = root / rel
        files = [p] if p.is_file() else sorted(q for q in p.rglob("*") if q.is_file())
        if not p.exists():
            h.update(f"missing:{rel}\n".encode())
            continue
        for f in files:
            if any(part.startswith(".") for part in f.relative_to(root).parts):
                continue
            h.update(f"{f.relative_to(root).as_posix()}:{f.stat().st_size}\n".encode())
            with f.open("rb") as fh:
                for chunk in iter(lambda fh=fh: fh.read(1 << 20), b""):
                    h.update(chunk)
    return h.hexdigest()


def _record(out: Path, stage: str, kind: str) -> Path:
    return out / STAGES_DIR / f"{stage}.{kind}.json"


def _read(path: Path) -> dict[str, Any] | None:
    """A record, or None when it is missing or cannot be read (a damaged record is as if
    the stage had not run: it is recomputed)."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _remove(out: Path, rels: Sequence[str]) -> None:
    for rel in rels:
        p = out / rel
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


@contextlib.contextmanager
def _holding(out: Path) -> Iterator[None]:
    """An exclusive lock on the run folder, refused (not waited for) when another process
    holds it; released when the process ends, SIGKILL included."""
    if fcntl is None:  # pragma: no cover - Windows
        yield
        return
    fd = os.open(out, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise PipelineError(
                f"{out}: another `pilotclone run` is writing into this folder; wait for it "
                "or choose another --out"
            ) from None
        yield
    finally:
        os.close(fd)


def check_run_folder(out: Path) -> None:
    """Refuse ``out`` when it exists and is not a run folder (see the module docstring)."""
    if not out.exists():
        return
    if not out.is_dir():
        raise PipelineError(f"--out {out}: exists and is not a folder")
    if (out / CONFIG_FILE).is_file() or (out / STAGES_DIR).is_dir():
        return
    if any(out.iterdir()):
        raise PipelineError(
            f"--out {out}: exists and holds files that `pilotclone run` did not write (no "
            f"{CONFIG_FILE}, no {STAGES_DIR}/); choose another --out, or delete the folder "
            "to run into it"
        )


def config_header(cfg_source: str) -> str:
    return (
        f"The configuration of this run, every key resolved ({cfg_source}; pilotclone "
        f"{__version__}).\nRerun or resume it with: pilotclone run --config THIS_FILE --out "
        "THIS_FOLDER [--resume]"
    )


# --- the run ------------------------------------------------------------------------------


def check_until(until: str | None, stages: Sequence[Stage] | None = None) -> None:
    """``until`` names a stage of ``stages`` (default :data:`STAGES`), or is None."""
    names = [s.name for s in (STAGES if stages is None else stages)]
    if until is not None and until not in names:
        raise PipelineError(f"--until {until!r}: unknown stage; valid: {', '.join(names)}")


def run_pipeline(
    cfg: PipelineConfig,
    out: str | Path,
    *,
    resume: bool = False,
    until: str | None = None,
    reporter: Reporter | None = None,
    stages: Sequence[Stage] | None = None,
    source: str = "",
    executor: ExecutorSpec | None = None,
) -> PipelineResult:
    """Run every stage of ``stages`` (default :data:`STAGES`) up to ``until`` (a stage name,
    default all) into ``out``: see the module docstring. ``cfg`` must be validated
    (:func:`~pilotclone.pipeline.config.load_config`); ``source`` says where it came from
    (the header of ``config.toml``); ``executor`` where the stages that run independent loops
    (the ensemble's members) run them (default: one after another in this process)."""
    out = Path(out)
    stages = list(STAGES if stages is None else stages)
    check_until(until, stages)
    names = [s.name for s in stages]
    rep = reporter or Reporter()
    check_run_folder(out)
    out.mkdir(parents=True, exist_ok=True)
    result = PipelineResult(out)
    with _holding(out):
        write_text_atomic(out / CONFIG_FILE, to_toml(cfg, config_header(source or "defaults")))
        (out / STAGES_DIR).mkdir(exist_ok=True)
        hashes: dict[str, str] = {}
        last = names.index(until) if until is not None else len(stages) - 1
        for i, stage in enumerate(stages[: last + 1]):
            result.stages.append(
                _one(stage, cfg, out, hashes, resume, rep, i + 1, last + 1, executor)
            )
    return result


def _one(
    stage: Stage,
    cfg: PipelineConfig,
    out: Path,
    hashes: dict[str, str],
    resume: bool,
    rep: Reporter,
    index: int,
    n: int,
    executor: ExecutorSpec | None = None,
) -> StageOutcome:
    """Skip, resume or (re)compute one stage; records its output hash in ``hashes``."""
    stamp_path, started_path = (
        _record(out, stage.name, "stamp"),
        _record(out, stage.name, "started"),
    )
    outputs = stage.outputs(cfg)
    if not stage.enabled(cfg):
        if stamp_path.exists() or started_path.exists():
            stamp_path.unlink(missing_ok=True)
            started_path.unlink(missing_ok=True)
            _remove(out, outputs)
        hashes[stage.name] = DISABLED
        rep.stage_end(stage, "disabled", 0.0)
        return StageOutcome(stage.name, "disabled", 0.0)
    missing = [name for name in stage.inputs if name not in hashes]
    if missing:
        raise PipelineError(
            f"stage {stage.name!r} reads {', '.join(missing)}, which no earlier stage wrote"
        )
    key = {
        "config_hash": cfg.slice_hash(stage.sections),
        "inputs": {name: hashes[name] for name in stage.inputs},
    }
    stamp = _read(stamp_path)
    why = "not run yet"
    if stamp is not None:
        same_key = {k: stamp.get(k) for k in key} == key
        if same_key and stamp.get("output_hash") == tree_hash(out, outputs):
            hashes[stage.name] = stamp["output_hash"]
            rep.stage_end(stage, "skipped", 0.0)
            return StageOutcome(stage.name, "skipped", 0.0, "up to date")
        if not same_key:
            changed = [] if stamp.get("config_hash") == key["config_hash"] else ["configuration"]
            changed += [k for k, v in key["inputs"].items() if stamp.get("inputs", {}).get(k) != v]
            why = f"changed: {', '.join(changed) or 'its record'}"
        else:
            why = "its outputs changed since they were stamped"
    started = _read(started_path)
    interrupted = stamp is None and started is not None and {k: started.get(k) for k in key} == key
    if interrupted and not resume:
        raise PipelineError(
            f"{out}: stage {stage.name!r} was interrupted (it started with this configuration "
            f"and never finished); rerun with --resume to continue it, or delete {out} to "
            "start over"
        )
    go_on = interrupted and stage.resumable
    if not go_on:  # from nothing: what an earlier attempt or configuration left goes first
        stamp_path.unlink(missing_ok=True)
        started_path.unlink(missing_ok=True)
        _remove(out, outputs)
        write_text_atomic(started_path, json.dumps({"stage": stage.name, **key}, indent=1))
    if interrupted:
        why = "continuing the interrupted stage" if go_on else "rerun after an interruption"
    rep.stage_start(stage, index, n, why)
    t0 = time.perf_counter()
    stage.run(
        StageContext(out, cfg, resume=go_on, progress=rep, executor=executor or ExecutorSpec())
    )
    seconds = time.perf_counter() - t0
    h = tree_hash(out, outputs)
    record = {
        "stage": stage.name,
        **key,
        "outputs": list(outputs),
        "output_hash": h,
        "seconds": seconds,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "pilotclone": __version__,
    }
    write_text_atomic(stamp_path, json.dumps(record, indent=1))
    hashes[stage.name] = h
    rep.stage_end(stage, "done", seconds)
    return StageOutcome(stage.name, "done", seconds, why)
