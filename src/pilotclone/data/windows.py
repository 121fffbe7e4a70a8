"""Training data for the learned pilot: runs from a demonstration file, the split by run,
the min-max scaler and sliding windows that index the data instead of copying it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pilotclone.aircraft.base import Array, ControlLimits
from pilotclone.data.demos import load_manifest
from pilotclone.data.features import compute_features
from pilotclone.data.files import (
    CONTROL_COLUMNS,
    SCHEMA_VERSION,
    STATE_COLUMNS,
    DatasetFileError,
    read_trajectory_table,
)

#: the model's physical range (as the evaluation's): a sample outside it is never a target
PHYSICAL_SPEED_FPS = (50.0, 3000.0)
PHYSICAL_ALPHA_RAD = np.pi / 2

COMMAND_COLUMNS = tuple(f"cmd_{c}" for c in CONTROL_COLUMNS)
ACTUATORS = ("throttle", "elevator", "aileron", "rudder")


@dataclass(frozen=True)
class Runs:
    """Runs of a dataset as arrays: features (R, T, F), targets (R, T, 4) — the expert's
    labels as normalised commands — and which samples are training targets, ``mask`` (R, T)
    (all of a demonstration; the aggregated samples of a DAgger round). Runs are keyed by
    ``(round, run_id)`` (``round`` -1 for the demonstrations), so aggregated rounds never
    interleave; ``speeds_fps`` / ``altitudes_ft`` are each run's trim point."""

    features: Array
    targets: Array
    run_ids: np.ndarray
    speeds_fps: Array
    altitudes_ft: Array
    success: np.ndarray
    feature_set: str
    time_s: Array
    mask: np.ndarray | None = None
    rounds: np.ndarray | None = None

    def __post_init__(self) -> None:
        r, t = self.features.shape[:2]
        if self.mask is None:
            object.__setattr__(self, "mask", np.ones((r, t), dtype=bool))
        if self.rounds is None:
            object.__setattr__(self, "rounds", np.full(r, -1, dtype=np.int32))

    @property
    def n_runs(self) -> int:
        return self.features.shape[0]

    @property
    def keys(self) -> list[tuple[int, int]]:
        """``(round, run_id)`` of every run: unique across the demonstrations and rounds."""
        return list(zip(self.rounds.tolist(), self.run_ids.tolist()))

    @property
    def n_targets(self) -> int:
        return int(self.mask.sum())

    def subset(self, idx: np.ndarray) -> Runs:
        return Runs(
            self.features[idx],
            self.targets[idx],
            self.run_ids[idx],
            self.speeds_fps[idx],
            self.altitudes_ft[idx],
            self.success[idx],
            self.feature_set,
            self.time_s,
            self.mask[idx],
            self.rounds[idx],
        )

    @staticmethod
    def concat(parts: list[Runs]) -> Runs:
        """Runs of several datasets of the same feature set and sampling, one after another."""
        if not parts:
            raise ValueError("nothing to concatenate")
        first = parts[0]
        for p in parts[1:]:
            if p.feature_set != first.feature_set or p.time_s.shape != first.time_s.shape:
                raise DatasetFileError(
                    "cannot aggregate runs of different feature sets or lengths: "
                    f"{first.feature_set}/{first.time_s.size} vs {p.feature_set}/{p.time_s.size}"
                )
        keys = [k for p in parts for k in p.keys]
        if len(set(keys)) != len(keys):
            raise DatasetFileError("aggregated runs repeat a (round, run) key")
        cat = np.concatenate
        return Runs(
            cat([p.features for p in parts]),
            cat([p.targets for p in parts]),
            cat([p.run_ids for p in parts]),
            cat([p.speeds_fps for p in parts]),
            cat([p.altitudes_ft for p in parts]),
            cat([p.success for p in parts]),
            first.feature_set,
            first.time_s,
            cat([p.mask for p in parts]),
            cat([p.rounds for p in parts]),
        )


#: the expert's label of each sample (the training target): ``expert_<control>``
LABEL_COLUMNS = tuple(f"expert_{c}" for c in CONTROL_COLUMNS)


def load_runs(run_dir: str | Path, feature_set: str, limits: ControlLimits) -> Runs:
    """Read ``RUN_DIR/demos/demos.parquet`` into per-run feature and target arrays. The
    targets are the expert's labels (``expert_*``), not whatever was commanded. A run is
    successful when the data file and the manifest both say so (a run the manifest records
    as failed, in ``failed_runs`` or its ``runs`` entry, is failed)."""
    manifest = load_manifest(run_dir)
    path = Path(run_dir) / "demos" / "demos.parquet"
    runs = read_runs(path, feature_set, limits, allow_nonfinite=False)
    failed = set(manifest["failed_runs"]) | {
        r["run_id"] for r in manifest["runs"] if r["success"] is False
    }
    if failed:
        runs = replace(runs, success=runs.success & ~np.isin(runs.run_ids, sorted(failed)))
    return runs


def read_runs(
    path: str | Path,
    feature_set: str,
    limits: ControlLimits,
    *,
    round_index: int = -1,
    allow_nonfinite: bool = True,
) -> Runs:
    """Runs of one trajectory file (a demonstration set or a DAgger round). A ``train_mask``
    column, where present, selects the training targets; from the first sample whose state,
    label or features are not finite, or whose speed or alpha leaves the physical range
    (:data:`PHYSICAL_SPEED_FPS`, :data:`PHYSICAL_ALPHA_RAD`), no sample of the run is a target
    (``allow_nonfinite=False`` refuses such runs instead), and those samples' features are
    zeroed so that no NaN or overflow reaches a tensor."""
    path = Path(path)
    table, _ = read_trajectory_table(path)
    need = (
        "run_id",
        "time_s",
        *STATE_COLUMNS,
        "an_g",
        *CONTROL_COLUMNS,
        *LABEL_COLUMNS,
        "success",
        "trim_speed_fps",
        "trim_altitude_ft",
    )
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise DatasetFileError(f"{path}: missing columns {missing} (schema {SCHEMA_VERSION})")
    extra = ("train_mask",) if "train_mask" in table.column_names else ()
    cols = {c: table.column(c).to_numpy(zero_copy_only=False) for c in (*need, *extra)}
    ids = cols["run_id"]
    order = np.lexsort((cols["time_s"], ids))
    uniq, counts = np.unique(ids, return_counts=True)
    if counts.min() != counts.max():
        raise DatasetFileError(
            f"{path}: runs have different lengths ({counts.min()}..{counts.max()})"
        )
    r, t = uniq.size, int(counts[0])

    def grid(c: str) -> Array:
        return cols[c][order].reshape(r, t)

    states = np.stack([grid(c) for c in STATE_COLUMNS], axis=-1)
    labels = np.stack([grid(c) for c in LABEL_COLUMNS], axis=-1)
    with np.errstate(invalid="ignore"):
        finite = (
            np.isfinite(states).all(axis=-1)
            & np.isfinite(labels).all(axis=-1)
            # inside the model's physical range (a departed aircraft's finite numbers are not)
            & (states[..., 0] > PHYSICAL_SPEED_FPS[0])
            & (states[..., 0] < PHYSICAL_SPEED_FPS[1])
            & (np.abs(states[..., 1]) < PHYSICAL_ALPHA_RAD)
        )
    finite = np.cumprod(finite, axis=1).astype(bool)  # up to the first bad sample
    # a demonstration the expert flew to success must be finite throughout; a failed one (a
    # diverged run, flagged in the file) is kept with its finite part and left out of
    # training by the caller unless asked for
    bad_runs = ~finite.all(axis=1) & grid("success")[:, 0].astype(bool)
    if not allow_nonfinite and bad_runs.any():
        bad = sorted(set(uniq[bad_runs].tolist()))
        raise DatasetFileError(
            f"{path}: non-finite states or labels in runs {bad}, which are marked successful"
        )
    states = np.where(finite[..., None], states, 0.0)
    states[..., 3] = np.unwrap(states[..., 3], axis=1)
    states[..., 5] = np.unwrap(states[..., 5], axis=1)
    applied = limits.normalise(np.stack([grid(c) for c in CONTROL_COLUMNS], axis=-1))
    applied = np.where(finite[..., None], applied, 0.0)
    an = np.where(finite, grid("an_g"), 0.0)
    targets = limits.normalise(np.where(finite[..., None], labels, 0.0))
    time_s = grid("time_s")[0]
    with np.errstate(invalid="ignore", over="ignore"):
        feats = compute_features(feature_set, states, applied, an, time_s, states[:, :1])
        finite &= np.cumprod(np.isfinite(feats).all(axis=-1), axis=1).astype(bool)
    feats = np.where(finite[..., None], feats, 0.0)
    mask = finite & (grid("train_mask").astype(bool) if extra else True)
    return Runs(
        features=feats,
        targets=targets,
        run_ids=uniq,
        speeds_fps=grid("trim_speed_fps")[:, 0],
        altitudes_ft=grid("trim_altitude_ft")[:, 0],
        success=grid("success")[:, 0].astype(bool),
        feature_set=feature_set,
        time_s=time_s,
        mask=mask,
        rounds=np.full(r, round_index, dtype=np.int32),
    )


def split_runs(
    n_runs: int,
    *,
    seed: int,
    fractions: tuple[float, float, float] = (0.70, 0.25, 0.05),
    groups: Array | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of train/validation/test runs: a seeded permutation of whole runs, so no window
    of a validation or test run is seen in training. Each split gets at least one run.

    ``groups`` (R, ...) keeps runs with equal group keys (e.g. the trim point of a
    demonstration and of every DAgger round flown from it) in the same split; the groups are
    permuted in order of first appearance, so demonstrations alone split as without groups."""
    if groups is None:
        gid = np.arange(n_runs)
    else:
        g = np.asarray(groups).reshape(n_runs, -1)
        _, first, inv = np.unique(g, axis=0, return_index=True, return_inverse=True)
        rank = np.argsort(np.argsort(first))  # group numbers in order of first appearance
        gid = rank[inv.ravel()]
    n_groups = int(gid.max()) + 1 if n_runs else 0
    if n_groups < 3:
        raise ValueError(
            f"need at least 3 runs (trim points) to split train/validation/test, got {n_groups}"
        )
    perm = np.random.default_rng(seed).permutation(n_groups)
    n_test = max(1, int(round(fractions[2] * n_groups)))
    n_val = max(1, int(round(fractions[1] * n_groups)))
    n_train = n_groups - n_val - n_test
    parts = (perm[:n_train], perm[n_train : n_train + n_val], perm[n_train + n_val :])
    tr, va, te = (np.flatnonzero(np.isin(gid, p)) for p in parts)
    return tr, va, te


@dataclass(frozen=True)
class MinMaxScaler:
    """Per-feature min-max scaling to [0, 1]; constant features map to 0."""

    low: Array
    high: Array

    @classmethod
    def fit(cls, features: Array, fixed: tuple[Array, Array] | None = None) -> MinMaxScaler:
        """Fit ``low``/``high`` on ``features`` (..., F). ``fixed`` (low, high), each (F,),
        keeps its finite entries instead of fitting them (NaN: fit), e.g.
        ``scaler_ranges(feature_set)`` for the features with a natural range."""
        f = features.reshape(-1, features.shape[-1])
        low, high = np.nanmin(f, axis=0), np.nanmax(f, axis=0)
        if fixed is not None:
            flo, fhi = (np.broadcast_to(np.asarray(a, dtype=np.float64), low.shape) for a in fixed)
            low = np.where(np.isfinite(flo), flo, low)
            high = np.where(np.isfinite(fhi), fhi, high)
        return cls(low, high)

    def transform(self, features: Array) -> Array:
        span = np.where(self.high > self.low, self.high - self.low, 1.0)
        return (features - self.low) / span

    def to_dict(self) -> dict[str, list[float]]:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, list[float]]) -> MinMaxScaler:
        return cls(np.asarray(d["low"], dtype=np.float64), np.asarray(d["high"], dtype=np.float64))


def padded(features: Array, window: int) -> Array:
    """Each run's features with ``window - 1`` copies of its first sample in front (R, W-1+T, F):
    the runtime fills its window from the trim state the same way."""
    pad = np.repeat(features[:, :1], window - 1, axis=1)
    return np.concatenate([pad, features], axis=1)


def window_index(
    n_runs: int, n_samples: int, window: int, mask: np.ndarray | None = None
) -> np.ndarray:
    """Start of every window in the flattened padded array: window (run, t) covers rows
    ``start .. start + window - 1`` and ends at sample t of that run. With ``mask`` (R, T)
    only the windows ending at masked samples."""
    run_len = n_samples + window - 1
    starts = np.arange(n_runs)[:, None] * run_len + np.arange(n_samples)[None, :]
    return starts[mask] if mask is not None else starts.ravel()
