"""Interactive imitation: Limit-DAgger (the thesis' Sec. 3.2), classic DAgger and DART.

Each iteration flies the current learned pilot over the training grid, aggregates what the
method selects as new training data (labelled by the guided expert at the visited states),
retrains (warm start from the previous policy by default) on the demonstrations plus every
round so far, and evaluates the pure learned pilot on the training and held-out grids.

Methods (each a :class:`Method` object, registered in :data:`METHOD_CLASSES`; the samples it
aggregates chosen by a small strategy object, :class:`CriticalData` or :class:`AllVisited`):

* ``limit`` — Limit-DAgger: the gate (:class:`~pilotclone.sim.gate.GatedPilot`) lets the
  learned pilot fly until its rate-tracking error passes the critical limit (from the
  critical-error search, times a margin); the expert takes over and, by default, hands back
  once the error is under 0.3 x the threshold (hysteresis), so one run shows the learned
  pilot's errors in every phase, not only the first. Aggregated: the critical data — the
  expert-flown corrective segments plus a lead-in of ``lead_in_s`` before each hand-over
  (the states that led to it); what hand-back buys is measured in docs/guide.md
  ("Limit-DAgger without hand-back").
* ``dagger`` — classic DAgger (Ross et al. 2011): a mixture pilot, the expert's command with
  probability ``beta_i`` at each step (``beta_i = beta0 * decay^(i-1)``, or linear to 0);
  every visited state labelled and aggregated.
* ``dart`` — noise-injected demonstrations (Laskey et al. 2017): the expert flies with
  Gaussian noise added to its surface commands (``dart_noise`` of each surface's limit); the
  labels are its clean commands; every sample aggregated. Needs no learned pilot in the loop.
* ``limit+dart`` — both in every round: the gated learned pilot's flights (their critical
  data) and the noisy expert's flights from the same starts (every sample), one round file,
  the DART runs after the gated ones (:func:`join_trajectories`). DART's data cover the
  expert's neighbourhood densely; the gate's show the expert correcting the learned pilot's
  own errors (the load-factor guard's hand-overs among them), which DART's never do.

On disk (``OUT``)::

    OUT/dagger.json                 the request (method, config, policy, demos), written first
    OUT/rounds/round-000.parquet    the round's samples, ``train_mask`` = aggregated
    OUT/rounds/round-000.json       its manifest (written after the data: a round is complete
                                    when both exist and the manifest's hash matches the data)
    OUT/iter-1/train/               the retrained policy (a training run folder)
    OUT/iter-1/evaluation.json      the pure learned pilot on the training and held-out grids
    OUT/summary.json                one row per iteration (and the starting policy)
    OUT/checkpoints/best.pt         the final policy: the iteration that succeeds most often on
                                    the training grid (``final.json`` says which)

An interrupted loop resumes at the last complete step (``resume=True``): complete rounds are
not flown again, an unfinished training continues from its ``last.pt``.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pilotclone.aircraft import get_aircraft
from pilotclone.aircraft.base import Aircraft, TrimPoint
from pilotclone.atomic import atomic_path, write_text_atomic
from pilotclone.control import NDIRateController
from pilotclone.data.demos import load_manifest
from pilotclone.data.files import (
    content_hash,
    json_default,
    trajectory_table,
    write_table_atomic,
)
from pilotclone.errors import PilotcloneError, UnknownNameError, differing_keys
from pilotclone.evaluate.closed_loop import evaluate_pilot, expert_reference, trim_points
from pilotclone.learn.bc import TrainingError, read_metrics, train
from pilotclone.maneuvers import SplitS, assess_split_s
from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint
from pilotclone.policy.runtime import PolicyPilot
from pilotclone.sim.disturbances import InitialOffsets, parse_disturbances
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.experts import check_expert, expert_controller
from pilotclone.sim.gate import REFERENCES, Envelope, GatedPilot, GateError
from pilotclone.sim.grids import spec_points
from pilotclone.sim.rollout import SAMPLE_DT_S, SUBSTEPS, rollout
from pilotclone.sim.trajectory import Trajectory
from pilotclone.sim.turbulence import SEVERITIES

#: what a round may be flown in: turbulence only. It blows on the true aircraft, which the
#: learned pilot and the expert both see as it is, so the expert's label is its command at the
#: visited state; sensor errors would label states the expert did not see, and a cg shift would
#: change the aircraft the pilot is trained for.
ROUND_DISTURBANCES = tuple(f"turbulence-{s}" for s in SEVERITIES)
SELECTIONS = ("closed-loop", "validation")


class DaggerError(PilotcloneError, ValueError):
    """A DAgger loop that cannot start or resume: names what is wrong and what is valid."""


@dataclass(frozen=True)
class DaggerConfig:
    """What the loop does; validated on construction."""

    method: str = "limit"
    iterations: int = 3
    #: the gate's critical limit (deg/s) when no critical-error file is given
    limit_dps: float | None = None
    margin: float = 1.0
    #: hand back to the learned pilot below this fraction of the threshold (0 or None: never)
    hand_back: float | None = 0.3
    reference: str = "guided"
    #: the gate also hands over outside the load-factor / alpha band (sim.gate.Envelope)
    envelope_guard: bool = True
    #: the guard's upper load-factor band (g): the expert takes over above it ...
    guard_max_g: float = Envelope.n_g[1]
    #: ... and hands back only this far (g) inside the band (sim.gate.Envelope.back_n_g)
    guard_back_g: float = Envelope.back_n_g
    #: the gate's threshold from the expert's recovery phase on (deg/s; None: the critical
    #: limit throughout); default the verdict's final body-rate limit
    recovery_limit_dps: float | None = 10.0
    lead_in_s: float = 1.0
    beta0: float = 0.5
    beta_schedule: str = "exponential"
    beta_decay: float = 0.5
    dart_noise: float = 0.05
    #: extra runs per training trim point in each round, each from a seeded random start off
    #: the trim state (the ``offsets`` disturbance preset: attitude +-5 deg, body rates
    #: +-10 deg/s, speed +-5 %); 0: the trim points only (the thesis)
    offsets: int = 0
    #: turbulence the rounds are flown in (a ``turbulence-*`` preset of sim.disturbances,
    #: seeded per round; "none", the thesis): the expert labels its gust corrections, the
    #: learned pilot meets states its own flights seldom reach; evaluation stays undisturbed
    round_disturbance: str = "none"
    warm_start: bool = True
    #: the retrainings' extra elevator loss weight above ``PolicyConfig.limit_weight_from_g``
    #: (None: the starting policy's own; see ``PolicyConfig.limit_weight``)
    limit_weight: float | None = None
    #: the retrainings' Adam learning rate (None: the starting policy's own; a transferred
    #: pilot's is the thesis' fine-tuning rate, 1e-5, a behaviour-cloned one's 1e-3)
    lr: float | None = None
    #: training budget of each retraining (a warm start needs fewer epochs than BC)
    max_epochs: int = 10
    patience: int = 4
    #: windows each retraining epoch draws from the aggregate (None: every window, the
    #: thesis); seeded, recorded in the retraining's config
    window_budget: int | None = None
    #: the newest round's draw weight against the older rounds' and the demonstrations' 1
    newest_weight: float = 1.0
    #: the retrainings' weight averaging (None: the starting policy's own; PolicyConfig.ema)
    ema: float | None = None
    #: which epoch of a retraining is kept: ``closed-loop`` (the pure learned pilot's success
    #: on the training grid, flown after every epoch) or ``validation`` (the lowest MSE)
    select: str = "closed-loop"
    #: grids by name, or ``SPEEDS@ALTITUDES`` (e.g. ``600:900:50@10000,20000``)
    train_grid: str = "thesis56"
    eval_grids: tuple[str, ...] = ("thesis56", "heldout72")
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHOD_CLASSES:
            raise UnknownNameError("method", self.method, tuple(METHOD_CLASSES))
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise DaggerError(f"iterations must be an integer >= 1, got {self.iterations!r}")
        if self.reference not in REFERENCES:
            raise UnknownNameError("gate reference", self.reference, REFERENCES)
        if self.select not in SELECTIONS:
            raise UnknownNameError("epoch selection", self.select, SELECTIONS)
        if self.beta_schedule not in BETA_SCHEDULES:
            raise UnknownNameError("beta schedule", self.beta_schedule, tuple(BETA_SCHEDULES))
        if self.recovery_limit_dps is not None and not self.recovery_limit_dps > 0:
            raise DaggerError(f"recovery_limit_dps must be positive, got {self.recovery_limit_dps}")
        if self.limit_dps is not None and not self.limit_dps > 0:
            raise DaggerError(f"limit_dps must be positive, got {self.limit_dps}")
        if not (isinstance(self.offsets, int) and 0 <= self.offsets <= 16):
            raise DaggerError(f"offsets must be an integer 0..16, got {self.offsets!r}")
        if self.offsets and self.reference != "guided":
            raise DaggerError(
                f"offsets need the guided gate reference: the {self.reference} reference "
                "holds the expert's flight from the trim point itself, which an offset start "
                "is not"
            )
        if self.round_disturbance not in ("none", *ROUND_DISTURBANCES):
            raise UnknownNameError(
                "round disturbance", self.round_disturbance, ("none", *ROUND_DISTURBANCES)
            )
        try:
            self.envelope()
        except GateError as e:
            raise DaggerError(
                f"guard_max_g {self.guard_max_g} / guard_back_g {self.guard_back_g}: {e}"
            ) from None
        if self.limit_weight is not None and not 0.0 <= self.limit_weight < float("inf"):
            raise DaggerError(f"limit_weight must be a finite number >= 0, got {self.limit_weight}")
        if self.window_budget is not None and not (
            isinstance(self.window_budget, int) and self.window_budget >= 1
        ):
            raise DaggerError(
                f"window_budget must be an integer >= 1 (windows per retraining epoch), or unset "
                f"for every window, got {self.window_budget!r}"
            )
        if self.ema is not None and not 0.0 <= self.ema < 1.0:
            raise DaggerError(f"ema must lie in [0, 1), got {self.ema}")
        if not 1.0 <= self.newest_weight <= 1000.0:
            raise DaggerError(f"newest_weight must lie in [1, 1000], got {self.newest_weight}")
        if self.lr is not None and not 0.0 < self.lr < float("inf"):
            raise DaggerError(f"lr must be a finite number > 0, got {self.lr}")
        if not (self.margin > 0 and self.lead_in_s >= 0 and self.dart_noise >= 0):
            raise DaggerError("margin must be > 0, lead_in_s and dart_noise >= 0")
        if not 0.0 <= self.beta0 <= 1.0:
            raise DaggerError(f"beta0 must be in [0, 1], got {self.beta0}")
        for what, g in [("train grid", self.train_grid)] + [("eval grid", e) for e in
                                                             self.eval_grids]:  # fmt: skip
            try:
                spec_points(g)
            except PilotcloneError as e:
                raise DaggerError(f"{what} {g!r}: {e}") from None

    def envelope(self) -> Envelope:
        """The envelope guard's bands: the default lower load factor and alpha bands, the
        configured upper load factor and load-factor hand-back margin."""
        return Envelope(n_g=(Envelope.n_g[0], self.guard_max_g), back_n_g=self.guard_back_g)

    def beta(self, iteration: int) -> float:
        """The expert's share of classic DAgger's mixture at ``iteration`` (1-based), by the
        configured schedule (:data:`BETA_SCHEDULES`)."""
        return BETA_SCHEDULES[self.beta_schedule](self).beta(iteration)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["eval_grids"] = list(self.eval_grids)
        return d


# --- classic DAgger's beta schedules ----------------------------------------------------------
@dataclass(frozen=True)
class ExponentialBeta:
    """``beta_i = beta0 * decay^(i-1)`` (Ross et al. 2011's schedule)."""

    beta0: float
    decay: float

    def beta(self, iteration: int) -> float:
        return self.beta0 * self.decay ** (iteration - 1)


@dataclass(frozen=True)
class LinearBeta:
    """``beta0`` falling linearly to 0 after the last of ``iterations``."""

    beta0: float
    iterations: int

    def beta(self, iteration: int) -> float:
        return max(0.0, self.beta0 * (1.0 - (iteration - 1) / self.iterations))


#: each schedule by name, built from the loop's config
BETA_SCHEDULES: dict[str, Callable[[DaggerConfig], ExponentialBeta | LinearBeta]] = {
    "exponential": lambda c: ExponentialBeta(c.beta0, c.beta_decay),
    "linear": lambda c: LinearBeta(c.beta0, c.iterations),
}


# --- pilots that only the loop needs ---------------------------------------------------------
class MixturePilot:
    """Classic DAgger's pilot: at every step the expert's command with probability ``beta``,
    else the learned pilot's (seeded); the expert labels every step."""

    name = "mixture"

    def __init__(self, learner: PolicyPilot, expert: ExpertPilot, beta: float, seed: int):
        self.learner, self.expert, self.beta = learner, expert, float(beta)
        self.rng = np.random.default_rng(seed)
        self.pilot_names = (learner.name, expert.name)
        self.flying = np.zeros(0, dtype=np.int8)
        self._label = np.zeros((0, 4))

    def reset(self, trims: list[TrimPoint]) -> None:
        self.learner.reset(trims)
        self.expert.reset(trims)
        self.flying = np.zeros(len(trims), dtype=np.int8)

    def act(self, t: float, x, u):
        ce = self.expert.act(t, x, u)
        cl = self.learner.act(t, x, u)
        self._label = ce
        self.flying = (self.rng.random(x.shape[0]) < self.beta).astype(np.int8)
        return np.where(self.flying[:, None] == 1, ce, cl)

    expert_label = property(lambda self: self._label)
    reference_rates = property(lambda self: self.expert.reference_rates)
    maneuver_rates = property(lambda self: self.expert.maneuver_rates)
    phase = property(lambda self: self.expert.phase)
    finished = property(lambda self: self.expert.finished)


class NoisyExpert:
    """DART's pilot: the expert with Gaussian noise on its surface commands (a fraction of
    each surface's limit, seeded); the label is the clean command."""

    name = "expert+noise"

    def __init__(self, expert: ExpertPilot, noise: float, seed: int):
        self.expert, self.noise = expert, float(noise)
        self.rng = np.random.default_rng(seed)
        lim = expert.controller.limits
        self._scale = np.r_[0.0, np.maximum(np.abs(lim.low[1:]), np.abs(lim.high[1:]))]
        self._limits = lim
        self.pilot_names = ("expert+noise",)
        self._label = np.zeros((0, 4))

    def reset(self, trims: list[TrimPoint]) -> None:
        self.expert.reset(trims)

    def act(self, t: float, x, u):
        ce = self.expert.act(t, x, u)
        self._label = ce
        noisy = ce + self.rng.normal(size=ce.shape) * self.noise * self._scale
        return self._limits.clip(noisy)

    expert_label = property(lambda self: self._label)
    reference_rates = property(lambda self: self.expert.reference_rates)
    maneuver_rates = property(lambda self: self.expert.maneuver_rates)
    phase = property(lambda self: self.expert.phase)
    finished = property(lambda self: self.expert.finished)


# --- aggregation strategies -----------------------------------------------------------------
@dataclass(frozen=True)
class CriticalData:
    """Limit-DAgger: the expert-flown samples plus ``lead_in_s`` before each hand-over."""

    lead_in_s: float = 1.0

    def select(self, traj: Trajectory) -> np.ndarray:
        expert = traj.pilot == 1
        dt = float(traj.time_s[1] - traj.time_s[0])
        n_lead = int(round(self.lead_in_s / dt))
        start = expert & ~np.concatenate([np.zeros((traj.batch_size, 1), bool), expert[:, :-1]], 1)
        lead = np.zeros_like(expert)
        for b, i in zip(*np.nonzero(start)):
            lead[b, max(0, i - n_lead) : i] = True
        return expert | lead


@dataclass(frozen=True)
class AllVisited:
    """Classic DAgger and DART: every visited (finite) sample."""

    def select(self, traj: Trajectory) -> np.ndarray:
        return np.isfinite(traj.states).all(axis=2)


def join_trajectories(first: Trajectory, second: Trajectory) -> Trajectory:
    """``first``'s runs then ``second``'s, one trajectory (same samples, same aircraft): the
    pilot indices of ``second`` move past ``first``'s names, its names that ``first`` lacks are
    appended; the per-run meta lists (trim points, phase, finished, diverged) are joined."""
    if first.n_samples != second.n_samples or not np.array_equal(first.time_s, second.time_s):
        raise ValueError("trajectories to join must share their sample times")
    if first.meta.get("aircraft") != second.meta.get("aircraft"):
        raise ValueError(
            f"trajectories to join fly different aircraft: {first.meta.get('aircraft')!r}, "
            f"{second.meta.get('aircraft')!r}"
        )
    names = list(first.pilot_names)
    for n in second.pilot_names:
        if n not in names:
            names.append(n)
    remap = np.array([names.index(n) for n in second.pilot_names], dtype=np.int8)
    meta = dict(first.meta)
    for key in ("trim_points", "phase", "finished", "diverged"):
        if key in first.meta and key in second.meta:
            meta[key] = list(first.meta[key]) + list(second.meta[key])
    fields = ("states", "commands", "controls", "load_factor", "reference_rates",
              "maneuver_rates", "expert_label")  # fmt: skip
    cat = {f: np.concatenate([getattr(first, f), getattr(second, f)]) for f in fields}
    pilot = np.concatenate([first.pilot, remap[second.pilot]])
    return Trajectory(first.time_s, pilot=pilot, pilot_names=tuple(names), meta=meta, **cat)


# --- the loop ---------------------------------------------------------------------------------
@dataclass
class DaggerResult:
    out: Path
    rows: list[dict[str, Any]] = field(default_factory=list)
    #: the iteration whose policy is the loop's final one (0: the starting policy)
    selected: int = 0

    @property
    def final_policy(self) -> Path:
        return self.out / "checkpoints" / "best.pt"


def _grid_trims(ac: Aircraft, grid: str) -> tuple[list[TrimPoint], list[dict[str, Any]]]:
    """A named grid (or ``random:N[:SEED]``), or ``SPEEDS@ALTITUDES`` (each a list or
    start:stop:step): every pair (:func:`~pilotclone.sim.grids.spec_points`)."""
    pts = spec_points(grid)
    return trim_points(ac, pts.speeds_fps, pts.altitudes_ft)


def round_complete(rounds_dir: Path, k: int) -> bool:
    """A round is complete when its data and manifest exist and the manifest's hash matches."""
    data, man = rounds_dir / f"round-{k:03d}.parquet", rounds_dir / f"round-{k:03d}.json"
    if not (data.is_file() and man.is_file()):
        return False
    try:
        return json.loads(man.read_text()).get("sha256") == content_hash([data])
    except (OSError, ValueError):
        return False


@dataclass(frozen=True)
class RoundSetup:
    """What a method needs to fly round ``iteration``: the config, the learned policy, the
    aircraft, the starts (the trim points, and their offset copies), the guided expert, the
    round's seed, and the hooks ``rollout`` takes (offsets, turbulence)."""

    cfg: DaggerConfig
    policy: PolicyCheckpoint
    ac: Aircraft
    trims: list[TrimPoint]
    iteration: int
    expert_flight: Trajectory | None
    expert: ExpertPilot
    seed: int
    perturb: Callable[[int, np.ndarray], np.ndarray | None] | None
    wind: Any
    info: dict[str, Any]
    #: the same setup made again (its own expert, offsets and turbulence state): for a method
    #: that flies two kinds of run from the same starts
    again: Callable[[], RoundSetup]

    def fly(self, pilot: Any) -> Trajectory:
        return rollout(self.ac, pilot, self.trims, maneuver="split-s", perturb=self.perturb,
                       disturbance=self.wind)  # fmt: skip


class Method:
    """One interactive-imitation method: how a round is flown and which of its samples are
    aggregated. A subclass names itself (``name``), says whether it needs the gate's critical
    limit (``needs_limit``) and implements :meth:`fly`; :func:`register_method` makes the loop,
    the CLI (``--method``) and the pipeline (``dagger.method``) offer it."""

    name: str = ""
    #: flies the gate: needs ``DaggerConfig.limit_dps`` (or a critical-error file)
    needs_limit: bool = False

    def fly(self, r: RoundSetup) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
        """The round's trajectory, its aggregated samples (B, T) and what the method did."""
        raise NotImplementedError


#: every method by name (:func:`register_method`)
METHOD_CLASSES: dict[str, type[Method]] = {}


def register_method(cls: type[Method]) -> type[Method]:
    """Class decorator: offer ``cls`` as the method ``cls.name``."""
    if not cls.name or cls.name in METHOD_CLASSES:
        raise ValueError(f"a DAgger method needs a new name, got {cls.name!r}")
    METHOD_CLASSES[cls.name] = cls
    return cls


@register_method
class LimitDagger(Method):
    """Limit-DAgger: the gated learned pilot; its critical data aggregated."""

    name, needs_limit = "limit", True

    def fly(self, r: RoundSetup) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
        cfg = r.cfg
        if cfg.limit_dps is None:
            raise DaggerError("Limit-DAgger needs a critical limit: give limit_dps or a file")
        pilot = GatedPilot(
            PolicyPilot.for_aircraft(r.policy, r.ac),
            r.expert,
            cfg.limit_dps,
            margin=cfg.margin,
            hand_back=cfg.hand_back,
            reference=cfg.reference,
            expert_flight=r.expert_flight,
            envelope=cfg.envelope() if cfg.envelope_guard else None,
            recovery_limit_dps=cfg.recovery_limit_dps,
        )
        traj = r.fly(pilot)
        info = {
            **r.info,
            "hand_overs": int(pilot.hand_overs.sum()),
            "hand_overs_envelope": int(pilot.hand_overs_envelope.sum()),
            "threshold_dps": pilot.threshold_dps,
        }
        return traj, CriticalData(cfg.lead_in_s).select(traj), info


@register_method
class ClassicDagger(Method):
    """Classic DAgger: the mixture of expert and learned pilot; every visited sample."""

    name = "dagger"

    def fly(self, r: RoundSetup) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
        beta = r.cfg.beta(r.iteration)
        pilot = MixturePilot(PolicyPilot.for_aircraft(r.policy, r.ac), r.expert, beta, r.seed)
        traj = r.fly(pilot)
        hand_overs = int(np.count_nonzero(np.diff(traj.pilot, axis=1) == 1))
        return traj, AllVisited().select(traj), {**r.info, "beta": beta, "hand_overs": hand_overs}


@register_method
class Dart(Method):
    """DART: the expert with noise on its surfaces, labelled clean; every sample."""

    name = "dart"

    def fly(self, r: RoundSetup) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
        traj = r.fly(NoisyExpert(r.expert, r.cfg.dart_noise, r.seed))
        info = {**r.info, "noise": r.cfg.dart_noise, "hand_overs": 0}
        return traj, AllVisited().select(traj), info


@register_method
class LimitDart(Method):
    """Limit-DAgger's and DART's flights from the same starts, one round (gated first)."""

    name, needs_limit = "limit+dart", True

    def fly(self, r: RoundSetup) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
        gated, keep_g, info_g = LimitDagger().fly(r)
        noisy, keep_n, info_n = Dart().fly(r.again())
        info = {**info_n, **info_g, "runs_limit": gated.batch_size, "runs_dart": noisy.batch_size}
        return join_trajectories(gated, noisy), np.concatenate([keep_g, keep_n]), info


def round_setup(
    cfg: DaggerConfig,
    policy: PolicyCheckpoint,
    ac: Aircraft,
    trims: list[TrimPoint],
    iteration: int,
    expert_flight: Trajectory,
    controller: Any = None,
) -> RoundSetup:
    """The :class:`RoundSetup` of round ``iteration``: its seed, the offset starts and the
    turbulence the config asks for. The expert flies ``controller`` (a rate controller;
    default the NDI expert on ``ac``)."""

    def again() -> RoundSetup:
        return round_setup(cfg, policy, ac, trims, iteration, expert_flight, controller)

    expert = ExpertPilot(controller or NDIRateController(ac), SplitS())
    seed = cfg.seed * 1000 + iteration
    info: dict[str, Any] = {}
    perturb, starts, reference = None, trims, expert_flight
    if cfg.offsets:
        starts, perturb = offset_starts(ac, trims, cfg.offsets, seed)
        reference = None  # the guided reference needs none (checked by DaggerConfig)
        info["offsets"] = cfg.offsets
    wind = None
    if cfg.round_disturbance != "none":
        wind = parse_disturbances(cfg.round_disturbance, seed=seed)
        info["disturbance"] = wind.describe()
    return RoundSetup(cfg, policy, ac, starts, iteration, reference, expert, seed, perturb,
                      wind, info, again)  # fmt: skip


def fly_round(
    method: str,
    cfg: DaggerConfig,
    policy: PolicyCheckpoint,
    ac: Aircraft,
    trims: list[TrimPoint],
    iteration: int,
    expert_flight: Trajectory,
    controller: Any = None,
) -> tuple[Trajectory, np.ndarray, dict[str, Any]]:
    """Fly one round of ``method`` (a name of :data:`METHOD_CLASSES`); the trajectory, the
    samples aggregated and what the method did."""
    if method not in METHOD_CLASSES:
        raise UnknownNameError("method", method, tuple(METHOD_CLASSES))
    setup = round_setup(cfg, policy, ac, trims, iteration, expert_flight, controller)
    return METHOD_CLASSES[method]().fly(setup)


def offset_starts(
    ac: Aircraft, trims: list[TrimPoint], copies: int, seed: int
) -> tuple[list[TrimPoint], Callable[[int, np.ndarray], np.ndarray | None]]:
    """The trim points followed by ``copies`` more of each, and the ``rollout`` hook that starts
    every copy off its trim state by the ``offsets`` preset's seeded random offsets (the first
    ``len(trims)`` runs start at the trim points themselves)."""
    n = len(trims)
    runs = list(trims) * (1 + copies)
    off = InitialOffsets()
    off.start(ac, runs, seed=np.random.SeedSequence([seed, 7919]), sample_dt_s=SAMPLE_DT_S,
              substeps=SUBSTEPS)  # fmt: skip

    def perturb(i: int, x: np.ndarray) -> np.ndarray | None:
        y = off.perturb(i, x)
        if y is not None:
            y[:n] = x[:n]
        return y

    return runs, perturb


def write_round(
    rounds_dir: Path, k: int, traj: Trajectory, mask: np.ndarray, info: dict[str, Any]
) -> dict[str, Any]:
    """Write the round's data (``train_mask`` = aggregated) then its manifest, atomically."""
    finite = np.isfinite(traj.states).all(axis=2) & np.isfinite(traj.expert_label).all(axis=2)
    mask = mask & np.cumprod(finite, axis=1).astype(bool)  # no NaN reaches a dataset
    table = trajectory_table(traj)
    n = traj.n_samples
    verdicts = [
        assess_split_s(traj.time_s, traj.states[i], traj.load_factor[i])
        for i in range(traj.batch_size)
    ]
    table = table.append_column("train_mask", pa.array(mask.reshape(-1)))
    table = table.append_column("round", pa.array(np.full(table.num_rows, k, dtype=np.int32)))
    table = table.append_column("success", pa.array(np.repeat([v.success for v in verdicts], n)))
    data = write_table_atomic(
        table, rounds_dir / f"round-{k:03d}.parquet", {"round": k, "meta": traj.meta}
    )
    # the expert flies: the gate's or the mixture's expert, and DART's noisy expert (which
    # flies every sample: the learned pilot never does)
    experts = [i for i, name in enumerate(traj.pilot_names) if name in ("expert", NoisyExpert.name)]
    flown_by_expert = np.isin(traj.pilot, experts)
    manifest = {
        "round": k,
        "n_runs": traj.batch_size,
        "pilot_names": list(traj.pilot_names),
        "labels_aggregated": int(mask.sum()),
        "samples_flown": int(finite.sum()),
        "expert_flown_fraction": float(flown_by_expert[finite].mean()) if finite.any() else 0.0,
        "gated_success": int(sum(v.success for v in verdicts)),
        **info,
        "sha256": content_hash([data]),
    }
    write_text_atomic(
        rounds_dir / f"round-{k:03d}.json", json.dumps(manifest, indent=1, default=json_default)
    )
    return manifest


def run_dagger(
    policy: str | Path,
    demos: str | Path,
    out: str | Path,
    cfg: DaggerConfig,
    *,
    aircraft: str = "f16",
    xcg: float = 0.35,
    resume: bool = False,
    progress: Callable[[str], None] | None = None,
) -> DaggerResult:
    """The loop; see the module docstring."""
    out = Path(out)
    say = progress or (lambda _m: None)
    spec = load_manifest(demos)["spec"]  # a complete demonstration set, or a clear error
    if spec.get("aircraft") != aircraft or abs(float(spec.get("xcg", xcg)) - xcg) > 1e-12:
        raise DaggerError(
            f"{demos}: demonstrations of aircraft {spec.get('aircraft')!r} at xcg "
            f"{spec.get('xcg')}, the loop flies {aircraft!r} at xcg {xcg}"
        )
    # the demonstrations' expert labels the rounds and is the reference of every evaluation
    expert = check_expert(spec.get("expert") or "ndi")
    start = load_checkpoint(policy)
    if start.members != 1 and cfg.warm_start:
        raise DaggerError(
            f"{policy}: an ensemble of {start.members} networks; the loop warm-starts one "
            "network from the policy it starts with: start from behaviour cloning (or one "
            "member), or retrain from scratch (--from-scratch)"
        )
    request = {
        "config": cfg.to_dict(),
        "policy": str(policy),
        "demos": str(demos),
        "aircraft": aircraft,
        "xcg": xcg,
        "expert": expert,
        "features": list(start.features),
    }
    req_path = out / "dagger.json"
    if req_path.is_file():
        if not resume:
            raise DaggerError(
                f"{out}: already holds a DAgger loop; use --resume to continue it or choose "
                "another --out"
            )
        old = json.loads(req_path.read_text())
        # a loop started before the expert was recorded was labelled by the default NDI expert
        keep = {"expert": "ndi", **{k: v for k, v in old.items() if k != "config"}}
        now = {k: v for k, v in request.items() if k != "config"}
        # a key the loop's dagger.json lacks was written before it existed: its default
        oc, nc = {**DaggerConfig().to_dict(), **old["config"]}, cfg.to_dict()
        oc.pop("iterations"), nc.pop("iterations")
        if keep != now or oc != nc:
            raise DaggerError(
                f"{out}: --resume with another request than the loop started with ("
                + differing_keys({**keep, **oc}, {**now, **nc})
                + "); continue it as it was or choose another --out"
            )
    elif out.exists() and any(out.iterdir()):
        raise DaggerError(f"{out}: exists and is not a DAgger loop folder; choose another --out")
    else:
        write_text_atomic(req_path, json.dumps(request, indent=1, default=json_default))

    ac = get_aircraft(aircraft, xcg=xcg)
    limits = ac.control_limits
    trims, _ = _grid_trims(ac, cfg.train_grid)
    controller = expert_controller(ac, expert)
    expert_flight = expert_reference(ac, trims, expert=expert)
    eval_sets = {}
    for g in cfg.eval_grids:
        tg, sk = _grid_trims(ac, g)
        eval_sets[g] = (tg, sk, expert_reference(ac, tg, expert=expert))
    rounds_dir = out / "rounds"
    result = DaggerResult(out)
    result.rows.append(_evaluate_row(0, start, ac, eval_sets, out / "iter-0", None))
    current = start
    for it in range(1, cfg.iterations + 1):
        k = it - 1
        t0 = time.perf_counter()
        if (rounds_dir / f"round-{k:03d}.parquet").exists() and not round_complete(rounds_dir, k):
            say(
                f"iteration {it}: round {k} is incomplete or does not match its manifest "
                "(an interrupted write or a damaged file): flying it again"
            )
        if round_complete(rounds_dir, k):
            man = json.loads((rounds_dir / f"round-{k:03d}.json").read_text())
            t_sim = man.get("seconds", 0.0)
            say(f"iteration {it}: round {k} complete, not flown again")
        else:
            say(f"iteration {it}: flying round {k} ({cfg.method})")
            traj, mask, info = fly_round(
                cfg.method, cfg, current, ac, trims, it, expert_flight, controller
            )
            t_sim = time.perf_counter() - t0
            man = write_round(rounds_dir, k, traj, mask, {**info, "seconds": t_sim})
        train_dir = out / f"iter-{it}" / "train"
        pc_max = cfg.max_epochs if cfg.warm_start else current.config.max_epochs
        pc = replace(
            current.config,
            max_epochs=cfg.max_epochs if cfg.warm_start else current.config.max_epochs,
            lr=current.config.lr if cfg.lr is None else cfg.lr,
            limit_weight=(
                current.config.limit_weight if cfg.limit_weight is None else cfg.limit_weight
            ),
            epoch_windows=cfg.window_budget,
            newest_weight=cfg.newest_weight,
            ema=current.config.ema if cfg.ema is None else cfg.ema,
            # closed-loop selection flies every epoch: no early stop on the validation loss,
            # which does not rank closed-loop flights (it stopped a measured retraining at
            # epoch 6 of 10, its best flight at epoch 2)
            patience=(
                pc_max
                if cfg.select == "closed-loop"
                else (cfg.patience if cfg.warm_start else current.config.patience)
            ),
        )
        rounds = [rounds_dir / f"round-{j:03d}.parquet" for j in range(it)]
        done = train_dir / "test_metrics.json"
        if not done.is_file():
            say(f"iteration {it}: retraining on demonstrations + {it} round(s)")
            has_last = (train_dir / "checkpoints" / "last.pt").is_file()
            train(
                demos,
                train_dir,
                pc,
                limits,
                rounds=rounds,
                init=current if cfg.warm_start else None,
                resume=has_last,
                score=(
                    closed_loop_score(ac, trims, expert_flight)
                    if cfg.select == "closed-loop"
                    else None
                ),
            )
        # the epochs' own time (so a resumed loop reports what the training took, not 0)
        t_train = float(sum(m.get("seconds", 0.0) for m in read_metrics(train_dir)))
        from pilotclone.evaluate.plots import plot_training_curves

        plot_training_curves(
            read_metrics(train_dir),
            out / f"iter-{it}" / "figures" / "mse_per_actuator.png",
            title=f"{cfg.method} iteration {it}: per-actuator MSE",
        )
        current = load_checkpoint(train_dir / "checkpoints" / "best.pt")
        say(f"iteration {it}: evaluating the pure learned pilot")
        row = _evaluate_row(it, current, ac, eval_sets, out / f"iter-{it}", man)
        row["seconds_simulation"] = t_sim
        row["seconds_training"] = t_train
        result.rows.append(row)
        write_text_atomic(
            out / "summary.json", json.dumps(result.rows, indent=1, default=json_default)
        )
    # the final policy: the iteration whose pure learned pilot succeeds most often on the
    # training grid (closed loop; the held-out grid never chooses), the latest on a tie —
    # a warm-started retraining picks its checkpoint by validation MSE, which does not rank
    # closed-loop flights, and an iteration can fly worse than the one before it
    key = f"{cfg.train_grid}_success"
    paths = [Path(policy)] + [out / f"iter-{i}" / "train" / "checkpoints" / "best.pt"
                              for i in range(1, cfg.iterations + 1)]  # fmt: skip
    chosen = cfg.iterations
    if all(key in r for r in result.rows):
        chosen = max(range(len(result.rows)), key=lambda i: (result.rows[i][key], i))
    result.selected = chosen
    src = paths[chosen]
    if src.is_dir():  # the starting policy given as a training run folder
        src = src / "checkpoints" / "best.pt"
    with atomic_path(out / "checkpoints" / "best.pt") as tmp:
        shutil.copyfile(src, tmp)
    write_text_atomic(
        out / "final.json",
        json.dumps({"iteration": chosen, "selected_by": key if key in result.rows[0] else
                    "last iteration", "policy": str(paths[chosen])}, indent=1),
    )  # fmt: skip
    return result


def closed_loop_score(
    ac: Aircraft, trims: list[TrimPoint], expert: Trajectory
) -> Callable[[PolicyCheckpoint], float]:
    """A checkpoint's score for the epoch selection: how many Split-S of ``trims`` its pure
    learned pilot flies by the verdict, ties broken by the median position RMSE against the
    expert (a 1e-6 per ft share, never worth a run)."""

    def score(ckpt: PolicyCheckpoint) -> float:
        ev, _, _ = evaluate_pilot(PolicyPilot.for_aircraft(ckpt, ac), ac, trims, expert=expert)
        rmse = ev.to_dict()["median_position_rmse_ft"]
        penalty = 1e-6 * min(float(rmse), 1e5) if rmse is not None and np.isfinite(rmse) else 0.1
        return float(ev.n_success) - penalty

    return score


def _evaluate_row(
    it: int,
    ckpt: PolicyCheckpoint,
    ac: Aircraft,
    eval_sets: dict[str, tuple],
    folder: Path,
    manifest: dict[str, Any] | None,
) -> dict[str, Any]:
    """Fly the pure learned pilot on every evaluation grid; one summary row (cached)."""
    path = folder / "evaluation.json"
    if path.is_file():
        rep = json.loads(path.read_text())
    else:
        from pilotclone.evaluate.plots import plot_split_s_small_multiples

        rep = {}
        for g, (trims, skipped, expert) in eval_sets.items():
            ev, flown, _ = evaluate_pilot(
                PolicyPilot.for_aircraft(ckpt, ac), ac, trims, expert=expert, skipped=skipped
            )
            rep[g] = ev.to_dict()
            plot_split_s_small_multiples(
                flown,
                expert,
                [r.success for r in ev.runs],
                folder / "figures" / f"split_s_{g}.png",
                title=f"iteration {it}, {g}: {ev.n_success}/{len(ev.runs)} succeeded",
            )
        write_text_atomic(path, json.dumps(rep, indent=1, default=json_default))
    row: dict[str, Any] = {"iteration": it}
    for g, r in rep.items():
        row[f"{g}_success"] = r["n_success"]
        row[f"{g}_runs"] = r["n_runs"]
        row[f"{g}_median_departure_s"] = r["median_departure_time_s"]
        row[f"{g}_departure_phases"] = r.get("departure_phases")
        row[f"{g}_median_position_rmse_ft"] = r["median_position_rmse_ft"]
    if manifest is not None:
        for k in ("labels_aggregated", "hand_overs", "expert_flown_fraction", "gated_success"):
            row[k] = manifest.get(k)
    return row


def total_labels(rows: list[dict[str, Any]]) -> list[int]:
    """Cumulative expert labels aggregated after each iteration."""
    out, tot = [], 0
    for r in rows:
        tot += int(r.get("labels_aggregated") or 0)
        out.append(tot)
    return out


__all__ = [
    "METHOD_CLASSES",
    "SELECTIONS",
    "AllVisited",
    "CriticalData",
    "DaggerConfig",
    "DaggerError",
    "DaggerResult",
    "Method",
    "MixturePilot",
    "NoisyExpert",
    "RoundSetup",
    "TrainingError",
    "closed_loop_score",
    "fly_round",
    "register_method",
    "round_complete",
    "run_dagger",
    "total_labels",
    "write_round",
]
