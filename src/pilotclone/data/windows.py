"""Training data for the learned pilot: runs from a demonstration file, the split by run,
the min-max scaler and sliding windows that index the data instead of copying it.
"""

from __future__ import annotations

from dataclasses import dataclass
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

COMMAND_COLUMNS = tuple(f"cmd_{c}" for c in CONTROL_COLUMNS)
ACTUATORS = ("throttle", "elevator", "aileron", "rudder")


@dataclass(frozen=True)
class Runs:
    """Runs of a dataset as arrays: features (R, T, F), targets (R, T, 4) normalised commands,
    and per-run ids, trim points and success flags."""

    features: Array
    targets: Array
    run_ids: np.ndarray
    speeds_fps: Array
    altitudes_ft: Array
    success: np.ndarray
    feature_set: str
    time_s: Array

    @property
    def n_runs(self) -> int:
        return self.features.shape[0]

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
        )


def load_runs(run_dir: str | Path, feature_set: str, limits: ControlLimits) -> Runs:
    """Read ``RUN_DIR/demos/demos.parquet`` into per-run feature and target arrays."""
    load_manifest(run_dir)
    path = Path(run_dir) / "demos" / "demos.parquet"
    table, _ = read_trajectory_table(path)
    need = (
        "run_id",
        "time_s",
        *STATE_COLUMNS,
        "an_g",
        *CONTROL_COLUMNS,
        *COMMAND_COLUMNS,
        "success",
        "trim_speed_fps",
        "trim_altitude_ft",
    )
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise DatasetFileError(f"{path}: missing columns {missing} (schema {SCHEMA_VERSION})")
    cols = {c: table.column(c).to_numpy() for c in need}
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
    if not np.isfinite(states).all():
        bad = sorted(set(uniq[~np.isfinite(states).all(axis=(1, 2))].tolist()))
        raise DatasetFileError(f"{path}: non-finite states in runs {bad}")
    states[..., 3] = np.unwrap(states[..., 3], axis=1)
    states[..., 5] = np.unwrap(states[..., 5], axis=1)
    applied = limits.normalise(np.stack([grid(c) for c in CONTROL_COLUMNS], axis=-1))
    targets = limits.normalise(np.stack([grid(c) for c in COMMAND_COLUMNS], axis=-1))
    time_s = grid("time_s")[0]
    feats = compute_features(feature_set, states, applied, grid("an_g"), time_s, states[:, :1])
    return Runs(
        features=feats,
        targets=targets,
        run_ids=uniq,
        speeds_fps=grid("trim_speed_fps")[:, 0],
        altitudes_ft=grid("trim_altitude_ft")[:, 0],
        success=grid("success")[:, 0].astype(bool),
        feature_set=feature_set,
        time_s=time_s,
    )


def split_runs(
    n_runs: int, *, seed: int, fractions: tuple[float, float, float] = (0.70, 0.25, 0.05)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of train/validation/test runs: a seeded permutation of whole runs, so no window
    of a validation or test run is seen in training. Each split gets at least one run."""
    if n_runs < 3:
        raise ValueError(f"need at least 3 runs to split train/validation/test, got {n_runs}")
    perm = np.random.default_rng(seed).permutation(n_runs)
    n_test = max(1, int(round(fractions[2] * n_runs)))
    n_val = max(1, int(round(fractions[1] * n_runs)))
    n_train = n_runs - n_val - n_test
    return (
        np.sort(perm[:n_train]),
        np.sort(perm[n_train : n_train + n_val]),
        np.sort(perm[n_train + n_val :]),
    )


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
        low, high = f.min(axis=0), f.max(axis=0)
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


def window_index(n_runs: int, n_samples: int, window: int) -> np.ndarray:
    """Start of every window in the flattened padded array: window (run, t) covers rows
    ``start .. start + window - 1`` and ends at sample t of that run."""
    run_len = n_samples + window - 1
    return (np.arange(n_runs)[:, None] * run_len + np.arange(n_samples)[None, :]).ravel()
