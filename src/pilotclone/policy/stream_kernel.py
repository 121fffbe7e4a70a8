"""The compiled step of :class:`~pilotclone.policy.model.TCNStream`: one call per sample.

A step of the causal convolution at batch 1 is about 30 numpy calls on (1, 64) arrays, each
costing its call overhead rather than its arithmetic; compiled, the whole step (input layer,
residual blocks with their ring buffers, dense layers, head) is one call. Shapes: B aircraft,
F features, C channels, K residual blocks, L dense layers padded to P units, all float32.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def _elu_inplace(x: np.ndarray) -> None:  # pragma: no cover - compiled
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if x[i, j] < 0.0:
                x[i, j] = np.expm1(x[i, j])


@njit(cache=True, error_model="numpy")
def tcn_step(
    f, w_in, b_in, taps, b_taps, mix, b_mix, ring, offs, lens, ptr, cat, dense_w, dense_b,
    head_w, head_b, out,
):  # fmt: skip  # pragma: no cover - compiled
    """Advance every aircraft by one sample and write its normalised commands.

    ``f`` (B, F) the scaled features; ``w_in`` (F, C), ``b_in`` (C,); ``taps`` (K, 2C, C)
    each block's kernel over [input at t - d, input at t], ``b_taps`` (K, C), ``mix`` (K, C,
    C), ``b_mix`` (K, C); ``ring`` (sum of the dilations, B, C) the blocks' past inputs, block
    k's ``lens[k]`` slots from ``offs[k]``, its oldest at ``ptr[k]`` (advanced here); ``cat``
    (B, 2C) scratch; ``dense_w`` (L, P, P), ``dense_b`` (L, P), ``head_w`` (P, 4) zero-padded
    (ELU(0) = 0 keeps the padding zero); ``out`` (B, 4): sigmoid of the throttle, tanh of the
    surfaces.
    """
    h = np.dot(f, w_in)
    h += b_in
    c = h.shape[1]
    for k in range(taps.shape[0]):
        slot = offs[k] + ptr[k]
        cat[:, :c] = ring[slot]
        cat[:, c:] = h
        y = np.dot(cat, taps[k])
        y += b_taps[k]
        ring[slot] = h  # the oldest input (t - d) read, this sample's stored in its place
        ptr[k] = (ptr[k] + 1) % lens[k]
        _elu_inplace(y)
        h += np.dot(y, mix[k])
        h += b_mix[k]
    p = head_w.shape[0]
    if p > c:  # the dense layers wider than the channels
        hp = np.zeros((h.shape[0], p), dtype=h.dtype)
        hp[:, :c] = h
        h = hp
    for k in range(dense_w.shape[0]):
        h = np.dot(h, dense_w[k])
        h += dense_b[k]
        _elu_inplace(h)
    raw = np.dot(h, head_w)
    raw += head_b
    for i in range(raw.shape[0]):
        out[i, 0] = 0.5 * (1.0 + np.tanh(0.5 * raw[i, 0]))  # the sigmoid, without overflow
        for j in range(1, raw.shape[1]):
            out[i, j] = np.tanh(raw[i, j])
