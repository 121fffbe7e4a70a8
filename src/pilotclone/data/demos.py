"""Demonstration datasets: the expert flies a maneuver from every point of an envelope grid.

On disk (``OUT`` is the ``--out`` folder)::

    OUT/demos/demos.parquet   one row per sample of every run (columns below), all runs
    OUT/demos/manifest.json   what was asked, trim failures, per-run verdicts and command
                              smoothness (``sim.smoothness``); written last

Both files are written atomically (temporary name, then rename), the manifest after the data,
and the manifest records the data file's size and content hash (``data_sha256``), which
:func:`load_manifest` checks: the two renames cannot happen in one step, so an interruption
between them leaves new data beside the previous manifest, and that pair is refused
(:class:`DemosMismatchError`, naming both files) — never read as one dataset. An interrupted
``demos`` therefore leaves the previous complete dataset, or one that is refused until the
command is rerun; never a partial file under the final name. A run whose expert failed the
maneuver is kept and flagged (``success`` false, the failed criteria in the manifest); a run
whose simulation diverged is such a run (criterion ``finite``, ``diverged_at_s``), its samples
NaN from then on, and the other runs of the batch fly on. Training leaves failed runs out by
default. :func:`check_demos_folder` refuses a folder that holds the demonstrations of another
request (``docs/reliability.md``).

Columns: ``run_id, time_s``, the states (``vt_fps, alpha_rad, beta_rad, phi_rad, theta_rad,
psi_rad, p_rps, q_rps, r_rps, pn_ft, pe_ft, pd_ft, h_ft, power_pct``), ``an_g`` (body-axis normal
load factor, g, = cos(theta) in level flight), the applied controls (``throttle, elevator_deg,
aileron_deg, rudder_deg``: actuator positions), the expert's commands (``cmd_*``, the training
label), the reference rates the controller tracked after its envelope protection
(``p_ref_rps`` ...) and the maneuver's own reference (``p_maneuver_rps`` ...), ``phase``,
``pilot``, the trim point
(``trim_speed_fps, trim_altitude_ft``) and ``success``.
"""

from __future__ import annotations

import contextvars
import json
import math
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pilotclone.atomic import folder_lock, write_text_atomic
from pilotclone.data.files import (
    SCHEMA_VERSION,
    DatasetFileError,
    content_hash,
    json_default,
    trajectory_table,
    write_table_atomic,
)
from pilotclone.errors import PilotcloneError, TrimError, UnknownNameError
from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S, SUBSTEPS

if TYPE_CHECKING:
    from pilotclone.control.identify import EffectivenessSchedule
    from pilotclone.executors import Executor
    from pilotclone.sim.trajectory import Trajectory

MANEUVERS = ("split-s",)
#: the dataset's two files in ``OUT/demos``
DATA_FILE = "demos.parquet"
MANIFEST_FILE = "manifest.json"
MODES = ("guided", "replay")


@dataclass(frozen=True)
class DemoSpec:
    """What to fly: aircraft, maneuver and mode, the trim points, and the sampling."""

    speeds_fps: tuple[float, ...]
    altitudes_ft: tuple[float, ...]
    aircraft: str = "f16"
    xcg: float = 0.35
    maneuver: str = "split-s"
    mode: str = "guided"
    rates_csv: str | None = None
    n_samples: int = N_SAMPLES
    sample_dt_s: float = SAMPLE_DT_S
    substeps: int = SUBSTEPS
    grid: str = "custom"
    #: who flies: ``ndi`` (model-based) or ``indi`` (pilotclone.sim.experts.EXPERTS)
    expert: str = "ndi"

    def __post_init__(self) -> None:
        from pilotclone.sim.experts import check_expert

        object.__setattr__(self, "expert", check_expert(self.expert))
        if self.maneuver not in MANEUVERS:
            raise UnknownNameError("maneuver", self.maneuver, MANEUVERS)
        if self.mode not in MODES:
            raise UnknownNameError("mode", self.mode, MODES)
        if len(self.speeds_fps) != len(self.altitudes_ft) or not self.speeds_fps:
            raise ValueError("speeds_fps and altitudes_ft must be equal-length and non-empty")


@dataclass
class DemoResult:
    spec: DemoSpec
    table: pa.Table
    runs: list[dict[str, Any]]
    skipped: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_runs(self) -> int:
        return len(self.runs)

    @property
    def success_rate(self) -> float:
        return float(np.mean([r["success"] for r in self.runs])) if self.runs else 0.0


def _fly_chunk(
    spec: DemoSpec, schedule: EffectivenessSchedule | None, idx: list[int]
) -> tuple[pa.Table | None, list[dict], list[dict]]:
    """Trim and fly the points ``idx`` of ``spec`` in one batch (a worker's task); an INDI
    expert uses the effectiveness table ``schedule`` identified once by the caller."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.maneuvers import SplitS
    from pilotclone.maneuvers.replay import RateProfile, Replay
    from pilotclone.sim.expert import ExpertPilot
    from pilotclone.sim.experts import expert_controller
    from pilotclone.sim.rollout import rollout

    ac = get_aircraft(spec.aircraft, xcg=spec.xcg)
    sp = [spec.speeds_fps[i] for i in idx]
    al = [spec.altitudes_ft[i] for i in idx]
    errors: list[tuple[int, str]] = []
    pts = ac.trim_batch(sp, al, strict=False, errors=errors)
    skipped = [
        {"index": idx[j], "speed_fps": sp[j], "altitude_ft": al[j], "error": msg}
        for j, msg in errors
    ]
    kept = [i for i, tp in zip(idx, pts) if tp is not None]
    trims = [tp for tp in pts if tp is not None]
    if not trims:
        return None, [], skipped
    if spec.mode == "guided":
        man = SplitS()
    else:
        prof = (
            RateProfile.from_csv(spec.rates_csv)
            if spec.rates_csv
            else RateProfile.default_split_s()
        )
        man = Replay(prof)
    ctl = expert_controller(ac, spec.expert, sample_dt_s=spec.sample_dt_s, schedule=schedule)
    pilot = ExpertPilot(ctl, man)
    traj = rollout(
        ac,
        pilot,
        trims,
        n_samples=spec.n_samples,
        sample_dt_s=spec.sample_dt_s,
        substeps=spec.substeps,
        maneuver=spec.maneuver,
    )
    table, runs = demo_table(traj, kept)
    for r in runs:
        r["expert"] = spec.expert
    return table, runs, skipped


def demo_table(traj: Trajectory, run_ids: list[int]) -> tuple[pa.Table, list[dict[str, Any]]]:
    """The demonstration rows (columns of the module docstring) and one record per run of an
    expert's flown batch ``traj``: the Split-S verdict (``success``, the ``failed`` criteria
    and every criterion), the command smoothness and whether the simulation diverged. A run
    that diverged (``traj.meta["diverged"]``, its states NaN from then on) fails with the
    criterion ``finite`` and records ``diverged_at_s``, the time of its first non-finite
    sample; the other runs are judged on their own."""
    from pilotclone.maneuvers import assess_split_s
    from pilotclone.sim.smoothness import split_s_smoothness

    smooth = split_s_smoothness(traj)
    trims = traj.meta["trim_points"]
    diverged = traj.meta.get("diverged") or [False] * traj.batch_size
    runs = []
    for j, i in enumerate(run_ids):
        v = assess_split_s(traj.time_s, traj.states[j], traj.load_factor[j])
        bad = np.flatnonzero(~np.isfinite(traj.states[j]).all(axis=1))
        runs.append(
            {
                "run_id": i,
                "speed_fps": trims[j]["speed_fps"],
                "altitude_ft": trims[j]["altitude_ft"],
                "success": v.success,
                "failed": v.failed(),
                "criteria": v.to_dict()["criteria"],
                "smoothness": smooth.run(j),
                "diverged": bool(diverged[j]),
                "diverged_at_s": float(traj.time_s[bad[0]]) if bad.size else None,
            }
        )
    table = trajectory_table(traj, run_ids=list(run_ids))
    n = traj.n_samples
    phase = np.asarray(traj.meta["phase"], dtype=np.int8).reshape(-1)
    table = table.append_column("phase", pa.array(phase))
    table = table.append_column("success", pa.array(np.repeat([r["success"] for r in runs], n)))
    return table, runs


def with_expert(spec: DemoSpec, expert: str) -> DemoSpec:
    """``spec`` flown by ``expert`` (a name :func:`~pilotclone.sim.experts.parse_expert`
    reads; recorded canonical)."""
    from pilotclone.sim.experts import check_expert

    return replace(spec, expert=check_expert(expert))


def generate_demos(
    spec: DemoSpec,
    *,
    workers: int = 1,
    strict: bool = False,
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | None = None,
    cache_dir: str | Path | None = None,
) -> DemoResult:
    """Fly ``spec``'s expert over its points; ``workers`` > 1 splits them over processes, or
    ``executor`` (:mod:`pilotclone.executors`: a local pool, a Ray cluster) runs one chunk
    of points per worker (``workers`` is then not used). The data do not depend on either.
    The INDI expert's table is identified (or read from ``cache_dir``'s cache) once, here.

    A point outside the model's range or that cannot be trimmed is reported by name in
    ``skipped``; with ``strict`` it raises :class:`TrimError` instead.
    """
    from pilotclone.executors import LocalExecutor, WorkerDiedError, split_chunks
    from pilotclone.sim.experts import expert_kind

    schedule = None
    if expert_kind(spec.expert) == "indi":
        from pilotclone.aircraft import get_aircraft
        from pilotclone.control.identify import load_or_identify

        schedule = load_or_identify(get_aircraft(spec.aircraft, xcg=spec.xcg), cache_dir=cache_dir)
    ex = executor if executor is not None else LocalExecutor(max(1, workers))
    try:
        chunks = split_chunks(len(spec.speeds_fps), ex.parallelism)
        results = ex.map_chunks(_fly_chunk, chunks, shared=(spec, schedule), progress=progress)
    except WorkerDiedError as e:
        where = f"{ex.parallelism} workers" if ex.name == "local" else f"the {ex.name} executor"
        raise DemosWorkerError(
            f"a worker process died (killed, or out of memory) while flying "
            f"{len(spec.speeds_fps)} trim points on {where}; nothing was "
            "written: rerun the command (fewer --workers if memory is short)" + f" ({e})"
        ) from None
    finally:
        if executor is None:
            ex.close()
    tables = [r[0] for r in results if r[0] is not None]
    runs = [run for r in results for run in r[1]]
    skipped = [s for r in results for s in r[2]]
    if skipped and strict:
        raise TrimError("; ".join(s["error"] for s in skipped))
    if not tables:
        raise TrimError("no grid point could be trimmed: " + "; ".join(s["error"] for s in skipped))
    return DemoResult(spec, pa.concat_tables(tables), runs, skipped)


def write_demos(
    result: DemoResult, out: str | Path, *, refuse_other: bool = False
) -> tuple[Path, Path]:
    """Write ``OUT/demos/demos.parquet`` then ``OUT/demos/manifest.json``, each atomically; the
    manifest records the data file's size and sha256, which :func:`load_manifest` checks.

    The folder is locked (:func:`~pilotclone.atomic.folder_lock`) from the check to the second
    rename, so two processes writing into one folder never interleave their files. With
    ``refuse_other`` (what ``pilotclone demos`` does unless forced), a folder that holds the
    demonstrations of another request raises :class:`DemosFolderError`
    (:func:`check_demos_folder`) and is left as it was."""
    d = Path(out) / "demos"
    spec = result.spec.__dict__.copy()
    meta = {"spec": spec, "n_runs": result.n_runs, "n_samples": result.spec.n_samples}
    with folder_lock(d):
        if refuse_other:
            check_demos_folder(out, result.spec)
        data = write_table_atomic(result.table, d / DATA_FILE, meta)
        manifest = {
            "schema_version": SCHEMA_VERSION,
            "spec": spec,
            "n_runs": result.n_runs,
            "n_samples_per_run": result.spec.n_samples,
            "n_rows": result.table.num_rows,
            "success_rate": result.success_rate,
            "failed_runs": [r["run_id"] for r in result.runs if not r["success"]],
            "diverged_runs": [r["run_id"] for r in result.runs if r.get("diverged")],
            "worst_smoothness": _worst_smoothness(result.runs),
            "skipped_points": result.skipped,
            "runs": result.runs,
            # the pair's seal: load_manifest refuses a data file of another size or hash
            "data_file": DATA_FILE,
            "data_bytes": data.stat().st_size,
            "data_sha256": content_hash([data]),
        }
        write_text_atomic(d / MANIFEST_FILE, json.dumps(manifest, indent=1, default=json_default))
    return data, d / MANIFEST_FILE


def _worst_smoothness(runs: list[dict[str, Any]]) -> dict[str, float | None]:
    """The largest value of each smoothness figure over the runs (None where none is finite)."""
    keys = {k for r in runs for k in r.get("smoothness", {})}
    out: dict[str, float | None] = {}
    for k in sorted(keys):
        v = [r["smoothness"][k] for r in runs if r["smoothness"].get(k) is not None]
        out[k] = max(v) if v else None
    return out


class DemosNotFoundError(PilotcloneError, FileNotFoundError):
    """A folder that holds no complete demonstration dataset."""


class DemosMismatchError(DatasetFileError):
    """A demonstration file and a manifest that do not belong together: an interrupted or
    concurrent ``pilotclone demos``, or a file changed or damaged since it was written."""


class DemosFolderError(PilotcloneError, FileExistsError):
    """A folder that holds the demonstrations of another request."""


class DemosWorkerError(PilotcloneError, RuntimeError):
    """A worker process of a parallel demonstration run died."""


def load_manifest(out: str | Path) -> dict[str, Any]:
    """The manifest of the dataset in ``OUT/demos``, after checking that the data file is
    the one it describes: its size and sha256 (``data_sha256``), or, for a manifest written
    before pilotclone recorded them, its row count and request. Raises
    :class:`DemosNotFoundError` when a file is missing, :class:`DemosMismatchError` (naming
    both files) when they do not belong together, and
    :class:`~pilotclone.data.files.DatasetFileError` for a damaged manifest."""
    d = Path(out) / "demos"
    m, data = d / MANIFEST_FILE, d / DATA_FILE
    if not m.is_file() or not data.is_file():
        raise DemosNotFoundError(
            f"{out}: no complete demonstration dataset (expected demos/demos.parquet and "
            "demos/manifest.json; run `pilotclone demos --out ...`)"
        )
    manifest = _read_manifest(m, out)
    check_manifest_fields(m, manifest)
    if "data_sha256" not in manifest or "data_bytes" not in manifest:
        if not _UNSEALED_ALLOWED.get():
            raise DatasetFileError(
                f"{m}: an unsealed manifest (no data_sha256 and data_bytes): the data file "
                "cannot be checked against it, so an edited or swapped file would go unseen; "
                f"rerun `pilotclone demos --out {out}` to seal it, or pass --allow-unsealed"
            )
        warnings.warn(
            f"{m}: an unsealed manifest (--allow-unsealed): the data file cannot be verified",
            UnsealedDataWarning,
            stacklevel=2,
        )
    _check_pair(data, m, manifest, out)
    return manifest


class UnsealedDataWarning(UserWarning):
    """Demonstrations read from a manifest without its data file's size and hash."""


_UNSEALED_ALLOWED: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "unsealed_allowed", default=False
)


@contextmanager
def unsealed_allowed(allow: bool = True) -> Iterator[None]:
    """Inside, :func:`load_manifest` reads a manifest without a seal (``data_sha256`` and
    ``data_bytes``, which every manifest pilotclone writes has) with a warning instead of
    refusing it: the ``--allow-unsealed`` of the commands that read demonstrations."""
    token = _UNSEALED_ALLOWED.set(allow)
    try:
        yield
    finally:
        _UNSEALED_ALLOWED.reset(token)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return (isinstance(v, int | float) and not isinstance(v, bool)) and math.isfinite(v)


def _int_list(v: Any) -> bool:
    return isinstance(v, list) and all(_is_int(x) for x in v)


#: every key a manifest must hold, with its check and what it should be
_MANIFEST_KEYS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "schema_version": (lambda v: v == SCHEMA_VERSION, f"the schema version {SCHEMA_VERSION}"),
    "spec": (lambda v: isinstance(v, dict), "an object (the request)"),
    "n_runs": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "n_rows": (lambda v: _is_int(v) and v >= 0, "an integer >= 0"),
    "n_samples_per_run": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "failed_runs": (_int_list, "a list of run ids"),
    "runs": (
        lambda v: isinstance(v, list) and all(isinstance(r, dict) for r in v),
        "a list of run objects",
    ),
}
_OPTIONAL_KEYS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "data_bytes": (lambda v: _is_int(v) and v >= 0, "an integer >= 0 (bytes)"),
    "data_sha256": (
        lambda v: isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v),
        "64 hexadecimal digits",
    ),
    "diverged_runs": (_int_list, "a list of run ids"),
    "skipped_points": (lambda v: isinstance(v, list), "a list"),
    "success_rate": (lambda v: v is None or (_is_num(v) and 0 <= v <= 1), "a number in 0..1"),
}
_SPEC_KEYS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "speeds_fps": (
        lambda v: isinstance(v, list) and bool(v) and all(_is_num(x) for x in v),
        "a non-empty list of finite numbers",
    ),
    "altitudes_ft": (
        lambda v: isinstance(v, list) and bool(v) and all(_is_num(x) for x in v),
        "a non-empty list of finite numbers",
    ),
    "aircraft": (lambda v: isinstance(v, str) and bool(v), "an aircraft name"),
    "xcg": (_is_num, "a finite number"),
    "maneuver": (lambda v: v in MANEUVERS, f"one of {', '.join(MANEUVERS)}"),
    "mode": (lambda v: v in MODES, f"one of {', '.join(MODES)}"),
    "n_samples": (lambda v: _is_int(v) and v >= 1, "an integer >= 1"),
    "sample_dt_s": (lambda v: _is_num(v) and v > 0, "a number > 0"),
}


def check_manifest_fields(m: Path, manifest: dict[str, Any]) -> None:
    """Every key of a demonstration manifest typed and in range, or a
    :class:`~pilotclone.data.files.DatasetFileError` naming the first one that is not."""

    def bad(key: str, v: Any, want: str) -> DatasetFileError:
        shown = json.dumps(v, default=str)
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        return DatasetFileError(
            f"{m}: damaged manifest: {key} is {shown}, it should be {want}; rerun `pilotclone "
            "demos` to rewrite the dataset"
        )

    for key, (ok, want) in _MANIFEST_KEYS.items():
        if key not in manifest:
            raise DatasetFileError(
                f"{m}: damaged manifest: no {key!r} ({want}); rerun `pilotclone demos` to "
                "rewrite the dataset"
            )
        if not ok(manifest[key]):
            raise bad(key, manifest[key], want)
    for key, (ok, want) in _OPTIONAL_KEYS.items():
        if key in manifest and not ok(manifest[key]):
            raise bad(key, manifest[key], want)
    spec = manifest["spec"]
    for key, (ok, want) in _SPEC_KEYS.items():
        if key in spec and not ok(spec[key]):
            raise bad(f"spec.{key}", spec[key], want)
    for key in ("speeds_fps", "altitudes_ft"):
        if key not in spec:
            raise DatasetFileError(
                f"{m}: damaged manifest: no 'spec.{key}'; rerun `pilotclone demos`"
            )
    if len(spec["speeds_fps"]) != len(spec["altitudes_ft"]):
        raise bad(
            "spec.altitudes_ft",
            spec["altitudes_ft"],
            f"as long as spec.speeds_fps ({len(spec['speeds_fps'])})",
        )
    for i, r in enumerate(manifest["runs"]):
        if not _is_int(r.get("run_id")) or not isinstance(r.get("success"), bool):
            raise bad(f"runs[{i}]", r, "an object with an integer run_id and a true/false success")
    if len(manifest["runs"]) != manifest["n_runs"]:
        raise bad(
            "n_runs", manifest["n_runs"], f"the number of runs listed ({len(manifest['runs'])})"
        )


def _read_manifest(m: Path, out: str | Path) -> dict[str, Any]:
    try:
        manifest = json.loads(m.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetFileError(
            f"{m}: damaged manifest, not valid JSON ({e}); rerun `pilotclone demos --out "
            f"{out}` with the same options to rewrite the dataset"
        ) from None
    if not isinstance(manifest, dict) or not isinstance(manifest.get("spec"), dict):
        raise DatasetFileError(
            f"{m}: damaged manifest (no 'spec' object); rerun `pilotclone demos`"
        )
    return manifest


def _check_pair(data: Path, m: Path, manifest: dict[str, Any], out: str | Path) -> None:
    """Refuse a data file that is not the one ``manifest`` describes."""
    rerun = (
        "the dataset was interrupted while being written, written by two commands at once, "
        f"or changed since; rerun `pilotclone demos --out {out}` with the same options"
    )
    if "data_sha256" in manifest:
        size, want = data.stat().st_size, manifest.get("data_bytes")
        if want is not None and size != want:
            raise DemosMismatchError(
                f"{data} does not belong to {m}: the manifest records {want} bytes, the file "
                f"has {size} ({'truncated' if size < want else 'another file'}); {rerun}"
            )
        got = content_hash([data])
        if got != manifest["data_sha256"]:
            raise DemosMismatchError(
                f"{data} does not belong to {m}: the manifest records sha256 "
                f"{str(manifest['data_sha256'])[:12]}..., the file has {got[:12]}...; {rerun}"
            )
        return
    # a manifest of an earlier pilotclone: the data file's own record of its request and size
    import pyarrow.parquet as pq

    try:
        md = pq.read_metadata(data)
        meta = json.loads((md.metadata or {}).get(b"pilotclone", b"{}"))
    except (pa.ArrowException, OSError, ValueError) as e:
        raise DatasetFileError(
            f"{data}: truncated or damaged, not a readable Parquet file ({e})"
        ) from None
    if md.num_rows != manifest.get("n_rows") or _plain(meta.get("spec")) != _plain(
        manifest["spec"]
    ):
        raise DemosMismatchError(
            f"{data} does not belong to {m}: {md.num_rows} rows of request "
            f"{_spec_summary(meta.get('spec'))}, the manifest describes {manifest.get('n_rows')} "
            f"rows of {_spec_summary(manifest['spec'])}; {rerun}"
        )


def _plain(obj: Any) -> Any:
    """``obj`` as it reads back from JSON (tuples as lists, numpy scalars as numbers)."""
    return json.loads(json.dumps(obj, default=json_default))


def _spec_summary(spec: Any) -> str:
    if not isinstance(spec, dict):
        return "(unknown)"
    n = len(spec.get("speeds_fps") or ())
    return f"grid {spec.get('grid')!r}, {n} points, {spec.get('aircraft')} {spec.get('mode')}"


def _existing_spec(out: str | Path) -> dict[str, Any] | None:
    """The request of whatever dataset ``OUT/demos`` holds (its manifest's, else its data
    file's), or None when it holds none that can be read."""
    d = Path(out) / "demos"
    try:
        return _read_manifest(d / MANIFEST_FILE, out)["spec"]
    except (OSError, DatasetFileError):
        pass
    try:
        import pyarrow.parquet as pq

        md = pq.read_metadata(d / DATA_FILE)
        spec = json.loads((md.metadata or {}).get(b"pilotclone", b"{}")).get("spec")
        return spec if isinstance(spec, dict) else None
    except (pa.ArrowException, OSError, ValueError, AttributeError):
        return None


def check_demos_folder(out: str | Path, spec: DemoSpec, *, force: bool = False) -> None:
    """Refuse (:class:`DemosFolderError`, naming the folder, what differs and how to go on)
    to write ``spec``'s demonstrations into ``OUT`` when ``OUT/demos`` holds those of another
    request (aircraft, grid, points, mode, sampling...). The same request may be written
    again: it is how an interrupted run is redone, and it writes the same data. ``force``
    allows the replacement. Cheap (reads the manifest): call it before flying."""
    if force:
        return
    old = _existing_spec(out)
    new = _plain(spec.__dict__)
    if old is not None:
        old = {"expert": "ndi", **_plain(old)}  # written before DemoSpec named its expert
    if old is None or old == new:
        return
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    raise DemosFolderError(
        f"{Path(out) / 'demos'}: holds the demonstrations of another request "
        f"({_spec_summary(old)}; now {_spec_summary(new)}; differing: {', '.join(diff)}); "
        f"write into another --out, or delete {Path(out) / 'demos'} to replace them"
    )
