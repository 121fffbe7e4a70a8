"""Several learned pilots flown as one: the mean of their normalised commands.

``pilotclone ensemble A B C --out ens.pt`` writes one policy checkpoint that holds the networks
of A, B and C (``members`` 3, weights ``members.I.NAME``; ``pilotclone.policy.checkpoint``).
Everything that flies a checkpoint flies it unchanged — ``evaluate``, ``fly``, ``serve``,
``export`` (one ONNX graph, the mean inside it) — because the ensemble is a single model whose
``act`` is the members' mean (:class:`~pilotclone.policy.model.PolicyEnsemble`): the rolling
window, the features and the scaling are shared, so a control step costs one feature
computation and N forward passes.

The members must agree on everything but their weights: feature set and feature list,
window, network sizes, the min-max scaling (bit for bit: the mean is taken in normalised
command units, each member having seen the same scaled inputs), the aircraft and the flight
context (``pilotclone.policy.context``). A member that records no context (a file written
before contexts were) is combined with a ``FlightContextWarning``, and the ensemble records
the context of the members that do. Networks trained on the same demonstrations with the
same split (independent DAgger loops of different seeds: the split is seeded by
``split_seed``, not by ``seed``) agree; anything else is refused, naming the first
difference. An ensemble cannot be a member (combine its members), be warm-started or be
transferred (both continue one network).

Why: independently trained networks err differently, and their mean cancels part of each
one's error; on the Split-S the margin is small (the verdict's 9 g is 0.5 g above the expert's
8.5-g protection) and the single Limit-DAgger pilots fail mostly there (README, "The learned
pilot flies"). The members' provenance (file, its sha256, seed) is recorded in the
checkpoint's ``training["ensemble"]``.

**Snapshot ensembles** (``pilotclone ensemble LOOP --iterations``): a DAgger loop folder
contributes the policy of every iteration it completed (``iter-1`` ... ``iter-N``, each its
retraining's kept epoch), not only the one the loop kept (:func:`loop_iterations`). The
iterations of one loop err differently too (each retraining moves the network by a learning
rate's worth), and their mean needs no second loop: on ``jsbsim:f16:surface`` the three
iterations of each of three DAgger loops fly 72/72 held-out runs as one, where alone they fly
53-72 (docs/transfer.md, "DAgger after the limit loop").
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pilotclone.data.files import content_hash
from pilotclone.errors import PilotcloneError
from pilotclone.policy.checkpoint import (
    PolicyCheckpoint,
    checkpoint_file,
    load_checkpoint,
    save_checkpoint,
)
from pilotclone.policy.context import FlightContextWarning, context_differences

#: PolicyConfig fields that shape the network or its inputs: members must agree on them
SHAPE_KEYS = ("feature_set", "window", "hidden", "encoder_layers", "pred_hidden", "pred_layers")
MAX_MEMBERS = 32


class EnsembleError(PilotcloneError, ValueError):
    """Policies that cannot be flown as one: names the member and what differs."""


def combine(
    members: Sequence[PolicyCheckpoint], names: Sequence[str] | None = None
) -> PolicyCheckpoint:
    """One checkpoint flying the mean of ``members`` (2..32 single networks that agree on
    features, window, sizes, scaling, aircraft and context). ``names`` label the members in
    errors (default ``member 1``, ...)."""
    names = list(names) if names is not None else [f"member {i + 1}" for i in range(len(members))]
    if len(names) != len(members):
        raise ValueError("one name per member")
    if not 2 <= len(members) <= MAX_MEMBERS:
        raise EnsembleError(f"an ensemble needs 2 to {MAX_MEMBERS} policies, got {len(members)}")
    first, n0 = members[0], names[0]
    for ck, name in zip(members, names, strict=True):
        if ck.members != 1:
            raise EnsembleError(
                f"{name}: already an ensemble of {ck.members} networks; combine its members"
            )
    for ck, name in zip(members[1:], names[1:], strict=True):
        a, b = first.config.to_dict(), ck.config.to_dict()
        diff = [f"{k} {a[k]!r} vs {b[k]!r}" for k in SHAPE_KEYS if a[k] != b[k]]
        if diff:
            raise EnsembleError(f"{name}: another network than {n0}: " + ", ".join(diff))
        if tuple(ck.features) != tuple(first.features):
            raise EnsembleError(f"{name}: other features than {n0}")
        for part in ("low", "high"):
            x, y = getattr(first.scaler, part), getattr(ck.scaler, part)
            if not np.array_equal(x, y):
                i = int(np.flatnonzero(x != y)[0])
                raise EnsembleError(
                    f"{name}: scaled otherwise than {n0}: feature {ck.features[i]!r} {part} "
                    f"{y[i]!r} vs {x[i]!r} (members must be trained on the same data and "
                    "split; a warm start keeps its policy's scaling)"
                )
        if ck.aircraft != first.aircraft:
            raise EnsembleError(
                f"{name}: trained on aircraft {ck.aircraft!r}, {n0} on {first.aircraft!r}"
            )
    recorded = [(ck.context, name) for ck, name in zip(members, names, strict=True) if ck.context]
    context: dict[str, Any] = dict(recorded[0][0]) if recorded else {}
    for ctx, name in recorded[1:]:
        ref, ref_name = recorded[0]
        diffs = context_differences(ref, ctx)
        if diffs or set(ref) != set(ctx):
            raise EnsembleError(
                f"{name}: another flight context than {ref_name}: "
                + (", ".join(diffs) or f"keys {sorted(ctx)} vs {sorted(ref)}")
            )
    for ck, name in zip(members, names, strict=True):
        if recorded and not ck.context:
            warnings.warn(
                f"{name}: records no flight context (written before pilotclone recorded "
                f"one); the ensemble records {recorded[0][1]}'s",
                FlightContextWarning,
                stacklevel=2,
            )
    state = {
        f"members.{i}.{k}": v for i, ck in enumerate(members) for k, v in ck.state_dict.items()
    }
    return PolicyCheckpoint(
        config=first.config,
        features=first.features,
        scaler=first.scaler,
        state_dict=state,
        aircraft=first.aircraft,
        training={},
        context=context,
        members=len(members),
    )


def loop_iterations(loop: str | Path) -> list[Path]:
    """The policies of every iteration the DAgger loop in ``loop`` completed, in order: the
    ``iter-K/train/checkpoints/best.pt`` of each row K >= 1 of its ``summary.json`` (an
    iteration is complete once its row is written). A clear error for a folder that is not a
    DAgger loop, a loop with no complete iteration, or a listed iteration without its file."""
    loop = Path(loop)
    if not (loop / "dagger.json").is_file():
        raise EnsembleError(
            f"{loop}: not a DAgger loop folder (no dagger.json); --iterations takes the folders "
            "`pilotclone dagger --out` wrote"
        )
    try:
        rows = json.loads((loop / "summary.json").read_text())
        its = sorted({int(r["iteration"]) for r in rows if int(r["iteration"]) >= 1})
    except FileNotFoundError:
        its = []
    except (OSError, ValueError, TypeError, KeyError) as e:
        raise EnsembleError(f"{loop}/summary.json: unreadable ({e})") from e
    if not its:
        raise EnsembleError(f"{loop}: a DAgger loop with no complete iteration")
    files = [loop / f"iter-{k}" / "train" / "checkpoints" / "best.pt" for k in its]
    for k, f in zip(its, files, strict=True):
        if not f.is_file():
            raise EnsembleError(
                f"{loop}: iteration {k} is listed in summary.json but {f} is missing"
            )
    return files


def write_ensemble(
    policies: Sequence[str | Path], out: str | Path, *, iterations: bool = False
) -> PolicyCheckpoint:
    """Combine the checkpoints (files or training/DAgger run folders) ``policies`` into one
    checkpoint at ``out`` (written atomically; an existing file is replaced only once the new
    one is complete). With ``iterations`` every DAgger loop folder among them contributes all
    its iterations' policies (:func:`loop_iterations`), a snapshot ensemble. Returns the
    ensemble."""
    out = Path(out)
    if iterations:
        loops = {str(p) for p in policies if (Path(p) / "dagger.json").is_file()}
        if not loops:
            raise EnsembleError(
                "--iterations needs at least one DAgger loop folder among the policies"
            )
        policies = [f for p in policies for f in (loop_iterations(p) if str(p) in loops else [p])]
    if out.suffix.lower() == ".onnx":
        raise EnsembleError(f"{out}: an ensemble is written as a checkpoint; export it after")
    files = [checkpoint_file(p) for p in policies]
    resolved = [f.resolve() for f in files]
    if out.resolve() in resolved:
        raise EnsembleError(f"{out}: is one of the members; write the ensemble elsewhere")
    dup = sorted({str(f) for f in resolved if resolved.count(f) > 1})
    if dup:
        raise EnsembleError(f"the same policy given twice: {dup}")
    members = [load_checkpoint(f) for f in files]
    ens = combine(members, [str(p) for p in policies])
    ens.training = {
        "ensemble": {
            "members": [
                {"source": str(f), "sha256": content_hash([f]), "seed": ck.config.seed}
                for f, ck in zip(files, members, strict=True)
            ]
        }
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(ens, out)
    return ens


def describe(ckpt: PolicyCheckpoint) -> dict[str, Any]:
    """What an ensemble checkpoint holds, for printing."""
    info = ckpt.training.get("ensemble", {}) if isinstance(ckpt.training, dict) else {}
    return {
        "members": ckpt.members,
        "feature_set": ckpt.config.feature_set,
        "window": ckpt.config.window,
        "aircraft": ckpt.aircraft,
        "sources": info.get("members", []),
    }
