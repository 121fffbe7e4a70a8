"""The learned pilot at run time: batched, stateful rolling window, one forward pass per step.

At ``reset`` each aircraft's window is filled with the features of its trim state (time 0),
exactly as training pads each run. Each ``act`` computes the features of the current state and
the controls actually applied, shifts them into the window, and runs the encoder and the
prediction branch for the whole batch. Commands come back in the aircraft's units.

The window handling is backend-neutral (:class:`WindowedPilot`); a backend supplies only the
forward pass from the windows (B, W, F) float32 of min-max-scaled features to the normalised
commands (B, 4): :class:`PolicyPilot` runs the torch network under ``torch.inference_mode``,
:class:`pilotclone.policy.onnx.OnnxPilot` an exported ONNX model on onnxruntime. Both fly
the same features, the same windows and the same command mapping.

Reading either kind of policy file and building its pilot is :mod:`pilotclone.policy.loading`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch

from pilotclone.aircraft.base import Array, ControlLimits, TrimPoint
from pilotclone.data.features import compute_features, continuous_angle
from pilotclone.data.windows import MinMaxScaler
from pilotclone.policy.checkpoint import PolicyCheckpoint


class WindowedPilot:
    """Pilot protocol over a learned policy: features, rolling windows, command mapping.

    ``feature_set``/``features`` name the policy's inputs, ``window`` its window length and
    ``scaler`` the min-max scaling it was trained with; ``limits`` are the aircraft's control
    limits (commands are mapped from normalised units to them and clipped); ``load_factor_fn``
    returns the aircraft's load factor (B,) for the ``an`` feature (the steady-flight value
    ``cos theta cos phi`` when none is given). Subclasses implement :meth:`_infer`.
    """

    name = "policy"
    #: Which library runs the network (set by each backend).
    backend = "none"

    def __init__(
        self,
        feature_set: str,
        features: Sequence[str],
        window: int,
        scaler: MinMaxScaler,
        limits: ControlLimits,
        *,
        load_factor_fn: Callable[[], Array] | None = None,
    ) -> None:
        self.feature_set = feature_set
        self.window = window
        self.scaler = scaler
        self.limits = limits
        span = np.where(scaler.high > scaler.low, scaler.high - scaler.low, 1.0)
        self._lo, self._inv_span = scaler.low, 1.0 / span
        self._load_factor_fn = load_factor_fn
        self._buf = np.zeros((0, window, len(features)), dtype=np.float32)
        self._x0 = np.zeros((0, 13))
        self._phi = np.zeros(0)
        self._psi = np.zeros(0)
        self._b = 0

    def _infer(self, windows: np.ndarray) -> Array:
        """Normalised commands (B, 4) for windows (B, W, F) float32 (the backend's part)."""
        raise NotImplementedError

    def reset(self, trims: list[TrimPoint]) -> None:
        x0 = np.stack([tp.state for tp in trims])
        u0 = np.stack([tp.controls for tp in trims])
        self._b = x0.shape[0]
        self._x0 = x0.copy()
        self._phi, self._psi = x0[:, 3].copy(), x0[:, 5].copy()
        f0 = self._features(0.0, x0, u0, self._load_factor(x0))
        self._buf = np.repeat(f0[:, None, :], self.window, axis=1).astype(np.float32)

    def _load_factor(self, x: Array) -> Array:
        if self._load_factor_fn is not None:
            return np.asarray(self._load_factor_fn(), dtype=np.float64)
        return np.cos(x[:, 4]) * np.cos(x[:, 3])  # steady-flight value when none is given

    def _features(self, t: float, x: Array, u: Array, an: Array) -> Array:
        xc = np.array(x, dtype=np.float64, copy=True)
        xc[:, 3], xc[:, 5] = self._phi, self._psi
        f = compute_features(self.feature_set, xc, self.limits.normalise(u), an, t, self._x0)
        return (f - self._lo) * self._inv_span  # MinMaxScaler.transform, span precomputed

    def observe(self, t: float, x: Array, u: Array, an: Array) -> None:
        """Shift the features of (t, x, u, an) into each aircraft's window."""
        self._phi = continuous_angle(self._phi, x[:, 3])
        self._psi = continuous_angle(self._psi, x[:, 5])
        with np.errstate(over="ignore", invalid="ignore"):
            f = self._features(t, x, u, an)
        # a departed aircraft's features can exceed float32; saturate them (NaN stays NaN)
        f = np.clip(f, -1e30, 1e30).astype(np.float32)
        self._buf[:, :-1] = self._buf[:, 1:]
        self._buf[:, -1] = f

    def forward_window(self) -> Array:
        """Normalised commands (B, 4) for the current windows."""
        return np.asarray(self._infer(self._buf), dtype=np.float64)

    def act(self, t: float, x: Array, u: Array) -> Array:
        if t > 0.0:
            self.observe(t, x, u, self._load_factor(x))
        return self.limits.clip(self.limits.denormalise(self.forward_window()))

    @property
    def windows(self) -> Array:
        return self._buf

    @property
    def reference_rates(self) -> Array:
        return np.full((self._b, 3), np.nan)

    @property
    def maneuver_rates(self) -> Array:
        return np.full((self._b, 3), np.nan)

    @property
    def phase(self) -> np.ndarray:
        return np.full(self._b, -1, dtype=np.int8)

    @property
    def finished(self) -> np.ndarray:
        return np.ones(self._b, dtype=bool)


class PolicyPilot(WindowedPilot):
    """Pilot protocol over a trained :class:`CompositeLSTMAutoencoder`, run by torch.

    ``threads``: torch's intra-op threads for the forward pass (left as they are when None).
    """

    backend = "torch"

    def __init__(
        self,
        ckpt: PolicyCheckpoint,
        limits: ControlLimits,
        *,
        threads: int | None = None,
        load_factor_fn: Callable[[], Array] | None = None,
    ) -> None:
        super().__init__(
            ckpt.config.feature_set,
            ckpt.features,
            ckpt.config.window,
            ckpt.scaler,
            limits,
            load_factor_fn=load_factor_fn,
        )
        self.ckpt = ckpt
        self.model = ckpt.build()
        self.threads = threads
        #: a network that runs one sample at a time (``stream``) is stepped incrementally
        self._stream = None

    def reset(self, trims: list[TrimPoint]) -> None:
        super().reset(trims)
        if hasattr(self.model, "stream"):
            self._set_threads()
            self._stream = self.model.stream(torch.from_numpy(self._buf))

    def observe(self, t: float, x: Array, u: Array, an: Array) -> None:
        super().observe(t, x, u, an)
        if self._stream is not None:
            self._stream.push(self._buf[:, -1])

    def _set_threads(self) -> None:
        if self.threads is not None and torch.get_num_threads() != self.threads:
            torch.set_num_threads(self.threads)

    @classmethod
    def for_aircraft(cls, ckpt: PolicyCheckpoint, aircraft, **kwargs) -> PolicyPilot:
        """The pilot for an aircraft object: its limits, and its load factor as the ``an``
        feature (an external simulator passes ``limits`` and ``load_factor_fn`` instead)."""
        return cls(
            ckpt, aircraft.control_limits, load_factor_fn=lambda: aircraft.load_factor, **kwargs
        )

    def _infer(self, windows: np.ndarray) -> Array:
        if self._stream is not None and windows is self._buf:
            return self._stream.commands()
        self._set_threads()
        with torch.inference_mode():
            y = self.model.act(torch.from_numpy(windows))
        return y.numpy()
