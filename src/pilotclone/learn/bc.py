"""Behaviour cloning of the expert by the composite LSTM autoencoder.

Layout of a training run folder (``--out``)::

    OUT/config.json               the PolicyConfig and the data it was trained on
    OUT/checkpoints/last.pt       after every epoch (atomic), with optimiser and RNG state
    OUT/checkpoints/best.pt       the lowest validation loss so far (atomic); what flies

Both checkpoints are safetensors files with JSON metadata (``pilotclone.policy.checkpoint``):
reading them, resume included, never unpickles.
    OUT/metrics.jsonl             one line per epoch: losses, per-actuator MSE, seconds
    OUT/split.json                run ids of the train / validation / test split
    OUT/figures/mse_per_actuator.png

Loss = prediction MSE + ``recon_weight`` x reconstruction MSE (windows reversed), Adam,
early stopping on validation loss with ``patience`` epochs. Seeded; on CPU a resumed run ends
where an uninterrupted one ends.

Interruptions (``docs/reliability.md``): ``config.json`` is the last file written when a run
starts, and ``last.pt`` the last file of every epoch (after ``best.pt`` and the epoch's line
of ``metrics.jsonl``), so a run killed at any point resumes (``resume=True``) from its last
complete epoch, and one killed before its first epoch finished starts again from nothing,
with the same result as a run never interrupted. A folder that holds another run (another
config or data, a DAgger loop, a policy) is refused rather than mixed with.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pilotclone.aircraft.base import ControlLimits
from pilotclone.atomic import write_text_atomic
from pilotclone.data.demos import load_manifest
from pilotclone.data.features import feature_names, scaler_ranges
from pilotclone.data.files import content_hash
from pilotclone.data.windows import (
    ACTUATORS,
    MinMaxScaler,
    Runs,
    load_runs,
    padded,
    read_runs,
    split_runs,
    window_index,
)
from pilotclone.errors import PilotcloneError, differing_keys
from pilotclone.policy.checkpoint import (
    CheckpointError,
    PolicyCheckpoint,
    read_blob,
    save_checkpoint,
)
from pilotclone.policy.context import demos_context
from pilotclone.policy.model import CompositeLSTMAutoencoder, PolicyConfig, build_model


class TrainingError(PilotcloneError, ValueError):
    """Training cannot start or resume: names what is wrong."""


@dataclass
class WindowSet:
    """Windows of a set of runs without copying: the padded features (N_rows, F) as a tensor,
    window starts (N,), and targets (N, 4)."""

    data: torch.Tensor
    starts: torch.Tensor
    targets: torch.Tensor
    window: int
    #: per-target loss weights (N, 4), or None: every target weighs the same
    weights: torch.Tensor | None = None
    #: the round of each target's run (N,): -1 the demonstrations, 0.. the DAgger rounds
    rounds: torch.Tensor | None = None
    #: (chunk length, extended data, target of each row) of :meth:`_extended`, built once
    _ext_cache: tuple | None = field(default=None, init=False, repr=False)

    @classmethod
    def build(
        cls, runs: Runs, scaler: MinMaxScaler, window: int, config: PolicyConfig | None = None
    ) -> WindowSet:
        """The windows of ``runs``; with a ``config`` whose ``limit_weight`` is > 0 the
        elevator's target weighs ``1 + limit_weight`` where the window's newest sample flies
        above ``limit_weight_from_g`` (its ``an_g`` feature, unscaled)."""
        f = padded(scaler.transform(runs.features), window)
        data = torch.from_numpy(f.reshape(-1, f.shape[-1]).astype(np.float32))
        starts = torch.from_numpy(
            window_index(runs.n_runs, runs.features.shape[1], window, runs.mask)
        )
        targets = torch.from_numpy(runs.targets[runs.mask].astype(np.float32))
        weights = None
        if config is not None and config.limit_weight > 0:
            an = runs.features[..., feature_names(runs.feature_set).index("an_g")][runs.mask]
            w = np.ones((len(an), len(ACTUATORS)), dtype=np.float32)
            w[:, ACTUATORS.index("elevator")] += config.limit_weight * (
                an > config.limit_weight_from_g
            )
            weights = torch.from_numpy(w)
        t = runs.features.shape[1]
        rounds = torch.from_numpy(np.repeat(runs.rounds[:, None], t, axis=1)[runs.mask])
        return cls(data, starts, targets, window, weights, rounds.to(torch.int64))

    def __len__(self) -> int:
        return int(self.starts.numel())

    def batch(self, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rows = self.starts[idx][:, None] + torch.arange(self.window)[None, :]
        return self.data[rows], self.targets[idx]

    def weights_of(self, idx: torch.Tensor) -> torch.Tensor | None:
        return None if self.weights is None else self.weights[idx]

    def draw_weights(self, newest: float) -> torch.Tensor:
        """Each target's weight (N,) float64 when an epoch draws a budget of windows: the
        targets of the newest DAgger round ``newest``, every other 1."""
        w = torch.ones(len(self), dtype=torch.float64)
        if self.rounds is not None and len(self) and newest != 1.0:
            top = int(self.rounds.max())
            if top >= 0:
                w[self.rounds == top] = newest
        return w

    # --- chunks of consecutive windows (networks that share computation across windows) ---

    def _extended(self, length: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The data with ``length`` zero rows in front and ``length + window`` behind, and
        for every row of it the index of the target whose window starts there (-1: none)."""
        cached = self._ext_cache
        if cached is not None and cached[0] == length:
            return cached[1], cached[2]
        n, f = self.data.shape
        data = torch.zeros((n + 2 * length + self.window, f), dtype=self.data.dtype)
        data[length : length + n] = self.data
        tid = torch.full((data.shape[0],), -1, dtype=torch.int64)
        tid[self.starts + length] = torch.arange(len(self))
        self._ext_cache = (length, data, tid)
        return data, tid

    def chunk_batch(self, begins: torch.Tensor, length: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Rows (B, length + W - 1, F) of the chunks that begin at ``begins`` (B,), and the
        target index of each of their ``length`` windows (B, length), -1 where a window is
        no target (a sample outside the mask, a padding row, the next run's start)."""
        data, tid = self._extended(length)
        rows = begins[:, None] + length + torch.arange(length + self.window - 1)[None, :]
        return data[rows], tid[rows[:, :length]]


def _errors(
    model: CompositeLSTMAutoencoder, x: torch.Tensor, y: torch.Tensor, recon: bool = True
) -> tuple[torch.Tensor, torch.Tensor]:
    """The squared prediction errors (N, 4) and the reconstruction MSE (of the window
    reversed) of a batch; without ``recon`` the decoder is not run (its MSE is 0)."""
    if not recon:
        return (model.act(x) - y) ** 2, torch.zeros(())
    pred, rec = model(x)
    return (pred - y) ** 2, ((rec - torch.flip(x, dims=[1])) ** 2).mean()


class EmaWeights:
    """An exponential moving average of a model's floating-point weights, ``decay`` per
    optimiser step (Polyak averaging; an epoch's last steps then move the kept weights by a
    small share, so epochs flown one after another differ less)."""

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        self.decay = decay
        self._avg = {k: v.detach().clone() for k, v in model.state_dict().items()}
        self._copy = copy.deepcopy(model)

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        for k, v in model.state_dict().items():
            if v.dtype.is_floating_point:
                self._avg[k].mul_(self.decay).add_(v.detach(), alpha=1.0 - self.decay)
            else:
                self._avg[k].copy_(v)

    def model(self) -> torch.nn.Module:
        """A model holding the averaged weights (the same object each call)."""
        self._copy.load_state_dict(self._avg)
        self._copy.eval()
        return self._copy

    def state(self) -> dict[str, torch.Tensor]:
        return {k: v.clone() for k, v in self._avg.items()}

    def load(self, state: dict[str, torch.Tensor]) -> None:
        self._avg = {k: v.clone() for k, v in state.items()}


def shares_windows(model) -> bool:
    """Whether ``model`` computes many consecutive windows at once (``sequence``): it is
    then trained and evaluated on chunks of windows, not on windows one by one."""
    return hasattr(model, "sequence")


def batches(
    model, ws: WindowSet, cfg: PolicyConfig, gen: torch.Generator | None, size: int | None = None
):
    """The batches of one pass over ``ws``: ``(x, idx, tid)``. Windowed networks get windows
    x (B, W, F) with their target indices ``idx`` (B,) and ``tid`` None; networks that share
    windows get chunks x (B, chunk + W - 1, F), ``tid`` (B, chunk) (-1: no target) and
    ``idx`` None. Shuffled (and, for chunks, at a random phase) with ``gen``; in order
    without. ``size``: windows per batch (default ``cfg.batch_size``)."""
    size = size or cfg.batch_size
    budget = cfg.epoch_windows if gen is not None else None
    if shares_windows(model):
        length = cfg.chunk
        phase = 0 if gen is None else int(torch.randint(length, (1,), generator=gen))
        chunk_of = torch.div(ws.starts - phase + length, length, rounding_mode="floor")
        ids, inv = torch.unique(chunk_of, return_inverse=True)
        begins = ids * length + phase - length  # boundaries at phase + k * length
        if budget is not None:
            # chunks drawn by their targets' summed draw weight: about ``budget`` windows
            sums = torch.zeros(len(ids), dtype=torch.float64)
            sums.index_add_(0, inv, ws.draw_weights(cfg.newest_weight))
            n = min(len(ids), max(1, round(budget * len(ids) / len(ws))))
            begins = begins[torch.multinomial(sums, n, replacement=False, generator=gen)]
        elif gen is not None:
            begins = begins[torch.randperm(len(begins), generator=gen)]
        per = max(1, size // length)
        for s in range(0, len(begins), per):
            x, tid = ws.chunk_batch(begins[s : s + per], length)
            yield x, None, tid
        return
    if gen is None:
        order = torch.arange(len(ws))
    elif budget is not None:
        w = ws.draw_weights(cfg.newest_weight)
        order = torch.multinomial(w, min(budget, len(ws)), replacement=False, generator=gen)
    else:
        order = torch.randperm(len(ws), generator=gen)
    for s in range(0, len(order), size):
        idx = order[s : s + size]
        x, _ = ws.batch(idx)
        yield x, idx, None


def batch_errors(
    model,
    ws: WindowSet,
    x: torch.Tensor,
    idx: torch.Tensor | None,
    tid: torch.Tensor | None,
    recon: bool = True,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Squared prediction errors (N, 4) of a batch of :func:`batches`, its reconstruction
    MSE (0 for a network without a decoder, or without ``recon``: the decoder is then not
    run) and the N targets' indices."""
    if tid is None:
        sq, recon = _errors(model, x, ws.targets[idx], recon)
        return sq, recon, idx
    pred = model.sequence(x)
    m = tid >= 0
    idx = tid[m]
    return (pred[m] - ws.targets[idx]) ** 2, torch.zeros(()), idx


def batch_loss(model, ws: WindowSet, cfg: PolicyConfig, x, idx, tid):
    """The training loss of a batch (the per-actuator MSE, weighted by the targets' weights
    where the set has them, plus ``recon_weight`` x the reconstruction MSE), the unweighted
    per-actuator MSE and the number of targets."""
    sq, recon, idx = batch_errors(model, ws, x, idx, tid, cfg.recon_weight > 0)
    per_act = sq.mean(dim=0)
    weights = ws.weights_of(idx)
    fit = per_act if weights is None else (weights * sq).sum(dim=0) / weights.sum(dim=0)
    return fit.mean() + cfg.recon_weight * recon, per_act, len(idx)


def evaluate_windows(model: CompositeLSTMAutoencoder, ws: WindowSet, cfg: PolicyConfig) -> dict:
    """Mean losses over a window set (no gradients)."""
    model.eval()
    tot = torch.zeros(4, dtype=torch.float64)
    wsq = torch.zeros(4, dtype=torch.float64)
    wsum = torch.zeros(4, dtype=torch.float64)
    rec_tot, n = 0.0, 0
    with torch.no_grad():
        for x, idx, tid in batches(
            model, ws, cfg, None, size=8192 if shares_windows(model) else 2048
        ):
            sq, recon, idx = batch_errors(model, ws, x, idx, tid, cfg.recon_weight > 0)
            if len(idx) == 0:
                continue
            sq = sq.double()
            wt = ws.weights_of(idx)
            wt = torch.ones_like(sq) if wt is None else wt.double()
            tot += sq.sum(dim=0)
            wsq += (wt * sq).sum(dim=0)
            wsum += wt.sum(dim=0)
            rec_tot += float(recon) * len(idx)
            n += len(idx)
    per = (tot / n).tolist()
    # the loss is the training objective (weighted where the config weighs); "mse" is plain
    fit = (wsq / wsum).tolist()
    return {
        "loss": float(np.mean(fit)) + cfg.recon_weight * rec_tot / n,
        "mse": dict(zip(ACTUATORS, per)),
        "recon": rec_tot / n,
    }


@dataclass
class TrainResult:
    out: Path
    epochs: int
    best_epoch: int
    best_val_loss: float
    initial_val_loss: float
    test: dict
    excluded_failed: int
    seconds: float


def train(
    data_dir: str | Path,
    out: str | Path,
    config: PolicyConfig,
    limits: ControlLimits,
    *,
    rounds: Sequence[str | Path] = (),
    init: PolicyCheckpoint | None = None,
    resume: bool = False,
    stop_after_epochs: int | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
    score: Callable[[PolicyCheckpoint], float] | None = None,
    context: dict[str, Any] | None = None,
) -> TrainResult:
    """Train on the demonstrations in ``data_dir`` (plus aggregated DAgger ``rounds``: round
    files whose ``train_mask`` samples are targets); write the run folder ``out``.

    ``init`` warm-starts from a checkpoint: its weights and its scaler (the network then sees
    the features scaled as it learned them); its config must describe the same network.
    The split is by trim point: a demonstration and every round flown from the same point
    fall in the same split. ``stop_after_epochs`` ends the call after that many epochs of this
    call (the run can be resumed later); it is how tests interrupt a run.

    ``score`` (optional, higher is better) chooses ``best.pt`` instead of the validation loss:
    it is called with every epoch's checkpoint (the DAgger loop passes the pure learned
    pilot's closed-loop success on the training grid, because the validation MSE does not rank
    closed-loop flights); a tie goes to the lower validation loss. Early stopping still
    watches the validation loss.

    Every checkpoint saved records ``context``, the flight context the policy learns
    (default: the demonstrations' own, from their manifest:
    :func:`~pilotclone.policy.context.demos_context`), and its aircraft.
    """
    t_start = time.perf_counter()
    out = Path(out)
    feature_names(config.feature_set)
    if init is not None:
        _check_init(init, config)
    demos = load_runs(data_dir, config.feature_set, limits)
    check_window(config, demos.features.shape[1])
    if context is None:
        context = demos_context(load_manifest(data_dir)["spec"])
    excluded = 0
    if not config.include_failed:
        excluded = int((~demos.success).sum())
        demos = demos.subset(np.flatnonzero(demos.success))
    parts = [demos] + [
        read_runs(r, config.feature_set, limits, round_index=k) for k, r in enumerate(rounds)
    ]
    runs = Runs.concat(parts)
    groups = np.stack([runs.speeds_fps, runs.altitudes_ft], axis=1)
    tr, va, te = split_runs(runs.n_runs, seed=config.split_seed, groups=groups)
    train_runs, val_runs, test_runs = runs.subset(tr), runs.subset(va), runs.subset(te)
    if init is not None:
        scaler = init.scaler
    else:
        scaler = MinMaxScaler.fit(
            train_runs.features[train_runs.mask], fixed=scaler_ranges(config.feature_set)
        )
    w = config.window
    ws_tr = WindowSet.build(train_runs, scaler, w, config)
    ws_va = WindowSet.build(val_runs, scaler, w, config)
    ws_te = WindowSet.build(test_runs, scaler, w, config)
    data_hash = content_hash([Path(data_dir) / "demos" / "demos.parquet", *map(Path, rounds)])

    torch.manual_seed(config.seed)
    model = build_model(runs.features.shape[-1], config)
    if init is not None:
        model.load_state_dict(init.state_dict)
    # the exponential moving average of the weights (config.ema > 0): what is validated,
    # scored and saved; the optimiser steps the raw weights
    ema = EmaWeights(model, config.ema) if config.ema > 0 else None
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    gen = torch.Generator().manual_seed(config.seed)
    metrics_path = out / "metrics.jsonl"
    ckpt_dir = out / "checkpoints"
    epoch, best_val, best_epoch, bad_epochs = 0, float("inf"), 0, 0
    # closed-loop selection (``score``): the best score, its validation loss and epoch
    best_score: float | None = None
    best_score_val, best_score_epoch = None, 0
    initial_val = None
    started = _check_folder(out, config, data_hash, resume)
    if resume and started is not None and not (ckpt_dir / "last.pt").is_file():
        resume = False  # killed before its first epoch ended: start it again from nothing
    if resume:
        last = ckpt_dir / "last.pt"
        if not last.is_file():
            raise TrainingError(f"{out}: nothing to resume (no checkpoints/last.pt)")
        blob = read_blob(last)
        stored = _stored_config(blob["config"])
        if stored != config.to_dict():
            raise TrainingError(
                f"{out}: --resume with a different config ("
                + differing_keys(stored, config.to_dict())
                + "); resume with the run's own options or train into a new --out"
            )
        if started is None:
            raise TrainingError(f"{out}: checkpoints/last.pt without the run's config.json")
        if started.get("data_hash") != data_hash:
            raise TrainingError(
                f"{out}: --resume with other data than the run started with (content hash "
                f"{started.get('data_hash')}, now {data_hash}); train into a new --out"
            )
        split_now = {
            "train": _keys(train_runs),
            "validation": _keys(val_runs),
            "test": _keys(test_runs),
        }
        split_then = _read_json(out / "split.json")
        if any(split_then.get(k) != v for k, v in split_now.items()):
            raise TrainingError(f"{out}: --resume with another split than the run started with")
        model.load_state_dict(blob["state_dict"])
        opt.load_state_dict(blob["optimizer"])
        gen.set_state(blob["generator"])
        torch.set_rng_state(blob["torch_rng"])
        if ema is not None:
            ema.load(blob["ema"])
            model.load_state_dict(blob["raw"])
        st = blob["train_state"]
        epoch, best_val, best_epoch, bad_epochs = (
            st["epoch"],
            st["best_val"],
            st["best_epoch"],
            st["bad_epochs"],
        )
        initial_val = st["initial_val"]
        best_score = st.get("best_score")
        best_score_val = st.get("best_score_val")
        best_score_epoch = st.get("best_score_epoch", 0)
        lines = metrics_path.read_text().splitlines() if metrics_path.is_file() else []
        write_text_atomic(metrics_path, "".join(line + "\n" for line in lines[:epoch]))
    else:
        if (ckpt_dir / "last.pt").exists():
            raise TrainingError(
                f"{out}: already holds a training run; use --resume to continue it or choose "
                "another --out"
            )
        out.mkdir(parents=True, exist_ok=True)
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        # a best.pt here is this run's own, left by an attempt killed in its first epoch
        (ckpt_dir / "best.pt").unlink(missing_ok=True)
        write_text_atomic(metrics_path, "")
        split = {
            "train": _keys(train_runs),
            "validation": _keys(val_runs),
            "test": _keys(test_runs),
            "excluded_failed": excluded,
        }
        write_text_atomic(out / "split.json", json.dumps(split, indent=1))
        write_text_atomic(
            out / "config.json",
            json.dumps(
                {
                    "config": config.to_dict(),
                    "data": str(data_dir),
                    "rounds": [str(r) for r in rounds],
                    "data_hash": data_hash,
                    "init": None if init is None else init.training,
                    "features": list(feature_names(config.feature_set)),
                },
                indent=1,
            ),
        )
        initial_val = evaluate_windows(model, ws_va, config)["loss"]

    training_meta = {
        "data": str(data_dir),
        "rounds": [str(r) for r in rounds],
        "n_train_windows": len(ws_tr),
        "excluded_failed": excluded,
        "n_train_runs": train_runs.n_runs,
        "n_val_runs": val_runs.n_runs,
        "n_test_runs": test_runs.n_runs,
    }
    history = metrics_path.read_text()
    done_this_call = 0
    while epoch < config.max_epochs and bad_epochs < config.patience:
        if stop_after_epochs is not None and done_this_call >= stop_after_epochs:
            break
        t0 = time.perf_counter()
        model.train()
        tot = torch.zeros(4, dtype=torch.float64)
        n = 0
        for x, idx, tid in batches(model, ws_tr, config, gen):
            loss, per_act, k = batch_loss(model, ws_tr, config, x, idx, tid)
            if k == 0:
                continue
            opt.zero_grad()
            loss.backward()
            opt.step()
            if ema is not None:
                ema.update(model)
            tot += per_act.detach().double() * k
            n += k
        epoch += 1
        done_this_call += 1
        flying = model if ema is None else ema.model()
        val = evaluate_windows(flying, ws_va, config)
        improved = val["loss"] < best_val
        if improved:
            best_val, best_epoch, bad_epochs = val["loss"], epoch, 0
        else:
            bad_epochs += 1
        rec = {
            "epoch": epoch,
            "train_mse": dict(zip(ACTUATORS, (tot / n).tolist())),
            "val_loss": val["loss"],
            "val_mse": val["mse"],
            "val_recon": val["recon"],
            "seconds": time.perf_counter() - t0,
        }
        rec["train_loss"] = float(np.mean(list(rec["train_mse"].values())))
        ck = PolicyCheckpoint(
            config,
            feature_names(config.feature_set),
            scaler,
            {k: v.clone() for k, v in flying.state_dict().items()},
            aircraft=str(context["aircraft"]),
            training={**training_meta, "epoch": epoch},
            context=dict(context),
        )
        if score is not None:
            rec["score"] = float(score(ck))
            keep = (
                best_score is None
                or rec["score"] > best_score
                or (rec["score"] == best_score and val["loss"] < best_score_val)
            )
            if keep and np.isfinite(val["loss"]):
                best_score, best_score_val, best_score_epoch = rec["score"], val["loss"], epoch
                save_checkpoint(ck, ckpt_dir / "best.pt", {"best_epoch": epoch})
        elif improved:
            save_checkpoint(ck, ckpt_dir / "best.pt", {"best_epoch": epoch})
        # the epoch's metrics line before last.pt, which commits the epoch: a run killed in
        # between resumes from the epoch before and drops the line (metrics[:epoch])
        history += json.dumps(rec) + "\n"
        write_text_atomic(metrics_path, history)
        state = {
            "epoch": epoch,
            "best_val": best_val,
            "best_epoch": best_epoch,
            "bad_epochs": bad_epochs,
            "initial_val": initial_val,
            "best_score": best_score,
            "best_score_val": best_score_val,
            "best_score_epoch": best_score_epoch,
        }
        save_checkpoint(
            ck,
            ckpt_dir / "last.pt",
            {
                "optimizer": opt.state_dict(),
                "generator": gen.get_state(),
                "torch_rng": torch.get_rng_state(),
                # with averaging the file's weights are the average: the raw ones go along
                **(
                    {}
                    if ema is None
                    else {
                        "ema": ema.state(),
                        "raw": {k: v.clone() for k, v in model.state_dict().items()},
                    }
                ),
                "train_state": state,
            },
        )
        if progress:
            progress(epoch, config.max_epochs, rec)

    if not (ckpt_dir / "best.pt").is_file():
        raise TrainingError(
            f"{out}: the validation loss never became finite in {epoch} epochs, so no "
            "checkpoint was kept; the data or the learning rate make the training diverge"
        )
    if score is not None:
        best_epoch = best_score_epoch
    best = read_blob(ckpt_dir / "best.pt")
    model.load_state_dict(best["state_dict"])
    test = evaluate_windows(model, ws_te, config)
    write_text_atomic(
        out / "test_metrics.json",
        json.dumps(
            {"best_epoch": best_epoch, "test_runs": test_runs.run_ids.tolist(), **test}, indent=1
        ),
    )
    return TrainResult(
        out,
        epoch,
        best_epoch,
        best_val,
        float(initial_val),
        test,
        excluded,
        time.perf_counter() - t_start,
    )


def check_window(config: PolicyConfig, n_samples: int) -> None:
    """A window no longer than the runs (``n_samples`` each), or the error naming both."""
    if config.window > n_samples:
        raise TrainingError(
            f"window {config.window} samples is longer than the runs ({n_samples} samples); "
            f"valid: 1..{n_samples}"
        )


def _keys(runs: Runs) -> list[list[int]]:
    """``[round, run_id]`` of each run (round -1: the demonstrations)."""
    return [list(k) for k in runs.keys]


def _stored_config(stored: Any) -> Any:
    """A run's recorded config with the keys it lacks at their defaults (a key a run folder
    lacks was written before the key existed, and meant its default)."""
    return {**PolicyConfig().to_dict(), **stored} if isinstance(stored, dict) else stored


def _check_init(init: PolicyCheckpoint, config: PolicyConfig) -> None:
    """A warm start needs the same network and features."""
    if init.members != 1:
        raise TrainingError(
            f"cannot warm-start from an ensemble of {init.members} networks: training "
            "continues one network; warm-start from one of its members"
        )
    a, b = init.config.to_dict(), config.to_dict()
    keys = (
        "network",
        "feature_set",
        "window",
        "hidden",
        "encoder_layers",
        "pred_hidden",
        "pred_layers",
    )
    diff = {k: (a.get(k), b.get(k)) for k in keys if a.get(k) != b.get(k)}
    if diff:
        raise TrainingError(
            "cannot warm-start: the checkpoint's network differs from the config "
            + ", ".join(f"{k} {x!r} vs {y!r}" for k, (x, y) in diff.items())
        )


def read_metrics(out: str | Path) -> list[dict[str, Any]]:
    p = Path(out) / "metrics.jsonl"
    if not p.is_file():
        raise CheckpointError(f"{out}: no metrics.jsonl")
    rows = []
    for n, line in enumerate(p.read_text().splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise CheckpointError(f"{p}: line {n} is not a JSON record ({e})") from None
    return rows


def _read_json(path: Path) -> dict[str, Any]:
    """A run-folder JSON file, or a :class:`TrainingError` naming it and what is wrong."""
    try:
        d = json.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise TrainingError(f"{path}: missing from the training run folder") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TrainingError(f"{path}: damaged, not valid JSON ({e})") from None
    if not isinstance(d, dict):
        raise TrainingError(f"{path}: damaged, not a JSON object")
    return d


def _check_folder(
    out: Path, config: PolicyConfig, data_hash: str, resume: bool
) -> dict[str, Any] | None:
    """What ``out`` holds, before anything is written: the run's ``config.json`` if it
    started there, None if it is new. A folder of something else is refused: a DAgger loop
    (``dagger.json``), a policy without a run (``checkpoints/best.pt``, no ``config.json``),
    and a run of another config or data (unless there is a ``last.pt`` to resume from: the
    resume checks it in detail)."""
    if (out / "dagger.json").is_file():
        raise TrainingError(
            f"{out}: holds a DAgger loop (dagger.json), not a training run; choose another --out"
        )
    if not (out / "config.json").is_file():
        if (out / "checkpoints" / "best.pt").is_file():
            raise TrainingError(
                f"{out}: holds checkpoints/best.pt but no config.json: not a training run "
                "folder of this pilotclone; choose another --out"
            )
        return None
    started = _read_json(out / "config.json")
    stored = _stored_config(started.get("config"))
    same = stored == config.to_dict() and started.get("data_hash") == data_hash
    if not same and not (resume and (out / "checkpoints" / "last.pt").is_file()):
        what = "config" if stored != config.to_dict() else "data"
        raise TrainingError(
            f"{out}: holds a training run of another {what} (config.json: "
            f"{started.get('config')}, data {started.get('data')}); choose another --out, or "
            f"delete {out} to start over"
        )
    return started
