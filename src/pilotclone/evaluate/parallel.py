"""Closed-loop evaluation of a policy over many trim points, in chunks on an executor.

:func:`evaluate_policy_on` is :func:`pilotclone.evaluate.closed_loop.evaluate_policy` (a
policy and the guided expert from the same points, judged alike) with the points cut into one
chunk per worker (:func:`~pilotclone.executors.split_chunks`); each chunk is trimmed, flown
and judged where it runs, and the chunks' :class:`~pilotclone.evaluate.closed_loop.Evaluation`
runs and trajectories are merged in the order of the points before the report is made, so
medians and counts are over all runs as in one batch; no chunk holds a single point
(:data:`MIN_POLICY_CHUNK`), which torch flies by another kernel.
:func:`pilotclone.evaluate.runs.evaluate_policy_grids` calls it when given an executor (the
same report and files).

Disturbed evaluation is not chunked: a disturbance draws its random numbers for the whole
batch at once (``pilotclone.sim.disturbances``), so another cut of the points would fly
other draws from the same seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pilotclone.errors import TrimError
from pilotclone.executors.core import Executor, split_chunks

if TYPE_CHECKING:
    from pilotclone.evaluate.closed_loop import Evaluation
    from pilotclone.policy.checkpoint import PolicyCheckpoint
    from pilotclone.policy.onnx import OnnxPolicy
    from pilotclone.sim.trajectory import Trajectory

#: The fewest points of a policy-evaluation chunk (unless the grid has fewer): torch runs the
#: network on a batch of one aircraft by another kernel than on two or more, whose results
#: differ in the last bits (measured here: batch 1 differs from the batch of 300 in every
#: run, batches of 2 to 299 equal it bit for bit), and a learned pilot's flight amplifies them.
MIN_POLICY_CHUNK = 2
#: The entries of a rollout's ``Trajectory.meta`` that hold one value per run (concatenated
#: in order when chunks are merged); every other entry must be the same in every chunk.
PER_RUN_META: tuple[str, ...] = ("trim_points", "phase", "finished", "diverged")
_ARRAYS = (
    "states",
    "commands",
    "controls",
    "load_factor",
    "reference_rates",
    "maneuver_rates",
    "pilot",
    "expert_label",
)


def concat_trajectories(parts: Sequence[Trajectory]) -> Trajectory:
    """The runs of ``parts`` (rollouts of the same pilot on the same sampling) as one
    trajectory, in order: arrays and the per-run metadata (:data:`PER_RUN_META`)
    concatenated; times, pilot names and the other metadata must agree (``ValueError``
    naming what differs)."""
    from pilotclone.sim.trajectory import Trajectory

    if not parts:
        raise ValueError("no trajectories to concatenate")
    first = parts[0]
    for p in parts[1:]:
        if not np.array_equal(p.time_s, first.time_s):
            raise ValueError("trajectories of different sample times cannot be concatenated")
        if p.pilot_names != first.pilot_names:
            raise ValueError(
                f"trajectories of different pilots cannot be concatenated: "
                f"{p.pilot_names} vs {first.pilot_names}"
            )
        other = {k for k in set(p.meta) | set(first.meta) if k not in PER_RUN_META}
        differ = sorted(k for k in other if p.meta.get(k) != first.meta.get(k))
        if differ:
            raise ValueError(f"trajectories whose metadata differ: {', '.join(differ)}")
    meta = dict(first.meta)
    for k in PER_RUN_META:
        if k in first.meta:
            meta[k] = [v for p in parts for v in p.meta[k]]
    arrays = {k: np.concatenate([getattr(p, k) for p in parts]) for k in _ARRAYS}
    return Trajectory(time_s=first.time_s, pilot_names=first.pilot_names, meta=meta, **arrays)


def policy_chunks(n_points: int, parallelism: int) -> list[list[int]]:
    """The chunks a policy evaluation of ``n_points`` cuts its points into: one per worker,
    none of fewer than :data:`MIN_POLICY_CHUNK` points (unless ``n_points`` is smaller)."""
    return split_chunks(n_points, min(parallelism, max(1, n_points // MIN_POLICY_CHUNK)))


def _evaluate_chunk(
    policy: PolicyCheckpoint | OnnxPolicy,
    aircraft: str,
    xcg: float,
    speeds_fps: Sequence[float],
    altitudes_ft: Sequence[float],
    points: list[int],
) -> tuple[Evaluation | None, Trajectory | None, Trajectory | None, list[dict[str, Any]]]:
    """Trim, fly and judge the trim points ``points`` (an executor's chunk): the evaluation
    and both trajectories (None when none of them trims) and the skipped points."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.evaluate.closed_loop import evaluate_pilot, reference_expert, trim_points
    from pilotclone.policy.loading import learned_pilot

    ac = get_aircraft(aircraft, xcg=xcg)
    trims, skipped = trim_points(
        ac, [speeds_fps[i] for i in points], [altitudes_ft[i] for i in points]
    )
    if not trims:
        return None, None, None, skipped
    ev, flown, expert = evaluate_pilot(
        learned_pilot(policy, ac),
        ac,
        trims,
        skipped=skipped,
        reference=reference_expert(policy, ac),
    )
    return ev, flown, expert, skipped


def evaluate_policy_on(
    executor: Executor,
    policy: PolicyCheckpoint | OnnxPolicy,
    speeds_fps: Sequence[float],
    altitudes_ft: Sequence[float],
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
) -> tuple[dict[str, Any], Trajectory, Trajectory]:
    """:func:`pilotclone.evaluate.closed_loop.evaluate_policy` (no disturbance) with the
    points in one chunk per worker of ``executor``: the report and both trajectories, the
    runs in the order of the points."""
    from pilotclone.evaluate.closed_loop import Evaluation

    if len(speeds_fps) != len(altitudes_ft) or not speeds_fps:
        raise ValueError("speeds_fps and altitudes_ft must be equal-length and non-empty")
    chunks = policy_chunks(len(speeds_fps), executor.parallelism)
    shared = (policy, aircraft, xcg, list(speeds_fps), list(altitudes_ft))
    parts = executor.map_chunks(_evaluate_chunk, chunks, shared=shared)
    skipped = [s for p in parts for s in p[3]]
    flown_parts = [p for p in parts if p[0] is not None]
    if not flown_parts:
        raise TrimError("no grid point could be trimmed: " + "; ".join(s["error"] for s in skipped))
    evs = [p[0] for p in flown_parts]
    ev = Evaluation(
        evs[0].pilot, evs[0].maneuver, tuple(r for e in evs for r in e.runs), tuple(skipped)
    )
    flown = concat_trajectories([p[1] for p in flown_parts])
    expert = concat_trajectories([p[2] for p in flown_parts])
    return ev.to_dict(), flown, expert
