"""Which inputs a learned pilot's commands depend on: input-gradient sensitivities along flights.

For windows taken from flown runs (the expert's demonstrations, or a Limit-DAgger round), the
gradient of each normalised command with respect to each min-max-scaled input of the window is
computed by automatic differentiation through the network that flies (encoder, prediction
branch, head; the mean of the members for an ensemble). Two figures per command and feature:

- ``window``: the mean over windows of ``sum over the window's samples |d command / d input|``,
  how much the command moves when that input moves by its whole training range at every
  sample of the window;
- ``newest``: the same for the newest sample alone (the state the command answers).

Units are normalised command per unit of scaled input, so features compare with each other and
commands with each other (throttle 0..1, the surfaces -1..1). This is how the copycat problem of
action histories shows: a pilot that sees its own past commands (``thesis18``, ``dcm24``) can
lower its imitation loss by copying the last command, and its largest sensitivities are then to
those inputs instead of to the body rates the expert flies by (the README, "Features: the
copycat problem").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from pilotclone.data.windows import Runs
from pilotclone.errors import PilotcloneError
from pilotclone.learn.bc import WindowSet
from pilotclone.policy.checkpoint import PolicyCheckpoint

#: The policy's outputs, in order (normalised: throttle 0..1, surfaces -1..1).
COMMANDS: tuple[str, ...] = ("throttle", "elevator", "aileron", "rudder")


class SensitivityError(PilotcloneError, ValueError):
    """Runs that cannot be read by the policy: other features, no samples, bad options."""


@dataclass(frozen=True)
class Sensitivity:
    """Sensitivities (commands x features) over ``windows`` windows of ``runs`` runs."""

    features: tuple[str, ...]
    window_sum: np.ndarray  # (4, F)
    newest: np.ndarray  # (4, F)
    windows: int
    runs: int
    feature_set: str

    def ranking(self, command: str, top: int | None = None) -> list[tuple[str, float, float]]:
        """``(feature, window, newest)`` for ``command``, largest window sensitivity first."""
        if command not in COMMANDS:
            raise SensitivityError(f"unknown command {command!r}; valid: {', '.join(COMMANDS)}")
        k = COMMANDS.index(command)
        order = np.argsort(-self.window_sum[k], kind="stable")[: top or None]
        return [
            (self.features[i], float(self.window_sum[k, i]), float(self.newest[k, i]))
            for i in order
        ]

    def rank_of(self, command: str, feature: str) -> int:
        """1-based rank of ``feature`` among ``command``'s inputs (by window sensitivity)."""
        names = [f for f, _, _ in self.ranking(command)]
        if feature not in names:
            raise SensitivityError(
                f"feature {feature!r} is not an input of this {self.feature_set} policy; "
                f"valid: {', '.join(self.features)}"
            )
        return names.index(feature) + 1

    def to_dict(self, top: int | None = None) -> dict[str, Any]:
        return {
            "feature_set": self.feature_set,
            "runs": self.runs,
            "windows": self.windows,
            "commands": {
                c: [{"feature": f, "window": w, "newest": n} for f, w, n in self.ranking(c, top)]
                for c in COMMANDS
            },
        }


def input_sensitivity(
    ckpt: PolicyCheckpoint,
    runs: Runs,
    *,
    samples: int = 2000,
    seed: int = 0,
    skip_s: float = 0.0,
    batch: int = 500,
) -> Sensitivity:
    """Sensitivities of the policy ``ckpt`` along ``runs`` (its feature set), over ``samples``
    windows drawn uniformly (with ``seed``) from the samples at ``t >= skip_s`` of every run
    (every one of them when fewer; only the runs' training samples, ``runs.mask``). The windows
    are built as training builds them (:class:`~pilotclone.learn.bc.WindowSet`)."""
    if runs.feature_set != ckpt.config.feature_set:
        raise SensitivityError(
            f"the runs have features {runs.feature_set!r}, the policy was trained on "
            f"{ckpt.config.feature_set!r}; read the runs with the policy's feature set"
        )
    if samples < 1 or batch < 1:
        raise SensitivityError(f"samples and batch must be >= 1, got {samples} and {batch}")
    n_runs, n_t, n_f = runs.features.shape
    keep = runs.mask & (runs.time_s[None, :] >= skip_s)
    if not keep.any():
        raise SensitivityError(f"no sample at t >= {skip_s} s in {n_runs} run(s) of {n_t} samples")
    # the windows exactly as training builds them (padded with each run's first sample)
    ws = WindowSet.build(replace(runs, mask=keep), ckpt.scaler, ckpt.config.window)
    idx = np.arange(len(ws))
    if idx.size > samples:
        idx = np.sort(np.random.default_rng(seed).choice(idx.size, size=samples, replace=False))
    run_idx = ws.starts.numpy()[idx] // (n_t + ckpt.config.window - 1)
    model = ckpt.build()
    win_sum = np.zeros((len(COMMANDS), n_f))
    newest = np.zeros((len(COMMANDS), n_f))
    with torch.enable_grad():
        for lo in range(0, idx.size, batch):
            x, _ = ws.batch(torch.from_numpy(idx[lo : lo + batch]))
            x = x.requires_grad_(True)
            y = model.act(x)
            for k in range(len(COMMANDS)):
                (g,) = torch.autograd.grad(y[:, k].sum(), x, retain_graph=k < len(COMMANDS) - 1)
                a = g.abs().numpy()
                win_sum[k] += a.sum(axis=1).sum(axis=0)
                newest[k] += a[:, -1].sum(axis=0)
    n = idx.size
    return Sensitivity(
        features=tuple(ckpt.features),
        window_sum=win_sum / n,
        newest=newest / n,
        windows=int(n),
        runs=int(np.unique(run_idx).size),
        feature_set=ckpt.config.feature_set,
    )
