"""Transfer of a learned pilot to another aircraft with a few demonstrations (thesis ch. 4).

The target's expert (the NDI expert where the target has equations of motion, else the INDI
expert, which needs none) flies a few Split-S demonstrations on the target
(:func:`spread_points`: cell centres of the training envelope, or given trim points), and the
source policy is fine-tuned on them with everything but the prediction branch's last LSTM
layer and the dense head frozen (``CompositeLSTMAutoencoder.trainable_for_transfer``), Adam at
the thesis' 1e-5, a constant rate, a fixed number of epochs, the last epoch kept.

Variants (:data:`VARIANTS`), all trained on the same target demonstrations and evaluated alike
(closed loop on the target, by the Split-S verdict, against the target expert's own flights):

* ``a`` transfer: the source weights, only the last prediction LSTM and the head open;
* ``b`` the same network from scratch on the target data (behaviour cloning's Adam 1e-3);
* ``c`` the source policy unchanged (its context relabelled to the target);
* ``d`` full fine-tuning: the source weights, every parameter open, at the transfer rate;
* ``e`` ``a`` followed by one Limit-DAgger round on the target: the transferred pilot flies
  the training grid's points through the gate (:func:`pilotclone.learn.dagger.fly_round`
  with the target's expert, critical limit ``dagger_limit_dps``), the expert's corrective
  labels are aggregated (:class:`~pilotclone.learn.dagger.CriticalData`) and ``a`` is
  fine-tuned again, the same way, on the demonstrations plus that round (its labels are
  counted as target data);
* ``f`` ``a`` followed by the Limit-DAgger loop itself on the target
  (:func:`pilotclone.learn.dagger.run_dagger` with the target aircraft and the target
  demonstrations, ``loop_iterations`` iterations on ``dagger_grid``): every layer retrained,
  warm-started from ``a`` at its rate, the epoch of each retraining and the final iteration
  chosen by closed-loop success on ``dagger_grid`` (never a held-out grid). Its target
  samples are the demonstrations plus the expert labels of the rounds the final policy was
  trained on. Measured on ``jsbsim:f16:surface`` (docs/transfer.md) it is the best variant:
  e fine-tunes two layers on one round and loses what ``a`` had, f adds 7-17 held-out runs.

Input scaling (``scaling``): ``keep`` (the default) keeps the source's min-max scaler, the one
the frozen encoder learned with; ``refit`` fits it on the target demonstrations (what ``b``
must do). Measured on ``jsbsim:f16:surface`` (docs/transfer.md) neither is better. The
outputs are always normalised by the flying aircraft's control limits (the runtime's rule,
``PolicyPilot.for_aircraft``), so the output scaling follows the target by construction.

Because the frozen layers see the same windows every epoch and have no dropout, the transfer
variant computes their output once and trains the open layers on it: the same gradients as
training through the frozen network (the frozen reconstruction loss is a constant), at a
fraction of the cost. The last LSTM cell runs one step from a zero state, so its recurrent
weights ``weight_hh`` multiply zeros and get no gradient: of the open tensors they alone stay
as they were (``OPEN_WITHOUT_GRADIENT``).

On disk (``OUT``)::

    OUT/transfer.json                the request, written first
    OUT/target/demos/                the target demonstrations (a demonstration dataset)
    OUT/variant-X/checkpoints/best.pt  each variant's policy (flight context: the target)
    OUT/variant-X/metrics.jsonl      one line per epoch (prediction MSE per actuator, seconds)
    OUT/variant-X/evaluation.json    closed loop on the target's grids (``evaluate --save``'s
                                     format: ``grids``, ``aircraft``, ``policy``)
    OUT/variant-f/start.pt, loop/    variant f: the loop's starting policy (a) and the loop
                                     (``pilotclone dagger``'s folder: rounds, iterations)
    OUT/checkpoints/best.pt          the transferred pilot (variant a)
    OUT/comparison.json, comparison.md   the table of the variants
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from pilotclone.atomic import atomic_path, write_text_atomic
from pilotclone.data.features import feature_names, scaler_ranges
from pilotclone.data.files import json_default
from pilotclone.data.windows import ACTUATORS, MinMaxScaler, Runs, load_runs
from pilotclone.errors import PilotcloneError, UnknownNameError
from pilotclone.learn.bc import WindowSet, batch_loss, batches, shares_windows
from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint, save_checkpoint
from pilotclone.policy.context import check_flight_context, context_of, flight_context
from pilotclone.policy.model import CompositeLSTMAutoencoder, build_model

if TYPE_CHECKING:
    from pilotclone.aircraft.base import Aircraft, TrimPoint
    from pilotclone.sim.trajectory import Trajectory

#: the comparison's variants (module docstring)
VARIANTS: dict[str, str] = {
    "a": "transfer (last layer + head: lstm-ae's prediction LSTM, tcn's block)",
    "b": "same network from scratch",
    "c": "source policy unchanged",
    "d": "full fine-tuning",
    "e": "transfer + 1 Limit-DAgger round",
    "f": "transfer + the Limit-DAgger loop",
}
SCALINGS = ("refit", "keep")
#: the thesis' fine-tuning learning rate (ch. 4)
THESIS_TRANSFER_LR = 1e-5
#: open tensors that get no gradient: the one-step cell's recurrent weights multiply h = 0
OPEN_WITHOUT_GRADIENT = ("weight_hh",)


class TransferError(PilotcloneError, ValueError):
    """A transfer that cannot be done as asked (a target of another control layout, ...)."""


@dataclass(frozen=True)
class TransferConfig:
    """What :func:`run_transfer` does (validated on construction)."""

    target: str = "jsbsim:f16:surface"
    n_demos: int = 4
    #: trim points (speed ft/s, altitude ft) of the demonstrations; None: :func:`spread_points`
    points: tuple[tuple[float, float], ...] | None = None
    #: the target's expert; None: ``ndi`` where the target has equations, else ``indi``, at
    #: the load-factor limit of the policy's own expert (:func:`target_expert`)
    expert: str | None = None
    scaling: str = "keep"
    lr: float = THESIS_TRANSFER_LR
    epochs: int = 200
    #: from scratch (variant b): behaviour cloning's rate and epochs
    scratch_lr: float = 1e-3
    scratch_epochs: int = 40
    #: full fine-tuning (variant d): epochs at ``lr`` (each costs a full backward pass)
    full_epochs: int = 20
    batch_size: int = 256
    seed: int = 0
    variants: tuple[str, ...] = ("a", "b", "c", "d")
    eval_grids: tuple[str, ...] = ("thesis56", "heldout72")
    #: evaluate every k-th point of each grid (1: all)
    eval_every: int = 1
    xcg: float = 0.35
    #: variant e's gate: the critical rate-tracking limit (deg/s; the native F-16's, README)
    dagger_limit_dps: float = 26.0
    #: variant e's round flies these trim points (the training grid; never a held-out one,
    #: whose labels would then be trained on)
    dagger_grid: str = "thesis56"
    #: variant f: the loop's iterations and each retraining's epochs (the loop's defaults)
    loop_iterations: int = 1
    loop_epochs: int = 10
    #: variant f: each retraining's learning rate (None: variant a's, ``lr``). Measured
    #: (docs/transfer.md): on JSBSim's F-16 1e-5 is better over one or two iterations and
    #: 1e-3 about equal after four to six; the A4 flies only at 1e-3 (three or four iterations)
    loop_lr: float | None = None

    def __post_init__(self) -> None:
        if self.points is None and not (isinstance(self.n_demos, int) and self.n_demos >= 1):
            raise TransferError(f"--demos must be an integer >= 1, got {self.n_demos!r}")
        for name in ("epochs", "scratch_epochs", "full_epochs", "batch_size", "eval_every",
                     "loop_iterations", "loop_epochs"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise TransferError(f"{name} must be an integer >= 1, got {v!r}")
        if not (self.lr > 0 and self.scratch_lr > 0):
            raise TransferError(f"learning rates must be > 0, got {self.lr}, {self.scratch_lr}")
        if self.loop_lr is not None and not 0.0 < self.loop_lr < float("inf"):
            raise TransferError(f"loop_lr must be a finite number > 0, got {self.loop_lr}")
        if self.scaling not in SCALINGS:
            raise UnknownNameError("scaling", self.scaling, SCALINGS)
        bad = [v for v in self.variants if v not in VARIANTS]
        if bad or not self.variants:
            raise UnknownNameError("variant", ",".join(bad) or "(none)", tuple(VARIANTS))
        loops = [v for v in ("e", "f") if v in self.variants]
        if loops and self.dagger_grid.startswith(("heldout", "random")):
            raise TransferError(
                f"variant {loops[0]}'s Limit-DAgger round would fly the held-out grid "
                f"{self.dagger_grid!r} and train on its expert labels; give a training grid "
                "(thesis56, thesis147 or SPEEDS@ALTITUDES)"
            )
        if loops:
            from pilotclone.sim.grids import spec_points

            spec_points(self.dagger_grid)  # an unknown grid names the valid ones, before work
        if self.expert is not None:
            from pilotclone.sim.experts import check_expert

            object.__setattr__(self, "expert", check_expert(self.expert))

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


# --- choices -----------------------------------------------------------------------------


def spread_points(
    n: int, speeds: tuple[float, float] = (600.0, 900.0), alts: tuple[float, float] = (10_000.0,
    20_000.0)
) -> list[tuple[float, float]]:  # fmt: skip
    """``n`` trim points spread over the envelope ``speeds`` x ``alts`` (default: that of
    ``thesis56``): the centres of a ``k x m`` grid of equal cells, ``k = ceil(sqrt(n))``,
    ``m = ceil(n / k)``, taken speed-major in serpentine order (4: the quartiles of each
    range, 675/825 ft/s x 12,500/17,500 ft; 1: the centre)."""
    if n < 1:
        raise TransferError(f"need at least one demonstration, got {n}")
    k = math.ceil(math.sqrt(n))
    m = math.ceil(n / k)
    sp = [speeds[0] + (speeds[1] - speeds[0]) * (i + 0.5) / k for i in range(k)]
    al = [alts[0] + (alts[1] - alts[0]) * (j + 0.5) / m for j in range(m)]
    out = []
    for i, s in enumerate(sp):
        for a in al if i % 2 == 0 else al[::-1]:
            out.append((s, a))
    return out[:n]


def parse_points(text: str) -> tuple[tuple[float, float], ...]:
    """``SPEED@ALT,SPEED@ALT,...`` (ft/s, ft) as trim points; a malformed entry is named."""
    pts = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        try:
            s, a = item.split("@")
            pts.append((float(s), float(a)))
        except ValueError:
            raise TransferError(
                f"--points: {item!r} is not SPEED@ALTITUDE (e.g. 675@12500,825@17500)"
            ) from None
    if not pts:
        raise TransferError("--points: no trim point given (e.g. 675@12500,825@17500)")
    return tuple(pts)


def _expert_words(expert: str) -> str:
    """``NDI``, ``INDI``, ``INDI (max-g=8)``: the expert ``expert`` named in a message."""
    kind, _, opts = expert.partition(":")
    return kind.upper() + (f" ({opts})" if opts else "")


def target_expert(aircraft: Aircraft, expert: str | None = None, source: str | None = None) -> str:
    """The target's expert: ``expert`` if given, else NDI where the aircraft offers its
    equations of motion, INDI where it does not, at the load-factor limit of the expert the
    policy learned from (``source``, its flight context's expert: a pilot trained on
    ``ndi:max-g=8`` transfers to ``indi:max-g=8``, the margin it learned to fly with)."""
    from pilotclone.errors import UnknownNameError
    from pilotclone.evaluate.closed_loop import default_expert
    from pilotclone.sim.experts import ExpertSpec, parse_expert

    if expert is not None:
        return expert
    max_g = None
    if source:
        try:
            max_g = parse_expert(source).max_g
        except (UnknownNameError, ValueError):  # a context written by another version
            max_g = None
    return ExpertSpec(default_expert(aircraft), max_g).name


def check_controls(ckpt: PolicyCheckpoint, aircraft: Aircraft) -> None:
    """Refuse a target whose controls are not the policy's four (throttle, elevator, aileron,
    rudder), naming both."""
    names = tuple(aircraft.control_names)
    if names != ACTUATORS:
        raise TransferError(
            f"the policy commands {len(ACTUATORS)} controls ({', '.join(ACTUATORS)}); target "
            f"{aircraft.name!r} has {len(names)} ({', '.join(names)}): a transfer keeps the "
            "network's output layer, so the target must take the same controls"
        )


# --- fine-tuning -------------------------------------------------------------------------


@dataclass
class FineTuneResult:
    """A fine-tuned checkpoint and how it was trained."""

    checkpoint: PolicyCheckpoint
    metrics: list[dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0
    trainable: list[str] = field(default_factory=list)


def _prefix_outputs(model: CompositeLSTMAutoencoder, ws: WindowSet, chunk: int = 1024):
    """The frozen layers' output for every window: the input of the last prediction cell."""
    outs = []
    with torch.no_grad():
        for s in range(0, len(ws), chunk):
            x, _ = ws.batch(torch.arange(s, min(s + chunk, len(ws))))
            y = model.encode(x)
            for cell in model.predictor[:-1]:
                y, _ = cell(y)
            outs.append(y)
    return torch.cat(outs)


def _open_head(model: CompositeLSTMAutoencoder, h: torch.Tensor) -> torch.Tensor:
    """The open layers on the frozen output ``h``: as ``predict_from`` after the frozen cells."""
    y, _ = model.predictor[-1](h)
    raw = model.head(y)
    return torch.cat([torch.sigmoid(raw[:, :1]), torch.tanh(raw[:, 1:])], dim=1)


def _fine_tune_batches(model, ws: WindowSet, cfg, gen: torch.Generator, h_all):
    """``(loss, per-actuator MSE, windows)`` of each batch of one epoch: on the frozen
    layers' outputs ``h_all`` where given (the autoencoder's transfer), else on the
    network's own batches (:func:`~pilotclone.learn.bc.batches`)."""
    if h_all is not None:
        perm = torch.randperm(len(ws), generator=gen)
        for s in range(0, len(perm), cfg.batch_size):
            idx = perm[s : s + cfg.batch_size]
            per_act = ((_open_head(model, h_all[idx]) - ws.targets[idx]) ** 2).mean(dim=0)
            yield per_act.mean(), per_act, len(idx)
        return
    for x, idx, tid in batches(model, ws, cfg, gen):
        loss, per_act, k = batch_loss(model, ws, cfg, x, idx, tid)
        if k:
            yield loss, per_act, k


def fine_tune(
    init: PolicyCheckpoint | None,
    runs: Runs,
    *,
    mode: str,
    lr: float,
    epochs: int,
    scaler: MinMaxScaler | None = None,
    batch_size: int = 256,
    seed: int = 0,
    template: PolicyCheckpoint | None = None,
    progress: Callable[[int, int, dict], None] | None = None,
) -> FineTuneResult:
    """Train on ``runs`` (the target demonstrations' windows), Adam at the constant ``lr``
    for ``epochs`` epochs, the last kept. ``mode``: ``transfer`` (``init``'s weights, only the
    last prediction LSTM and the head open), ``full`` (``init``'s weights, all open) or
    ``scratch`` (a fresh network of ``template``'s config, seeded). ``scaler`` scales the
    features (default: ``init``'s). The returned checkpoint's context is left to the caller."""
    if mode not in ("transfer", "full", "scratch"):
        raise UnknownNameError("fine-tuning mode", mode, ("transfer", "full", "scratch"))
    base = init if init is not None else template
    if base is None:
        raise TransferError("fine_tune needs a checkpoint to start from or a template")
    if mode != "scratch" and init is None:
        raise TransferError(f"fine-tuning mode {mode!r} starts from a checkpoint; none given")
    cfg = replace(base.config, lr=lr, max_epochs=epochs, batch_size=batch_size, seed=seed)
    sc = scaler if scaler is not None else base.scaler
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    model = build_model(runs.features.shape[-1], cfg)
    if mode != "scratch":
        model.load_state_dict(init.state_dict)  # type: ignore[union-attr]
    ws = WindowSet.build(runs, sc, cfg.window)
    if len(ws) == 0:
        raise TransferError("no training window in the target demonstrations")
    chunked = shares_windows(model)
    h_all = None
    if mode == "transfer":
        params = model.trainable_for_transfer()
        # the frozen layers' outputs once (a chunked network trains on its chunks instead)
        h_all = None if chunked else _prefix_outputs(model, ws)
    else:
        params = list(model.parameters())
    names = [n for n, p in model.named_parameters() if any(p is q for q in params)]
    opt = torch.optim.Adam(params, lr=lr)
    gen = torch.Generator().manual_seed(seed)
    metrics: list[dict[str, Any]] = []
    model.train()
    for epoch in range(1, epochs + 1):
        te = time.perf_counter()
        tot = torch.zeros(4, dtype=torch.float64)
        for loss, per_act, k in _fine_tune_batches(model, ws, cfg, gen, h_all):
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += per_act.detach().double() * k
        mse = (tot / len(ws)).tolist()
        rec = {
            "epoch": epoch,
            "train_mse": dict(zip(ACTUATORS, mse)),
            "train_loss": float(np.mean(mse)),
            "seconds": time.perf_counter() - te,
        }
        metrics.append(rec)
        if progress:
            progress(epoch, epochs, rec)
    model.eval()
    for p in model.parameters():
        p.requires_grad_(True)
    ck = PolicyCheckpoint(
        cfg,
        feature_names(cfg.feature_set),
        sc,
        {k: v.detach().clone() for k, v in model.state_dict().items()},
        aircraft=base.aircraft,
        training={"mode": mode, "epochs": epochs, "lr": lr, "n_windows": len(ws)},
        context=dict(base.context),
    )
    return FineTuneResult(ck, metrics, time.perf_counter() - t0, names)


# --- the whole transfer --------------------------------------------------------------------


def expert_flights(
    ac: Aircraft, expert: str, trims: list[TrimPoint], schedule: Any = None
) -> Trajectory:
    """The target expert's guided Split-S from ``trims`` (the reference of the evaluation)."""
    from pilotclone.sim.experts import guided_expert
    from pilotclone.sim.rollout import rollout

    return rollout(ac, guided_expert(ac, expert, schedule=schedule), trims, maneuver="split-s")


def grid_subset(name: str, every: int) -> tuple[list[float], list[float]]:
    """Every ``every``-th point (speed-major) of the grid ``name``: a grid's name (or
    ``random:N[:SEED]``), or ``SPEEDS@ALTITUDES`` (each a list or start:stop:step, every
    pair; :func:`~pilotclone.sim.grids.spec_points`)."""
    from pilotclone.sim.grids import spec_points

    pts = spec_points(name)
    return pts.speeds_fps[::every], pts.altitudes_ft[::every]


@dataclass
class TransferResult:
    out: Path
    rows: list[dict[str, Any]]
    target_samples: int

    @property
    def policy(self) -> Path:
        return self.out / "checkpoints" / "best.pt"


def _write_json(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1, default=json_default))


def run_transfer(
    policy: str | Path,
    out: str | Path,
    cfg: TransferConfig,
    *,
    progress: Callable[[str], None] | None = None,
    aircraft: Aircraft | None = None,
) -> TransferResult:
    """Fly the target demonstrations, fine-tune every variant of ``cfg``, evaluate each on
    the target's grids and write the comparison (module docstring). ``aircraft`` is the
    target (default: ``get_aircraft(cfg.target)``)."""
    from pilotclone.aircraft import get_aircraft
    from pilotclone.control.identify import load_or_identify
    from pilotclone.data.demos import DemoSpec, generate_demos, write_demos
    from pilotclone.evaluate.closed_loop import evaluate_pilot, trim_points
    from pilotclone.policy.runtime import PolicyPilot
    from pilotclone.sim.experts import expert_kind

    say = progress or (lambda _m: None)
    out = Path(out)
    source = load_checkpoint(policy)
    if source.members != 1:
        raise TransferError(
            f"{policy}: an ensemble of {source.members} networks; transfer fine-tunes one "
            "network: transfer each member (its DAgger loop's best.pt) instead"
        )
    ac = aircraft if aircraft is not None else get_aircraft(cfg.target, xcg=cfg.xcg)
    check_controls(source, ac)
    src_ctx = context_of(source)
    expert = target_expert(ac, cfg.expert, source=src_ctx.get("expert"))
    ctx = flight_context(ac, expert=expert)
    diff = check_flight_context(source, ctx, allow_mismatch=True)  # transfer is told to
    if (out / "transfer.json").is_file() or (out.exists() and any(out.iterdir())):
        raise TransferError(f"{out}: exists and is not empty; choose another --out")
    _write_json(
        out / "transfer.json",
        {"policy": str(policy), "config": cfg.to_dict(), "source_context": src_ctx,
         "target_context": ctx, "context_changes": diff},
    )  # fmt: skip
    pts = list(cfg.points) if cfg.points is not None else spread_points(cfg.n_demos)
    schedule = load_or_identify(ac) if expert_kind(expert) == "indi" else None
    say(f"{_expert_words(expert)} expert flies {len(pts)} demonstration(s) on {ac.name}")
    spec = DemoSpec(
        tuple(p[0] for p in pts),
        tuple(p[1] for p in pts),
        aircraft=cfg.target,
        xcg=cfg.xcg,
        grid="transfer",
        expert=expert,
    )
    demos = generate_demos(spec)
    write_demos(demos, out / "target")
    bad = [r for r in demos.runs if not r["success"]]
    if len(bad) == len(demos.runs):
        where = ", ".join(f"{r['speed_fps']:g}@{r['altitude_ft']:g}" for r in bad)
        raise TransferError(
            f"the {_expert_words(expert)} expert failed every target demonstration on {ac.name} "
            f"({where}); choose other --points"
        )
    runs = load_runs(out / "target", source.config.feature_set, ac.control_limits)
    runs = runs.subset(np.flatnonzero(runs.success))
    n_samples = int(runs.mask.sum())
    refit = MinMaxScaler.fit(
        runs.features[runs.mask], fixed=scaler_ranges(source.config.feature_set)
    )
    scaler = refit if cfg.scaling == "refit" else source.scaler

    # evaluation sets, the target expert's flights flown once
    sets: dict[str, tuple] = {}
    for g in cfg.eval_grids:
        s, a = grid_subset(g, cfg.eval_every)
        trims, skipped = trim_points(ac, s, a)
        say(f"{_expert_words(expert)} expert flies {len(trims)} points of {g} (reference)")
        sets[g] = (trims, skipped, expert_flights(ac, expert, trims, schedule))

    rows = []
    trained: dict[str, FineTuneResult] = {}

    def transfer_a() -> FineTuneResult:
        if "a" not in trained:
            trained["a"] = fine_tune(source, runs, mode="transfer", lr=cfg.lr,
                                     epochs=cfg.epochs, scaler=scaler,
                                     batch_size=cfg.batch_size, seed=cfg.seed)  # fmt: skip
        return trained["a"]

    for v in cfg.variants:
        say(f"variant {v}: {VARIANTS[v]}")
        labels = 0
        if v == "c":
            res = FineTuneResult(replace(source, training={**source.training, "mode": "none"}))
        elif v == "a":
            res = transfer_a()
        elif v == "e":
            first = transfer_a()
            say(f"variant e: one Limit-DAgger round on {cfg.dagger_grid}")
            t0 = time.perf_counter()
            if cfg.dagger_grid in sets:
                trims, _, ref = sets[cfg.dagger_grid]
            else:
                trims, _ = trim_points(ac, *grid_subset(cfg.dagger_grid, cfg.eval_every))
                ref = expert_flights(ac, expert, trims, schedule)
            both, labels = _dagger_round(first.checkpoint, runs, ac, expert, schedule, trims,
                                         ref, cfg, out / "variant-e" / "rounds")  # fmt: skip
            t_round = time.perf_counter() - t0
            res = fine_tune(first.checkpoint, both, mode="transfer", lr=cfg.lr,
                            epochs=cfg.epochs, batch_size=cfg.batch_size,
                            seed=cfg.seed)  # fmt: skip
            res.seconds += first.seconds + t_round
        elif v == "f":
            first = transfer_a()
            res, labels = _dagger_loop(first, out, ac, ctx, cfg, policy, say)
        elif v == "d":
            res = fine_tune(source, runs, mode="full", lr=cfg.lr, epochs=cfg.full_epochs,
                            scaler=scaler, batch_size=cfg.batch_size, seed=cfg.seed)  # fmt: skip
        else:
            res = fine_tune(None, runs, mode="scratch", lr=cfg.scratch_lr,
                            epochs=cfg.scratch_epochs, scaler=refit, template=source,
                            batch_size=cfg.batch_size, seed=cfg.seed)  # fmt: skip
        ck = replace(
            res.checkpoint,
            aircraft=ac.name,
            context=ctx,
            training={**res.checkpoint.training, "variant": v, "source": str(policy),
                      "source_context": src_ctx, "target_demos": str(out / "target"),
                      "scaling": cfg.scaling if v != "b" else "refit"},
        )  # fmt: skip
        vdir = out / f"variant-{v}"
        save_checkpoint(ck, vdir / "checkpoints" / "best.pt")
        write_text_atomic(
            vdir / "metrics.jsonl", "".join(json.dumps(m) + "\n" for m in res.metrics)
        )
        # the format ``evaluate --save`` writes, so the report reads it as a transfer evaluation
        rep: dict[str, Any] = {
            "policy": str(vdir / "checkpoints" / "best.pt"),
            "aircraft": ac.name,
            "variant": v,
            "grids": {},
        }
        row: dict[str, Any] = {
            "variant": v,
            "what": VARIANTS[v],
            "demos": len(runs.run_ids),
            "target_samples": (n_samples + labels) if v != "c" else 0,
            "expert_labels": labels,
            "epochs": len(res.metrics),
            "lr": res.checkpoint.training.get("lr") or res.checkpoint.config.lr,
            "fine_tune_s": round(res.seconds, 2),
            "final_train_loss": res.metrics[-1]["train_loss"] if res.metrics else None,
            "open_tensors": res.trainable if v != "c" else [],
        }
        for g, (trims, skipped, ref) in sets.items():
            say(f"variant {v}: flying {len(trims)} points of {g}")
            ev, _, _ = evaluate_pilot(
                PolicyPilot.for_aircraft(ck, ac), ac, trims, expert=ref, skipped=skipped
            )
            rep["grids"][g] = ev.to_dict()
            row[f"{g}_success"] = ev.n_success
            row[f"{g}_runs"] = len(ev.runs)
            row[f"{g}_expert_success"] = sum(r.expert_verdict.success for r in ev.runs)
        _write_json(vdir / "evaluation.json", rep)
        rows.append(row)
        write_comparison(out, rows, cfg, ctx)
    if "a" in cfg.variants:
        with atomic_path(out / "checkpoints" / "best.pt") as tmp:
            shutil.copyfile(out / "variant-a" / "checkpoints" / "best.pt", tmp)
    return TransferResult(out, rows, n_samples)


def _dagger_loop(
    first: FineTuneResult,
    out: Path,
    ac: Aircraft,
    ctx: dict[str, Any],
    cfg: TransferConfig,
    policy: str | Path,
    say: Callable[[str], None],
) -> tuple[FineTuneResult, int]:
    """Variant f: the Limit-DAgger loop on the target from the transferred pilot ``first``
    (saved as ``OUT/variant-f/start.pt`` with the target's flight context), in
    ``OUT/variant-f/loop``; its final policy, the selected iteration's epochs and the time of
    both, and how many expert labels that policy was trained on."""
    from pilotclone.learn.bc import read_metrics
    from pilotclone.learn.dagger import DaggerConfig, run_dagger

    fdir = out / "variant-f"
    start = replace(
        first.checkpoint,
        aircraft=ac.name,
        context=ctx,
        training={**first.checkpoint.training, "variant": "a", "source": str(policy)},
    )
    start_path = save_checkpoint(start, fdir / "start.pt")
    say(f"variant f: the Limit-DAgger loop on {cfg.dagger_grid}, {cfg.loop_iterations} "
        "iteration(s)")  # fmt: skip
    t0 = time.perf_counter()
    dcfg = DaggerConfig(
        method="limit",
        iterations=cfg.loop_iterations,
        limit_dps=cfg.dagger_limit_dps,
        max_epochs=cfg.loop_epochs,
        lr=cfg.loop_lr,
        train_grid=cfg.dagger_grid,
        eval_grids=(cfg.dagger_grid,),
        seed=cfg.seed,
    )
    loop = run_dagger(start_path, out / "target", fdir / "loop", dcfg, aircraft=cfg.target,
                      xcg=cfg.xcg, progress=say)  # fmt: skip
    seconds = first.seconds + time.perf_counter() - t0
    k = loop.selected
    labels = sum(
        int(r.get("labels_aggregated") or 0) for r in loop.rows if 1 <= r["iteration"] <= k
    )
    metrics = read_metrics(fdir / "loop" / f"iter-{k}" / "train") if k else first.metrics
    return FineTuneResult(load_checkpoint(loop.final_policy), metrics, seconds), labels


def _dagger_round(
    ckpt: PolicyCheckpoint,
    runs: Runs,
    ac: Aircraft,
    expert: str,
    schedule: Any,
    trims: list[TrimPoint],
    reference: Trajectory,
    cfg: TransferConfig,
    rounds_dir: Path,
) -> tuple[Runs, int]:
    """One Limit-DAgger round of ``ckpt`` on the target (the learned pilot through the gate,
    the target's expert taking over), written as ``round-000``; the demonstrations plus the
    round's aggregated samples, and how many expert labels that added."""
    from pilotclone.data.windows import read_runs
    from pilotclone.learn.dagger import DaggerConfig, fly_round, write_round
    from pilotclone.sim.experts import expert_controller

    dcfg = DaggerConfig(limit_dps=cfg.dagger_limit_dps, iterations=1, seed=cfg.seed)
    ctl = expert_controller(ac, expert, schedule=schedule)
    traj, mask, info = fly_round("limit", dcfg, ckpt, ac, trims, 1, reference, controller=ctl)
    man = write_round(rounds_dir, 0, traj, mask, info)
    rnd = read_runs(rounds_dir / "round-000.parquet", ckpt.config.feature_set,
                    ac.control_limits, round_index=0)  # fmt: skip
    return Runs.concat([runs, rnd]), int(man["labels_aggregated"])


def write_comparison(
    out: Path, rows: Sequence[dict[str, Any]], cfg: TransferConfig, ctx: dict[str, Any]
) -> tuple[Path, Path]:
    """``OUT/comparison.json`` and ``OUT/comparison.md``: one row per variant."""
    _write_json(out / "comparison.json", {"target": ctx, "config": cfg.to_dict(), "rows": rows})
    grids = list(cfg.eval_grids)
    head = ["variant", "what", "target samples (demos + labels)", "epochs @ lr", "fine-tune s"]
    head += [f"{g} success" for g in grids]
    lines = [
        f"Transfer to `{ctx['aircraft']}` (expert {ctx['expert']}, scaling {cfg.scaling}, "
        f"every {cfg.eval_every} grid point{'s' if cfg.eval_every == 1 else ''})",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        cells = [
            r["variant"],
            r["what"],
            f"{r['target_samples']:,} ({r['demos']} demos + {r['expert_labels']:,})",
            f"{r['epochs']} @ {r['lr']:g}" if r["epochs"] else "-",
            f"{r['fine_tune_s']:.1f}",
        ]
        cells += [
            f"{r[f'{g}_success']}/{r[f'{g}_runs']} (expert {r[f'{g}_expert_success']})"
            for g in grids
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    md = out / "comparison.md"
    write_text_atomic(md, "\n".join(lines) + "\n")
    return out / "comparison.json", md


__all__ = [
    "OPEN_WITHOUT_GRADIENT",
    "SCALINGS",
    "THESIS_TRANSFER_LR",
    "VARIANTS",
    "FineTuneResult",
    "TransferConfig",
    "TransferError",
    "TransferResult",
    "check_controls",
    "expert_flights",
    "fine_tune",
    "grid_subset",
    "parse_points",
    "run_transfer",
    "spread_points",
    "target_expert",
    "write_comparison",
]
