"""The Split-S for ``N`` aircraft at once: a :class:`gymnasium.vector.VectorEnv` whose step
is one batched call for the whole batch.

:class:`SplitSVectorEnv` behaves as ``gymnasium.vector.SyncVectorEnv`` over ``N``
:class:`~pilotclone.envs.env.SplitSEnv` with the same seeds (same observations, rewards,
terminations, truncations and infos; ``tests/envs`` checks it), but advances all aircraft
together: one batched NDI expert, the batched RK4 of the aircraft, batched features and
tracker; no subprocess and no Python loop over the aircraft while stepping. Python loops over
aircraft remain only where an episode ends (its verdict, from the project's per-run
:func:`~pilotclone.maneuvers.split_s.assess_split_s`) or starts (each sub-environment's own
random generator draws its trim point; the trim itself is one batched solve).

Autoreset: ``"next_step"`` (Gymnasium's default: the step after an episode ended resets that
sub-environment and returns its first observation with reward 0) or ``"same_step"`` (the
ending step returns the next episode's first observation; the last one is in
``info["final_obs"]``, its info in ``info["final_info"]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pilotclone.envs.core import (
    EnvError,
    RewardConfig,
    SplitSBatch,
    draw_trim_point,
    env_expert,
    observation_settings,
)
from pilotclone.envs.env import action_space, check_render_mode, observation_space
from pilotclone.maneuvers.split_s import SplitSCriteria
from pilotclone.sim.rollout import N_SAMPLES

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    """An :class:`AutoresetMode`, by member, value ("NextStep") or name ("next_step")."""
    found: AutoresetMode | None = None
    if isinstance(mode, AutoresetMode):
        found = mode
    elif isinstance(mode, str):
        by_value = {m.value.lower(): m for m in AutoresetMode}
        by_name = {m.name.lower(): m for m in AutoresetMode}
        found = by_value.get(mode.lower()) or by_name.get(mode.lower())
    if found not in _MODES:
        valid = ", ".join(f"{m.value!r} ({m.name.lower()!r})" for m in _MODES)
        raise EnvError(f"autoreset_mode {mode!r} is not supported; valid: {valid}")
    assert found is not None
    return found


class SplitSVectorEnv(VectorEnv):
    """``num_envs`` Split-S episodes stepped in one batched call (see the module docstring).

    Takes the keyword arguments of :class:`~pilotclone.envs.env.SplitSEnv` and
    ``autoreset_mode`` (``AutoresetMode.NEXT_STEP``, the default, or ``SAME_STEP``; also by
    value, "NextStep", or name, "next_step"). ``reset(seed=s)`` seeds sub-environment
    ``i`` with ``s + i`` (a list gives one seed each), as ``SyncVectorEnv`` does; ``options``
    may give ``speed_fps`` / ``altitude_ft`` as one number for all or an array of ``num_envs``
    (NaN: drawn), and ``reset_mask`` (bool ``(num_envs,)``) to reset only some.
    """

    def __init__(
        self,
        num_envs: int,
        *,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        aircraft: str = "f16",
        xcg: float = 0.35,
        feature_set: str | None = None,
        window: int | None = None,
        scaler: Any = None,
        checkpoint: Any = None,
        reward: RewardConfig | None = None,
        criteria: SplitSCriteria | None = None,
        n_samples: int = N_SAMPLES,
        expert: str | None = None,
    ) -> None:
        check_render_mode(render_mode)
        mode = _autoreset_mode(autoreset_mode)
        fs, win, sc = observation_settings(feature_set, window, scaler, checkpoint)
        self.core = SplitSBatch(
            num_envs,
            aircraft=aircraft,
            xcg=xcg,
            feature_set=fs,
            window=win,
            scaler=sc,
            reward=reward,
            criteria=criteria,
            n_samples=n_samples,
            expert=env_expert(expert, checkpoint),
        )
        self.num_envs = self.core.n
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {"render_modes": [], "render_fps": 25, "autoreset_mode": mode}
        self.single_action_space = action_space()
        self.single_observation_space = observation_space(self.core.observation_shape)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    @property
    def feature_names(self) -> tuple[str, ...]:
        return self.core.features

    # --- reset ------------------------------------------------------------------------------
    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, int | np.integer):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise EnvError(
                f"a list of seeds must have one per sub-environment ({self.num_envs}), got "
                f"{len(seeds)}"
            )
        return seeds

    def _option_rows(self, options: dict[str, Any], rows: np.ndarray) -> list[dict[str, Any]]:
        """Per-row reset options from numbers or (num_envs,) arrays (NaN: draw)."""
        per_row: list[dict[str, Any]] = [{} for _ in rows]
        for key, value in options.items():
            if value is None or np.ndim(value) == 0:
                for d in per_row:
                    d[key] = value  # checked by draw_trim_point
                continue
            try:
                v = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise EnvError(f"reset option {key} must be numbers, got {value!r}") from None
            if v.ndim == 0:
                for d in per_row:
                    d[key] = value
                continue
            if v.shape != (self.num_envs,):
                raise EnvError(
                    f"reset option {key} must be a number or an array of {self.num_envs} "
                    f"(one per sub-environment), got shape {v.shape}"
                )
            for d, i in zip(per_row, rows):
                d[key] = None if np.isnan(v[i]) else float(v[i])
        return per_row

    def _reset_rows(
        self, rows: np.ndarray, options: dict[str, Any] | None = None, *, ask_expert: bool = True
    ) -> None:
        opts = self._option_rows(dict(options or {}), rows) if options else [{}] * rows.size
        points = []
        for i, o in zip(rows.tolist(), opts):
            rng = self._rngs[i]
            if rng is None:
                rng, _ = seeding.np_random()
                self._rngs[i] = rng
            points.append(draw_trim_point(rng, o))
        speeds, altitudes = np.array(points, dtype=np.float64).reshape(-1, 2).T
        self.core.reset_rows(rows, speeds, altitudes, ask_expert=ask_expert)

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            rows = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_ or not mask.any():
                raise EnvError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},) "
                    "with at least one True"
                )
            if not self._started and not mask.all():
                raise EnvError("the first reset must reset every sub-environment")
            rows = np.flatnonzero(mask)
        for i in rows.tolist():
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
        self._reset_rows(rows, options)
        self._started = True
        self._autoreset[rows] = False
        shown = np.zeros(self.num_envs, dtype=bool)
        shown[rows] = True
        return self.core.observation(), self._infos(shown, shown)

    # --- step -------------------------------------------------------------------------------
    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise EnvError("call reset() before step()")
        core = self.core
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            starting = self._autoreset.copy()
            res = core.step(actions, ~starting)
            if starting.any():  # the expert is asked at their trim states with the others
                self._reset_rows(np.flatnonzero(starting), ask_expert=False)
            core.query()
            infos = self._infos(np.ones(self.num_envs, dtype=bool), starting)
            for i in np.flatnonzero(res.ended).tolist():
                infos = self._add_info(infos, res.end_info(i), i)
            self._autoreset = res.ended.copy()
            obs = core.observation()
        else:
            res = core.step(actions, np.ones(self.num_envs, dtype=bool))
            core.query()
            ended = np.flatnonzero(res.ended)
            infos: dict[str, Any] = {}
            if ended.size:
                final_obs = core.observation()
                for i in ended.tolist():
                    last = {
                        "final_obs": final_obs[i],
                        "final_info": {**core.info(i), **res.end_info(i)},
                    }
                    infos = self._add_info(infos, last, i)
                self._reset_rows(ended)
            started = np.zeros(self.num_envs, dtype=bool)
            started[ended] = True
            infos.update(self._infos(np.ones(self.num_envs, dtype=bool), started))
            obs = core.observation()
        return obs, res.reward.copy(), res.terminated.copy(), res.truncated.copy(), infos

    def _infos(self, shown: np.ndarray, started: np.ndarray) -> dict[str, Any]:
        """The per-step info keys of the ``shown`` sub-environments, and the trim point of
        those ``started`` this call, laid out as ``VectorEnv._add_info`` lays out the single
        environment's infos (an array per key and a ``_key`` mask; zero where not shown)."""
        core = self.core

        def masked(values: np.ndarray, where: np.ndarray) -> np.ndarray:
            out = np.zeros_like(values)
            out[where] = values[where]
            return out

        keys: dict[str, np.ndarray] = {
            "time_s": core.time_s[core.steps],
            "expert_action": core.expert_action,
            "rate_error_dps": core.rate_error_dps.copy(),
            "expert_phase": core.phase.astype(np.int64),
        }
        out: dict[str, Any] = {}
        for k, v in keys.items():
            out[k] = masked(v, shown)
            out[f"_{k}"] = shown.copy()
        if started.any():
            out["trim_speed_fps"] = masked(core.trim_speed_fps, started)
            out["_trim_speed_fps"] = started.copy()
            out["trim_altitude_ft"] = masked(core.trim_altitude_ft, started)
            out["_trim_altitude_ft"] = started.copy()
        return out
