"""The Split-S as a Gymnasium environment: one aircraft, one episode per trim point.

``gymnasium.make("pilotclone/SplitS-F16-v0")`` (after ``import pilotclone.envs``) builds a
:class:`SplitSEnv`. Observation, action, reward and the end of an episode are described in
``docs/environments.md`` and :mod:`pilotclone.envs.core`, which this class shares with the
vector environment (:mod:`pilotclone.envs.vector`): it is a batch of one.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pilotclone.envs.core import (
    ACTION_HIGH,
    ACTION_LOW,
    OBS_LIMIT,
    EnvError,
    RewardConfig,
    SplitSBatch,
    draw_trim_point,
    env_expert,
    observation_settings,
)
from pilotclone.maneuvers.split_s import SplitSCriteria
from pilotclone.sim.rollout import N_SAMPLES


def action_space() -> spaces.Box:
    """Normalised commands: throttle 0..1, elevator, aileron, rudder -1..1 of their limits."""
    return spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)


def observation_space(shape: tuple[int, ...]) -> spaces.Box:
    """Features (float32), saturated at +-:data:`~pilotclone.envs.core.OBS_LIMIT`."""
    return spaces.Box(-OBS_LIMIT, OBS_LIMIT, shape=shape, dtype=np.float32)


def check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None:
        raise EnvError(
            f"render_mode {render_mode!r} is not supported; valid: None (fly with "
            "`pilotclone.evaluate` or save the flight to look at it)"
        )


class SplitSEnv(gym.Env[np.ndarray, np.ndarray]):
    """One aircraft flying the Split-S from a trim point, scored against the guided expert.

    Keyword arguments (all optional): ``aircraft`` ("f16"), ``xcg`` (0.35), ``feature_set``
    ("dcm24"), ``window`` (1: the current feature vector; W: the last W samples, shape
    (W, F)), ``scaler`` (a ``MinMaxScaler``: scaled features) or ``checkpoint`` (a policy
    file or training run: its feature set, window and scaler, so that observations are its
    network's input), ``reward`` (:class:`~pilotclone.envs.core.RewardConfig`), ``criteria``
    (the verdict's :class:`~pilotclone.maneuvers.split_s.SplitSCriteria`), ``n_samples``
    (705: the time limit is 704 steps of 0.04 s).

    ``reset(seed=..., options={"speed_fps": ..., "altitude_ft": ...})`` trims the aircraft
    there (each option not given is drawn uniformly from 600-900 ft/s, 10,000-20,000 ft).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 25}

    def __init__(
        self,
        *,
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
        self.render_mode = render_mode
        fs, win, sc = observation_settings(feature_set, window, scaler, checkpoint)
        self.core = SplitSBatch(
            1,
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
        self.action_space = action_space()
        self.observation_space = observation_space(self.core.observation_shape)
        self._active = np.ones(1, dtype=bool)
        self._started = False

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of the observation's features (its last axis)."""
        return self.core.features

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        speed, altitude = draw_trim_point(self.np_random, options)
        self.core.reset_rows(np.zeros(1, dtype=np.int64), [speed], [altitude])
        self._started = True
        return self.core.observation()[0], self.core.info(0, reset=True)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise EnvError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise EnvError(
                f"the action must have shape (4,) (throttle 0..1, elevator, aileron, rudder "
                f"-1..1), got {a.shape}"
            )
        if self.core.done[0]:
            raise EnvError("the episode has ended (terminated or truncated); call reset()")
        res = self.core.step(a[None, :], self._active)
        self.core.query()
        info = self.core.info(0)
        if res.ended[0]:
            info.update(res.end_info(0))
        return (
            self.core.observation()[0],
            float(res.reward[0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            info,
        )
