"""A batch of independent Split-S episodes: what the single and the vector environment share.

:class:`SplitSBatch` holds ``n`` aircraft, each in its own episode, and advances them in one
batched call per sample period: the project's stepping (:func:`pilotclone.sim.rollout`'s
sample loop: the command held over four RK4 steps of 0.01 s through ``Aircraft.step``, a
diverging aircraft ends without stopping the others), the guided NDI expert queried at every
flown state (:class:`~pilotclone.sim.expert.ExpertPilot` over
:class:`~pilotclone.maneuvers.split_s.SplitS`; its phase machine advances on the flown
states), the learned pilot's features (:func:`~pilotclone.data.features.compute_features`,
computed as :class:`~pilotclone.policy.runtime.PolicyPilot` computes them online), the
phase tracker and the Split-S verdict (:func:`~pilotclone.maneuvers.split_s.assess_split_s`).
Every row keeps its own clock, so rows can be reset one at a time (the vector environment's
autoreset). See ``docs/environments.md`` for the reward, the end of an episode and the
observation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pilotclone.aircraft import get_aircraft
from pilotclone.aircraft.base import Array
from pilotclone.control.ndi import NDIConfig
from pilotclone.data.features import compute_features, continuous_angle, feature_names
from pilotclone.data.windows import PHYSICAL_ALPHA_RAD, PHYSICAL_SPEED_FPS
from pilotclone.envs.tracker import OnlineSplitSTracker
from pilotclone.errors import PilotcloneError
from pilotclone.maneuvers.split_s import (
    ManeuverVerdict,
    SplitSCriteria,
    assess_split_s,
    flight_path_angle,
)
from pilotclone.sim.expert import ExpertPilot
from pilotclone.sim.experts import guided_expert
from pilotclone.sim.grids import grid_axes
from pilotclone.sim.rollout import N_SAMPLES, SAMPLE_DT_S, SUBSTEPS, _advance

#: The default envelope of reset trim points: the thesis' training grid (``thesis56``,
#: 600-900 ft/s x 10,000-20,000 ft; :mod:`pilotclone.sim.grids`).
ENVELOPE_SPEED_FPS: tuple[float, float] = (
    float(grid_axes("thesis56")[0].min()),
    float(grid_axes("thesis56")[0].max()),
)
ENVELOPE_ALTITUDE_FT: tuple[float, float] = (
    float(grid_axes("thesis56")[1].min()),
    float(grid_axes("thesis56")[1].max()),
)
#: Reset options a caller may give (anything else is refused).
RESET_OPTIONS: tuple[str, ...] = ("speed_fps", "altitude_ft")
#: Features are saturated to this magnitude before float32 (as the learned pilot's runtime
#: does: a departed aircraft's features can exceed float32); the observation space's bounds.
OBS_LIMIT = 1e30
#: Normalised commands, as the policy network emits them: throttle 0..1 (sigmoid), elevator,
#: aileron, rudder -1..1 of their limits (tanh) (``pilotclone.policy.model``).
ACTION_LOW = np.array([0.0, -1.0, -1.0, -1.0], dtype=np.float32)
ACTION_HIGH = np.array([1.0, 1.0, 1.0, 1.0], dtype=np.float32)


class EnvError(PilotcloneError, ValueError):
    """An environment asked for, reset or stepped in a way it cannot be: a bad option, action
    or setting; the message names what was wrong and what is valid."""


@dataclass(frozen=True)
class RewardConfig:
    """Reward of the Split-S environments (``docs/environments.md``).

    Every step costs ``1 - exp(-(e / rate_scale_dps)^2)`` in (0, 1], ``e`` the body-rate error
    (deg/s) to the guided expert's reference passed through its rate loop's dynamics; the
    reward is minus that cost. An episode that ends in success earns ``success_bonus``; one
    that ends otherwise before the time limit (departure, or a decided failure) is charged the
    full cost 1 for every step of the time limit it did not fly.

    ``rate_scale_dps`` defaults to 26 deg/s, the critical rate-tracking error the Limit-DAgger
    gate uses on ``thesis56`` (``pilotclone.learn.critical``: the smallest phase limit, the
    10th percentile of the largest errors the expert recovers from).
    """

    rate_scale_dps: float = 26.0
    success_bonus: float = 100.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_scale_dps) and self.rate_scale_dps > 0):
            raise EnvError(f"rate_scale_dps must be a positive number, got {self.rate_scale_dps}")
        if not (math.isfinite(self.success_bonus) and self.success_bonus >= 0):
            raise EnvError(f"success_bonus must be a number >= 0, got {self.success_bonus}")


def draw_trim_point(
    rng: np.random.Generator, options: Mapping[str, Any] | None = None
) -> tuple[float, float]:
    """(speed ft/s, altitude ft) of a reset: uniform in :data:`ENVELOPE_SPEED_FPS` x
    :data:`ENVELOPE_ALTITUDE_FT` from ``rng``, unless ``options`` gives ``speed_fps`` and/or
    ``altitude_ft``. Both numbers are always drawn (speed first), so an option never shifts
    the random stream of later resets."""
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(RESET_OPTIONS))
    if unknown:
        raise EnvError(f"unknown reset option(s) {unknown}; valid: {', '.join(RESET_OPTIONS)}")
    speed = float(rng.uniform(*ENVELOPE_SPEED_FPS))
    altitude = float(rng.uniform(*ENVELOPE_ALTITUDE_FT))
    out = {"speed_fps": speed, "altitude_ft": altitude}
    for k in RESET_OPTIONS:
        if opts.get(k) is not None:
            try:
                v = float(opts[k])
            except (TypeError, ValueError):
                raise EnvError(f"reset option {k} must be a number, got {opts[k]!r}") from None
            if not math.isfinite(v):
                raise EnvError(f"reset option {k} must be finite, got {v}")
            out[k] = v
    return out["speed_fps"], out["altitude_ft"]


class _PerAircraftTimes(np.ndarray):
    """A float array (B,) that also takes, under a boolean mask, a value of the whole batch's
    shape (the masked entries of it).

    :meth:`SplitS.advance` is written for one clock shared by the batch (``t`` a float): it
    stores ``self._t_recovery[done] = t``. With each aircraft's own clock (``t`` (B,), what a
    batch of independently reset episodes needs) that assignment picks each one's own time;
    every other use of ``t`` in the phase machine is elementwise already.
    """

    def __setitem__(self, key: Any, value: Any) -> None:
        if (
            isinstance(key, np.ndarray)
            and key.dtype == np.bool_
            and np.shape(value) == self.shape == key.shape
        ):
            value = np.asarray(value)[key]
        super().__setitem__(key, value)


def env_expert(expert: str | None = None, checkpoint: Any = None) -> str:
    """The canonical name of the environment's expert: ``expert`` as given, or the one a
    policy ``checkpoint`` (path or loaded) was trained on (its flight context's), or the
    default ``ndi``. Only NDI experts (any load-factor limit) define the reward: the INDI
    expert is refused here, as is a checkpoint of an INDI expert without an explicit
    ``expert``."""
    from pilotclone.sim.experts import parse_expert

    from_checkpoint = expert is None and checkpoint is not None
    if from_checkpoint:
        from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint
        from pilotclone.policy.context import context_of

        ck = checkpoint if isinstance(checkpoint, PolicyCheckpoint) else load_checkpoint(checkpoint)
        recorded = context_of(ck).get("expert")
        expert = str(recorded) if recorded else None
    where = f"the checkpoint's expert {expert!r}" if from_checkpoint else f"expert {expert!r}"
    try:
        who = parse_expert("ndi" if expert is None else expert)
    except ValueError as e:
        raise EnvError(f"{where}: {e}") from None
    if who.kind != "ndi":
        hint = "; give expert='ndi' to score this policy against it" if from_checkpoint else ""
        raise EnvError(
            f"{where}: the environment's reward and verdict reference is the guided NDI expert "
            f"(it needs the model's equations); valid: ndi or ndi:max-g=G{hint}"
        )
    return who.name


def _per_aircraft_clock(expert: ExpertPilot) -> None:
    m = expert.maneuver
    if not isinstance(getattr(m, "_t_recovery", None), np.ndarray):
        raise AssertionError(
            "SplitS no longer keeps _t_recovery: update pilotclone.envs.core for per-aircraft "
            "clocks"
        )
    m._t_recovery = m._t_recovery.view(_PerAircraftTimes)


def _splice(main: object, fresh: object, rows: np.ndarray, n: int) -> None:
    """Copy every per-aircraft array of ``fresh`` (a batch of ``rows.size``) into ``rows`` of
    the same array of ``main`` (a batch of ``n``): a partial reset of a batched object that
    only knows how to reset the whole batch."""
    for name, new in vars(fresh).items():
        if not isinstance(new, np.ndarray) or new.ndim == 0 or new.shape[0] != rows.size:
            continue
        old = getattr(main, name, None)
        if isinstance(old, np.ndarray) and old.shape == (n, *new.shape[1:]):
            old[rows] = new


def _scaling(scaler: Any, n_features: int) -> tuple[Array, Array] | None:
    """(low, 1 / span) of a :class:`~pilotclone.data.windows.MinMaxScaler` (as the runtime
    precomputes them), or None without one."""
    if scaler is None:
        return None
    low = np.asarray(getattr(scaler, "low", None), dtype=np.float64)
    high = np.asarray(getattr(scaler, "high", None), dtype=np.float64)
    if low.shape != (n_features,) or high.shape != (n_features,):
        raise EnvError(
            f"scaler must have low and high of shape ({n_features},) for the feature set, got "
            f"{low.shape} and {high.shape}"
        )
    span = np.where(high > low, high - low, 1.0)
    return low, 1.0 / span


@dataclass
class StepResult:
    """What one batched step gave, per aircraft (n,): ``reward``, ``terminated``,
    ``truncated``; for those whose episode ended, their verdict and why it ended."""

    reward: Array
    terminated: np.ndarray
    truncated: np.ndarray
    verdicts: dict[int, ManeuverVerdict | None] = field(default_factory=dict)
    reasons: dict[int, str] = field(default_factory=dict)
    success: dict[int, bool] = field(default_factory=dict)

    @property
    def ended(self) -> np.ndarray:
        return self.terminated | self.truncated

    def end_info(self, i: int) -> dict[str, Any]:
        """The info keys of an ended episode: ``success``, ``end_reason``, ``verdict`` (the
        :class:`ManeuverVerdict`; None after a departure)."""
        return {
            "success": self.success[i],
            "end_reason": self.reasons[i],
            "verdict": self.verdicts[i],
        }


class SplitSBatch:
    """``n`` Split-S episodes on one batched aircraft (see the module docstring).

    Parameters
    ----------
    n:
        Number of aircraft (episodes) in the batch.
    aircraft, xcg:
        The aircraft by name (``pilotclone.aircraft.get_aircraft``) and its centre of gravity.
    feature_set, window, scaler:
        Observation: the features of ``feature_set`` (``pilotclone.data.features``), the last
        ``window`` samples of them (1: the current vector), min-max scaled by ``scaler`` (a
        ``MinMaxScaler``, e.g. a policy checkpoint's) or in physical units without one.
    reward, criteria:
        :class:`RewardConfig` and the verdict's :class:`SplitSCriteria`.
    expert:
        The guided expert that labels the states and defines the reward: ``ndi`` (8.5 g) or
        ``ndi:max-g=G`` (:func:`env_expert`).
    n_samples:
        Samples of an episode, the reset's included (the time limit is ``n_samples - 1``
        steps of 0.04 s; default the demonstrations' 705 samples, 28.2 s).
    """

    def __init__(
        self,
        n: int,
        *,
        aircraft: str = "f16",
        xcg: float = 0.35,
        feature_set: str = "dcm24",
        window: int = 1,
        scaler: Any = None,
        reward: RewardConfig | None = None,
        criteria: SplitSCriteria | None = None,
        n_samples: int = N_SAMPLES,
        expert: str = "ndi",
    ) -> None:
        self.expert_name = env_expert(expert)
        if not (isinstance(n, int | np.integer) and n >= 1):
            raise EnvError(f"the number of aircraft must be an integer >= 1, got {n!r}")
        if not (isinstance(window, int | np.integer) and window >= 1):
            raise EnvError(f"window must be an integer >= 1 (samples), got {window!r}")
        if not (isinstance(n_samples, int | np.integer) and n_samples >= 2):
            raise EnvError(f"n_samples must be an integer >= 2, got {n_samples!r}")
        self.n = int(n)
        self.aircraft = get_aircraft(aircraft, xcg=xcg)
        if not hasattr(self.aircraft, "derivatives_and_load_factor"):
            raise EnvError(
                f"aircraft {aircraft!r} has no derivatives_and_load_factor: the guided expert "
                "(NDI) that defines the reward needs the model's derivatives"
            )
        self.limits = self.aircraft.control_limits
        self.feature_set = feature_set
        self.features = feature_names(feature_set)
        self.window = int(window)
        self._scale = _scaling(scaler, len(self.features))
        self.reward_config = reward or RewardConfig()
        self.criteria = criteria or SplitSCriteria()
        self.n_samples = int(n_samples)
        self.max_steps = self.n_samples - 1
        self.dt = SAMPLE_DT_S
        self.substeps = SUBSTEPS
        #: sample times, as :func:`~pilotclone.sim.rollout.rollout` gives them to the pilot
        self.time_s = np.arange(self.n_samples) * self.dt
        # the expert's rate loop: w' = K (w_ref - w), exact over one sample period (as the
        # Limit-DAgger gate's guided reference, pilotclone.sim.gate)
        k = np.asarray(NDIConfig().bandwidth_rps, dtype=np.float64)
        self._decay = np.exp(-k * self.dt)
        c = self.criteria
        self._settle_offsets = np.arange(int(math.ceil(c.settle_window_s / self.dt)) + 2)
        b, f = self.n, len(self.features)
        self.expert: ExpertPilot | None = None
        self.tracker = OnlineSplitSTracker(b, c)
        self.x0 = np.zeros((b, 13))
        self.u0 = np.zeros((b, 4))
        self.steps = np.zeros(b, dtype=np.int64)
        self.done = np.ones(b, dtype=bool)
        self.hist_x = np.full((b, self.n_samples, 13), np.nan)
        self.hist_nz = np.full((b, self.n_samples), np.nan)
        self._phi = np.zeros(b)
        self._psi = np.zeros(b)
        self._model = np.zeros((b, 3))
        self.reference = np.zeros((b, 3))
        self.label = np.zeros((b, 4))
        self.phase = np.zeros(b, dtype=np.int64)
        self.rate_error_dps = np.zeros(b)
        self.buf = np.zeros((b, self.window, f), dtype=np.float32)
        self.trim_speed_fps = np.zeros(b)
        self.trim_altitude_ft = np.zeros(b)

    # --- observation ------------------------------------------------------------------------
    @property
    def observation_shape(self) -> tuple[int, ...]:
        f = len(self.features)
        return (f,) if self.window == 1 else (self.window, f)

    def observation(self) -> np.ndarray:
        """Observations of the batch (n, *observation_shape), float32, a copy."""
        return (self.buf[:, 0] if self.window == 1 else self.buf).copy()

    @property
    def expert_action(self) -> Array:
        """The expert's command at each aircraft's current state, normalised as an action."""
        return self.limits.normalise(self.label)

    def _features(self, t: Array, x: Array, u: Array, nz: Array, x0: Array) -> np.ndarray:
        """Scaled features (k, F) float32 of states whose phi and psi are continuous."""
        with np.errstate(over="ignore", invalid="ignore"):
            f = compute_features(self.feature_set, x, self.limits.normalise(u), nz, t, x0)
            if self._scale is not None:
                f = (f - self._scale[0]) * self._scale[1]
        return np.clip(f, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

    # --- reset ------------------------------------------------------------------------------
    def reset_rows(
        self,
        rows: np.ndarray,
        speeds_fps: Array,
        altitudes_ft: Array,
        *,
        ask_expert: bool = True,
    ) -> None:
        """Start new episodes for aircraft ``rows`` (indices) at the trim points (speed,
        altitude): trimmed in one batched solve, the expert reset and asked at time 0 — or,
        with ``ask_expert=False``, asked by the caller's next :meth:`query` of the whole
        batch (rows that have not been asked at their current state yet)."""
        rows = np.asarray(rows, dtype=np.int64).ravel()
        speeds = np.asarray(speeds_fps, dtype=np.float64).ravel()
        altitudes = np.asarray(altitudes_ft, dtype=np.float64).ravel()
        if rows.size == 0:
            return
        if speeds.shape != rows.shape or altitudes.shape != rows.shape:
            raise EnvError(
                f"one speed and one altitude per reset row: {rows.size} rows, "
                f"{speeds.size} speeds, {altitudes.size} altitudes"
            )
        if rows.min() < 0 or rows.max() >= self.n or np.unique(rows).size != rows.size:
            raise EnvError(f"reset rows must be distinct indices in 0..{self.n - 1}")
        order = np.argsort(rows)
        rows, speeds, altitudes = rows[order], speeds[order], altitudes[order]
        trims = self.aircraft.trim_batch(speeds, altitudes)
        x0r = np.stack([tp.state for tp in trims])
        u0r = np.stack([tp.controls for tp in trims])
        full = rows.size == self.n
        if self.expert is None and not full:
            raise EnvError("the first reset must start every aircraft of the batch")
        if full:
            self.x0[rows], self.u0[rows] = x0r, u0r
            self.aircraft.reset(self.x0, self.u0)
        else:
            x, u = np.array(self.aircraft.state), np.array(self.aircraft.controls)
            x[rows], u[rows] = x0r, u0r
            self.x0[rows], self.u0[rows] = x0r, u0r
            self.aircraft.reset(x, u)
        u_applied = np.array(self.aircraft.controls)[rows]
        nz = self.aircraft.load_factor[rows]
        fresh = guided_expert(self.aircraft, self.expert_name)
        fresh.reset(trims)
        _per_aircraft_clock(fresh)
        t0 = np.zeros(rows.size)
        if ask_expert:
            label = fresh.act(t0, x0r, u_applied)
        if full:
            self.expert = fresh
        else:
            assert self.expert is not None
            for mine, new in (
                (self.expert, fresh),
                (self.expert.maneuver, fresh.maneuver),
                (self.expert.controller, fresh.controller),
            ):
                _splice(mine, new, rows, self.n)
        if ask_expert:
            self.reference[rows] = fresh.reference_rates
            self.label[rows] = label
            self.phase[rows] = fresh.phase
        self.steps[rows] = 0
        self.done[rows] = False
        self.hist_x[rows, 0] = x0r
        self.hist_nz[rows, 0] = nz
        self._phi[rows], self._psi[rows] = x0r[:, 3], x0r[:, 5]
        self._model[rows] = x0r[:, 6:9]
        self.rate_error_dps[rows] = 0.0
        self.trim_speed_fps[rows] = [tp.speed_fps for tp in trims]
        self.trim_altitude_ft[rows] = [tp.altitude_ft for tp in trims]
        self.buf[rows] = self._features(t0, x0r, u_applied, nz, x0r)[:, None, :]
        self.tracker.reset(rows)
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        self.tracker.update(mask, self.time_s[self.steps], np.array(self.aircraft.state))

    # --- step -------------------------------------------------------------------------------
    def check_actions(self, actions: Any, active: np.ndarray) -> Array:
        """Actions (n, 4) as float64, refused with the rows named when not finite."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n, 4):
            raise EnvError(
                f"actions must have shape ({self.n}, 4) (throttle 0..1, elevator, aileron, "
                f"rudder -1..1), got {a.shape}"
            )
        bad = np.flatnonzero(active & ~np.isfinite(a).all(axis=1))
        if bad.size:
            raise EnvError(
                f"actions must be finite; NaN or inf in rows {bad[:10].tolist()} "
                "(throttle 0..1, surfaces -1..1 of their limits)"
            )
        return a

    def step(self, actions: Any, active: np.ndarray) -> StepResult:
        """Advance the ``active`` aircraft (n,) bool by one sample period under normalised
        ``actions`` (n, 4) (clipped to the action box); the others hold their controls and
        are not counted (they are about to be reset). Call :meth:`query` afterwards."""
        if np.any(active & self.done):
            rows = np.flatnonzero(active & self.done)[:10].tolist()
            raise EnvError(f"episodes of rows {rows} have ended; reset them before stepping")
        a = self.check_actions(actions, active)
        lim = self.limits
        cmd = lim.clip(lim.denormalise(np.clip(a, ACTION_LOW, ACTION_HIGH)))
        all_active = bool(active.all())
        if not all_active:
            cmd = np.where(active[:, None], cmd, self.aircraft.controls)
        alive = np.ones(self.n, dtype=bool)
        x = _advance(
            self.aircraft, cmd, self.dt / self.substeps, self.substeps, alive, self.x0, self.u0
        )
        u = np.array(self.aircraft.controls)
        nz = self.aircraft.load_factor
        self.steps[active] += 1
        steps = self.steps
        t = self.time_s[steps]
        c = self.criteria
        with np.errstate(invalid="ignore", over="ignore"):
            finite = alive & np.isfinite(x).all(axis=1) & np.isfinite(nz)
            vt, alpha = x[:, 0], x[:, 1]
            physical = (
                (vt > PHYSICAL_SPEED_FPS[0])
                & (vt < PHYSICAL_SPEED_FPS[1])
                & (np.abs(alpha) < PHYSICAL_ALPHA_RAD)
            )
            a_deg = np.degrees(alpha)
            envelope = (
                (nz <= c.n_max_g)
                & (a_deg <= c.alpha_range_deg[1])
                & (a_deg >= c.alpha_range_deg[0])
                & (x[:, 11] >= c.min_altitude_ft)
            )
        departed = active & ~(finite & physical & envelope)
        ok = active & finite
        # the flight so far, for the verdict (a diverged sample is NaN, as in a rollout)
        rows = slice(None) if all_active else np.flatnonzero(active)
        idx = np.arange(self.n)[rows]
        self.hist_x[idx, steps[idx]] = np.where(finite[:, None], x, np.nan)[rows]
        self.hist_nz[idx, steps[idx]] = np.where(finite, nz, np.nan)[rows]
        # observation: the features of the new sample shifted into each window
        self._phi = np.where(ok, continuous_angle(self._phi, x[:, 3]), self._phi)
        self._psi = np.where(ok, continuous_angle(self._psi, x[:, 5]), self._psi)
        xc = x.copy()
        xc[:, 3], xc[:, 5] = self._phi, self._psi
        f = self._features(t, xc, u, nz, self.x0)
        if bool(ok.all()):
            if self.window > 1:
                self.buf[:, :-1] = self.buf[:, 1:]
            self.buf[:, -1] = f
        else:
            k = np.flatnonzero(ok)
            if self.window > 1:
                self.buf[k, :-1] = self.buf[k, 1:]
            self.buf[k, -1] = f[k]
        # tracking reward against the expert's reference through its rate loop's dynamics
        act2 = active[:, None]
        self._model = np.where(
            act2, self._decay * self._model + (1.0 - self._decay) * self.reference, self._model
        )
        with np.errstate(invalid="ignore", over="ignore"):
            err = np.degrees(np.linalg.norm(x[:, 6:9] - self._model, axis=1))
        err = np.where(finite & np.isfinite(err), err, np.inf)
        self.rate_error_dps = np.where(active, err, self.rate_error_dps)
        cost = 1.0 - np.exp(-((err / self.reward_config.rate_scale_dps) ** 2))
        reward = np.where(active, -cost, 0.0)
        # the end: departure, the verdict decided, or the time limit
        self.tracker.update(ok, t, x)
        decided = np.zeros(self.n, dtype=bool)
        cand = np.flatnonzero(ok & ~departed & self.tracker.finished)
        if cand.size:
            decided[cand[self._end_state_ok(cand, x[cand], t[cand])]] = True
        at_limit = active & ~departed & ~decided & (steps >= self.max_steps)
        ended = np.flatnonzero(departed | decided | at_limit)
        res = StepResult(reward, departed | decided, at_limit)
        for i in ended.tolist():
            k = int(steps[i])
            if departed[i]:
                # a departure fails one of the verdict's criteria by definition (or leaves the
                # model's physical range): no verdict is computed (flight() gives it)
                res.verdicts[i], res.success[i] = None, False
                res.reasons[i] = _departure_reason(x[i], float(nz[i]), bool(finite[i]), c)
                reward[i] -= float(self.max_steps - k)
                continue
            v = assess_split_s(*self.flight(i), c)
            success = bool(v.success)
            res.verdicts[i], res.success[i] = v, success
            if decided[i]:
                res.reasons[i] = (
                    "verdict: success"
                    if success
                    else ("verdict: failed (" + ", ".join(v.failed()) + ")")
                )
            else:
                res.reasons[i] = "time limit"
            if success:
                reward[i] += self.reward_config.success_bonus
            elif not at_limit[i]:
                reward[i] -= float(self.max_steps - k)
        self.done[ended] = True
        return res

    def _end_state_ok(self, rows: np.ndarray, x: Array, t: Array) -> np.ndarray:
        """Whether the end state of ``rows`` (finished by the tracker) is within the verdict's
        end-state limits: heading change, final bank, pitch, flight-path angle and the body
        rates over the last ``settle_window_s``. Only then is the verdict asked (and final)."""
        c = self.criteria
        with np.errstate(invalid="ignore"):
            dpsi = np.abs(np.degrees(self._psi[rows] - self.x0[rows, 5]))
            phi = np.degrees(np.arctan2(np.sin(x[:, 3]), np.cos(x[:, 3])))
            theta = np.degrees(x[:, 4])
            gamma = np.degrees(flight_path_angle(x))
            j = self.steps[rows, None] - self._settle_offsets[None, :]
            jj = np.clip(j, 0, None)
            last = (j >= 0) & (self.time_s[jj] >= t[:, None] - c.settle_window_s - 1e-9)
            rates = np.degrees(np.abs(self.hist_x[rows[:, None], jj, 6:9])).max(axis=-1)
            rate = np.where(last, rates, 0.0).max(axis=1)
        return (
            (np.abs(dpsi - c.heading_change_deg) <= c.heading_tol_deg)
            & (np.abs(phi) <= c.final_phi_deg)
            & (np.abs(theta) <= c.final_theta_deg)
            & (np.abs(gamma) <= c.final_gamma_deg)
            & (rate <= c.max_final_rate_dps)
        )

    def flight(self, i: int) -> tuple[Array, Array, Array]:
        """Time (T,), states (T, 13) and load factor (T,) of aircraft ``i``'s episode so far
        (its last one, once ended): what :func:`assess_split_s` takes. A sample where the
        simulation diverged is NaN."""
        k = int(self.steps[i]) + 1
        return self.time_s[:k], self.hist_x[i, :k].copy(), self.hist_nz[i, :k].copy()

    # --- the expert at the new states -------------------------------------------------------
    def query(self) -> None:
        """Ask the expert at every aircraft's current state and time (its phase machine
        advances on the flown states): the reference the next step's reward is measured
        against and the expert's command (``expert_action``)."""
        assert self.expert is not None
        t = self.time_s[self.steps]
        self.label = np.array(
            self.expert.act(t, np.array(self.aircraft.state), np.array(self.aircraft.controls))
        )
        self.reference = np.array(self.expert.reference_rates)
        self.phase = np.asarray(self.expert.phase, dtype=np.int64).copy()

    # --- per-aircraft info ------------------------------------------------------------------
    def info(self, i: int, *, reset: bool = False) -> dict[str, Any]:
        """The info dict of aircraft ``i`` (what the single environment returns)."""
        out: dict[str, Any] = {
            "time_s": float(self.time_s[self.steps[i]]),
            "expert_action": self.expert_action[i].copy(),
            "rate_error_dps": float(self.rate_error_dps[i]),
            "expert_phase": int(self.phase[i]),
        }
        if reset:
            out["trim_speed_fps"] = float(self.trim_speed_fps[i])
            out["trim_altitude_ft"] = float(self.trim_altitude_ft[i])
        return out


def _departure_reason(x: Array, nz: float, finite: bool, c: SplitSCriteria) -> str:
    """Why an aircraft departed, in words with the value and the limit."""
    if not finite:
        return "departure: non-finite state (the simulation diverged)"
    vt, a_deg = float(x[0]), math.degrees(float(x[1]))
    if not PHYSICAL_SPEED_FPS[0] < vt < PHYSICAL_SPEED_FPS[1]:
        return (
            f"departure: speed {vt:.0f} ft/s outside the physical range "
            f"{PHYSICAL_SPEED_FPS[0]:g}..{PHYSICAL_SPEED_FPS[1]:g} ft/s"
        )
    if nz > c.n_max_g:
        return f"departure: load factor {nz:.2f} g over {c.n_max_g:g} g"
    lo, hi = c.alpha_range_deg
    if not lo <= a_deg <= hi:
        return f"departure: alpha {a_deg:.1f} deg outside {lo:g}..{hi:g} deg"
    return f"departure: altitude {float(x[11]):.0f} ft below {c.min_altitude_ft:g} ft"


#: The default feature set and window of the observation.
DEFAULT_FEATURE_SET = "dcm24"
DEFAULT_WINDOW = 1


def observation_settings(
    feature_set: str | None = None,
    window: int | None = None,
    scaler: Any = None,
    checkpoint: Any = None,
) -> tuple[str, int, Any]:
    """(feature set, window, scaler) of the observation: as given (defaults
    :data:`DEFAULT_FEATURE_SET`, :data:`DEFAULT_WINDOW`, no scaler), or those a policy
    ``checkpoint`` (a path or a loaded :class:`~pilotclone.policy.checkpoint.PolicyCheckpoint`)
    was trained with, so that the observation is exactly the learned pilot's input."""
    if checkpoint is None:
        return (
            DEFAULT_FEATURE_SET if feature_set is None else feature_set,
            DEFAULT_WINDOW if window is None else window,
            scaler,
        )
    from pilotclone.policy.checkpoint import PolicyCheckpoint, load_checkpoint

    ck = checkpoint if isinstance(checkpoint, PolicyCheckpoint) else load_checkpoint(checkpoint)
    cfg = ck.config
    if feature_set is not None and feature_set != cfg.feature_set:
        raise EnvError(
            f"the checkpoint was trained on feature set {cfg.feature_set!r}, asked for "
            f"{feature_set!r}; leave feature_set out to use the checkpoint's"
        )
    if window is not None and window != cfg.window:
        raise EnvError(
            f"the checkpoint reads windows of {cfg.window} samples, asked for {window}; leave "
            "window out to use the checkpoint's"
        )
    if scaler is not None:
        raise EnvError("give a checkpoint or a scaler, not both (the checkpoint has its own)")
    return cfg.feature_set, cfg.window, ck.scaler
