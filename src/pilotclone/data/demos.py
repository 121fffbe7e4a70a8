"""Demonstration datasets: the expert flies a maneuver from every point of an envelope grid.

On disk (``OUT`` is the ``--out`` folder)::

    OUT/demos/demos.parquet   one row per sample of every run (columns below), all runs
    OUT/demos/manifest.json   what was asked, trim failures, per-run verdicts and command
                              smoothness (``sim.smoothness``); written last

Both files are written atomically (temporary name, then rename), the manifest after the data:
an interrupted ``demos`` leaves either the previous complete dataset or none, never a partial
file under the final name. A run whose expert failed the maneuver is kept and flagged
(``success`` false); training leaves such runs out by default.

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

import json
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pilotclone.atomic import write_text_atomic
from pilotclone.data.files import (
    SCHEMA_VERSION,
    json_default,
    trajectory_table,
    write_table_atomic,
)
from pilotclone.errors import PilotcloneError, TrimError, UnknownNameError
from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S, SUBSTEPS

MANEUVERS = ("split-s",)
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

    def __post_init__(self) -> None:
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


def _fly_chunk(spec: DemoSpec, idx: list[int]) -> tuple[pa.Table | None, list[dict], list[dict]]:
    """Trim and fly the points ``idx`` of ``spec`` in one batch (a worker's task)."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.control import NDIRateController
    from pilotclone.maneuvers import SplitS, assess_split_s
    from pilotclone.maneuvers.replay import RateProfile, Replay
    from pilotclone.sim.expert import ExpertPilot
    from pilotclone.sim.rollout import rollout
    from pilotclone.sim.smoothness import split_s_smoothness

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
    pilot = ExpertPilot(NDIRateController(ac), man)
    traj = rollout(
        ac,
        pilot,
        trims,
        n_samples=spec.n_samples,
        sample_dt_s=spec.sample_dt_s,
        substeps=spec.substeps,
        maneuver=spec.maneuver,
    )
    smooth = split_s_smoothness(traj)
    runs = []
    for j, i in enumerate(kept):
        v = assess_split_s(traj.time_s, traj.states[j], traj.load_factor[j])
        runs.append(
            {
                "run_id": i,
                "speed_fps": trims[j].speed_fps,
                "altitude_ft": trims[j].altitude_ft,
                "success": v.success,
                "failed": v.failed(),
                "criteria": v.to_dict()["criteria"],
                "smoothness": smooth.run(j),
            }
        )
    table = trajectory_table(traj, run_ids=kept)
    n = traj.n_samples
    phase = np.asarray(traj.meta["phase"], dtype=np.int8).reshape(-1)
    table = table.append_column("phase", pa.array(phase))
    table = table.append_column("success", pa.array(np.repeat([r["success"] for r in runs], n)))
    return table, runs, skipped


def _worker_init() -> None:
    """One compiled-kernel thread per worker process (the processes already use the cores)."""
    import numba

    numba.set_num_threads(1)


def generate_demos(
    spec: DemoSpec,
    *,
    workers: int = 1,
    strict: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> DemoResult:
    """Fly the expert over ``spec``'s points; ``workers`` > 1 splits them over processes.

    A point outside the model's range or that cannot be trimmed is reported by name in
    ``skipped``; with ``strict`` it raises :class:`TrimError` instead.
    """
    n = len(spec.speeds_fps)
    n_chunks = max(1, min(n, workers if workers > 1 else 1))
    chunks = [c.tolist() for c in np.array_split(np.arange(n), n_chunks)]
    results: list[tuple[pa.Table | None, list[dict], list[dict]]] = []
    if workers > 1:
        # spawn, not fork: the compiled kernels' OpenMP runtime is not fork-safe
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as pool:
            futs = [pool.submit(_fly_chunk, spec, c) for c in chunks]
            for k, f in enumerate(futs):
                results.append(f.result())
                if progress:
                    progress(k + 1, len(chunks))
    else:
        for k, c in enumerate(chunks):
            results.append(_fly_chunk(spec, c))
            if progress:
                progress(k + 1, len(chunks))
    tables = [r[0] for r in results if r[0] is not None]
    runs = [run for r in results for run in r[1]]
    skipped = [s for r in results for s in r[2]]
    if skipped and strict:
        raise TrimError("; ".join(s["error"] for s in skipped))
    if not tables:
        raise TrimError("no grid point could be trimmed: " + "; ".join(s["error"] for s in skipped))
    return DemoResult(spec, pa.concat_tables(tables), runs, skipped)


def write_demos(result: DemoResult, out: str | Path) -> tuple[Path, Path]:
    """Write ``OUT/demos/demos.parquet`` then ``OUT/demos/manifest.json``, each atomically."""
    d = Path(out) / "demos"
    spec = result.spec.__dict__.copy()
    meta = {"spec": spec, "n_runs": result.n_runs, "n_samples": result.spec.n_samples}
    data = write_table_atomic(result.table, d / "demos.parquet", meta)
    manifest = {
        "schema_version": SCHEMA_VERSION,
        "spec": spec,
        "n_runs": result.n_runs,
        "n_samples_per_run": result.spec.n_samples,
        "n_rows": result.table.num_rows,
        "success_rate": result.success_rate,
        "failed_runs": [r["run_id"] for r in result.runs if not r["success"]],
        "worst_smoothness": _worst_smoothness(result.runs),
        "skipped_points": result.skipped,
        "runs": result.runs,
    }
    write_text_atomic(d / "manifest.json", json.dumps(manifest, indent=1, default=json_default))
    return data, d / "manifest.json"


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


def load_manifest(out: str | Path) -> dict[str, Any]:
    d = Path(out) / "demos"
    m = d / "manifest.json"
    if not m.is_file() or not (d / "demos.parquet").is_file():
        raise DemosNotFoundError(
            f"{out}: no complete demonstration dataset (expected demos/demos.parquet and "
            "demos/manifest.json; run `pilotclone demos --out ...`)"
        )
    return json.loads(m.read_text())
