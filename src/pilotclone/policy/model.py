"""Composite LSTM autoencoder (after Srivastava et al., 2015; thesis Sec. 3.1.2).

An LSTM encoder reads the window (B, W, F); its last hidden state ``z`` (B, H) is the
representation. A decoder LSTM, fed ``z`` at every step, reconstructs the window in reversed
order (B, W, F) through a linear layer. The prediction branch, a stack of LSTM layers run
for one step from ``z`` (cells from zero state) and a dense head, emits the four commands
normalised: throttle in 0..1 (sigmoid), surfaces in -1..1 of their limits (tanh). Transfer
learning trains only the last LSTM of the prediction branch and the head
(``trainable_for_transfer``).

The prediction branch runs one step, not W: at run time the cost per control step is the
encoder's W steps alone.

:class:`CausalTCN` (``network = "tcn"``) is the second network behind the same interface: a
stack of dilated causal convolutions (kernel 2, residual; Bai, Kolter & Koltun 2018, "An
Empirical Evaluation of Generic Convolutional and Recurrent Networks for Sequence Modeling")
whose receptive field is exactly the window W, followed by a pointwise dense head. On a window
(B, W, F) it emits the commands of the window's newest sample, as the autoencoder does; on a
longer stretch of one run (B, L + W - 1, F) it emits the commands of all L windows ending in
it at once (:meth:`CausalTCN.sequence`), every sample computed once instead of once per
window. That is what makes its training cheap: ``learn.bc`` trains it on chunks of
consecutive windows. It has no reconstruction branch (``recon_weight`` does not apply).

:class:`PolicyEnsemble` flies several such networks trained on the same features, window and
scaling (e.g. independent Limit-DAgger loops of different seeds) as one: its commands are the
mean of the members' normalised commands. Averaging independently trained networks cancels
part of each one's error (the variance term of the imitation error), which is what a learned
pilot needs where the margin is small: the Split-S's 9-g verdict limit is 0.5 g above the
expert's own 8.5-g protection. ThriftyDAgger (Hoque et al. 2021) uses the same mean of an
ensemble as its learner's action.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from torch import nn

#: The networks a policy can be (``PolicyConfig.network``).
NETWORKS = ("lstm-ae", "tcn")


@dataclass(frozen=True)
class PolicyConfig:
    """Sizes and training options of the learned pilot (validated on construction).

    ``network``: ``lstm-ae`` (the thesis' composite LSTM autoencoder: ``hidden`` x
    ``encoder_layers`` encoder, ``pred_layers`` x ``pred_hidden`` prediction LSTM cells) or
    ``tcn`` (:class:`CausalTCN`: ``hidden`` channels, ``pred_layers`` x ``pred_hidden`` dense
    head; ``encoder_layers`` and ``recon_weight`` unused). ``chunk``: windows per training
    chunk of the ``tcn`` (consecutive windows of one run computed together); a batch holds
    about ``batch_size`` windows.
    """

    network: str = "lstm-ae"
    feature_set: str = "thesis18"
    window: int = 50
    hidden: int = 64
    encoder_layers: int = 1
    pred_hidden: int = 64
    pred_layers: int = 2
    recon_weight: float = 0.1
    lr: float = 1e-3
    batch_size: int = 256
    max_epochs: int = 40
    patience: int = 6
    seed: int = 0
    split_seed: int = 0
    include_failed: bool = False
    #: extra weight of the elevator's loss on samples flown above ``limit_weight_from_g``
    #: (the load factor of the window's newest sample): there a small elevator error is a
    #: large load-factor error (0: every sample weighs the same, the thesis)
    limit_weight: float = 0.0
    limit_weight_from_g: float = 8.0
    chunk: int = 64
    #: windows drawn for each epoch from the training set (None: every window once, the
    #: thesis); drawn without replacement, seeded, the newest round's weighing ``newest_weight``
    #: times the others'
    epoch_windows: int | None = None
    newest_weight: float = 1.0
    #: the kept weights are an exponential moving average of the trained ones, ``ema`` per
    #: optimiser step (0: the trained weights themselves, the thesis)
    ema: float = 0.0

    def __post_init__(self) -> None:
        if self.network not in NETWORKS:
            raise ValueError(
                f"PolicyConfig.network: unknown network {self.network!r}; valid: "
                + ", ".join(NETWORKS)
            )
        for name in (
            "window",
            "hidden",
            "encoder_layers",
            "pred_hidden",
            "pred_layers",
            "batch_size",
            "max_epochs",
            "patience",
            "chunk",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"PolicyConfig.{name} must be an integer >= 1, got {v!r}")
        if self.epoch_windows is not None and not (
            isinstance(self.epoch_windows, int) and self.epoch_windows >= 1
        ):
            raise ValueError(
                "PolicyConfig.epoch_windows (the window budget of an epoch) must be an integer "
                f">= 1, or None for every window, got {self.epoch_windows!r}"
            )
        if not (1.0 <= self.newest_weight <= 1000.0):
            raise ValueError(
                f"PolicyConfig.newest_weight must lie in [1, 1000], got {self.newest_weight}"
            )
        if not (0.0 <= self.ema < 1.0):
            raise ValueError(f"PolicyConfig.ema must lie in [0, 1), got {self.ema}")
        if not self.recon_weight >= 0 or not self.lr > 0:
            raise ValueError("PolicyConfig: recon_weight must be >= 0 and lr > 0")
        if not (0.0 <= self.limit_weight < float("inf")):
            raise ValueError(
                f"PolicyConfig.limit_weight must be a finite number >= 0, got {self.limit_weight}"
            )
        if not (1.0 < self.limit_weight_from_g < 20.0):
            raise ValueError(
                "PolicyConfig.limit_weight_from_g must lie in (1, 20) g, got "
                f"{self.limit_weight_from_g}"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def field_names(cls) -> set[str]:
        return {f.name for f in fields(cls)}


class CompositeLSTMAutoencoder(nn.Module):
    def __init__(self, n_features: int, config: PolicyConfig) -> None:
        super().__init__()
        c = config
        self.n_features = n_features
        self.window = c.window
        self.encoder = nn.LSTM(n_features, c.hidden, c.encoder_layers, batch_first=True)
        self.decoder = nn.LSTM(c.hidden, c.hidden, 1, batch_first=True)
        self.reconstruct_head = nn.Linear(c.hidden, n_features)
        sizes = [c.hidden] + [c.pred_hidden] * c.pred_layers
        # one step from zero state: an LSTM cell per layer (an nn.LSTM call for a single step
        # costs several times more on the CPU, and this branch runs once per control step)
        self.predictor = nn.ModuleList(
            nn.LSTMCell(sizes[i], sizes[i + 1]) for i in range(c.pred_layers)
        )
        self.head = nn.Linear(c.pred_hidden, 4)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        _, (h, _) = self.encoder(x)
        return h[-1]

    def predict_from(self, z: torch.Tensor) -> torch.Tensor:
        y = z
        for cell in self.predictor:
            y, _ = cell(y)
        raw = self.head(y)
        return torch.cat([torch.sigmoid(raw[:, :1]), torch.tanh(raw[:, 1:])], dim=1)

    def reconstruct(self, z: torch.Tensor, length: int) -> torch.Tensor:
        y, _ = self.decoder(z[:, None, :].expand(-1, length, -1))
        return self.reconstruct_head(y)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Commands (B, 4) and the reversed-window reconstruction (B, W, F) of windows x."""
        z = self.encode(x)
        return self.predict_from(z), self.reconstruct(z, x.shape[1])

    def act(self, x: torch.Tensor) -> torch.Tensor:
        """Commands only (no reconstruction): what flies."""
        return self.predict_from(self.encode(x))

    def flying_parameters(self) -> list[nn.Parameter]:
        """The parameters on the path that flies (no decoder, no reconstruction head)."""
        return [*self.encoder.parameters(), *self.predictor.parameters(), *self.head.parameters()]

    def trainable_for_transfer(self) -> list[nn.Parameter]:
        """Freeze all but the prediction branch's last LSTM and the dense head; return those."""
        for p in self.parameters():
            p.requires_grad_(False)
        keep = [*self.predictor[-1].parameters(), *self.head.parameters()]
        for p in keep:
            p.requires_grad_(True)
        return keep


#: the TCN's activation (docs/networks.md: elu is as cheap as relu on this CPU, tanh and gelu
#: are not)
_ACT = nn.functional.elu


def tcn_dilations(window: int) -> tuple[int, ...]:
    """Dilations of kernel-2 causal convolutions whose receptive field is exactly ``window``
    samples: doubling (1, 2, 4, ...) while they fit, the remainder last (50: 1, 2, 4, 8, 16,
    18); ``1 + sum(dilations) == window``."""
    out, left, d = [], window - 1, 1
    while left > 0:
        step = min(d, left)
        out.append(step)
        left -= step
        d *= 2
    return tuple(out)


class CausalTCN(nn.Module):
    """Dilated causal convolutions over the window, receptive field exactly ``window``.

    Input features (B, T, F) with T >= W; :meth:`sequence` gives the normalised commands
    (B, T - W + 1, 4) of every window of W consecutive samples in it (output j: the window
    ending at sample j + W - 1); :meth:`act` those of the newest window (B, 4). Each residual
    block is ``h[t] + mix(elu(conv_d(h)[t]))`` with ``conv_d`` a kernel-2 convolution of
    dilation d over samples t - d and t (no padding: the sequence shortens by d per block).
    """

    def __init__(self, n_features: int, config: PolicyConfig) -> None:
        super().__init__()
        c = config
        self.n_features = n_features
        self.window = c.window
        self.dilations = tcn_dilations(c.window)
        self.inp = nn.Conv1d(n_features, c.hidden, 1)
        self.convs = nn.ModuleList(
            nn.Conv1d(c.hidden, c.hidden, 2, dilation=d) for d in self.dilations
        )
        self.mixes = nn.ModuleList(nn.Conv1d(c.hidden, c.hidden, 1) for _ in self.dilations)
        sizes = [c.hidden] + [c.pred_hidden] * c.pred_layers
        self.dense = nn.ModuleList(
            nn.Conv1d(sizes[i], sizes[i + 1], 1) for i in range(c.pred_layers)
        )
        self.head = nn.Conv1d(c.pred_hidden if c.pred_layers else c.hidden, 4, 1)

    def _trunk(self, x: torch.Tensor) -> torch.Tensor:
        h = self.inp(x.transpose(1, 2))
        for d, conv, mix in zip(self.dilations, self.convs, self.mixes):
            h = h[..., d:] + mix(_ACT(conv(h)))
        for layer in self.dense:
            h = _ACT(layer(h))
        return h

    def sequence(self, x: torch.Tensor) -> torch.Tensor:
        """Commands (B, T - W + 1, 4) of every window in x (B, T, F)."""
        raw = self.head(self._trunk(x)).transpose(1, 2)
        return torch.cat([torch.sigmoid(raw[..., :1]), torch.tanh(raw[..., 1:])], dim=-1)

    def act(self, x: torch.Tensor) -> torch.Tensor:
        """Commands (B, 4) of the newest window of x (B, T >= W, F): what flies."""
        return self.sequence(x[:, -self.window :])[:, -1]

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Commands (B, 4) and an empty reconstruction (B, 0, F): no decoder."""
        return self.act(x), x[:, :0]

    def stream(self, window: torch.Tensor) -> TCNStream:
        """A step-wise evaluator started from the windows (B, W, F): see :class:`TCNStream`."""
        return TCNStream(self, window)

    def flying_parameters(self) -> list[nn.Parameter]:
        return list(self.parameters())

    def trainable_for_transfer(self) -> list[nn.Parameter]:
        """Freeze all but the last residual block and the dense head; return those."""
        for p in self.parameters():
            p.requires_grad_(False)
        keep = [
            *self.convs[-1].parameters(),
            *self.mixes[-1].parameters(),
            *self.dense.parameters(),
            *self.head.parameters(),
        ]
        for p in keep:
            p.requires_grad_(True)
        return keep


class TCNStream:
    """:class:`CausalTCN` one sample at a time, in float32: each residual block keeps the
    inputs of its last ``d`` samples (a ring buffer), so a step computes one output per block
    instead of the whole window again; :meth:`commands` equals ``net.act`` on the window of
    the last W samples pushed (to float32 rounding). Started from the windows (B, W, F) the
    pilot holds at reset. The step is one compiled call
    (:func:`pilotclone.policy.stream_kernel.tcn_step`)."""

    def __init__(self, net: CausalTCN, window: torch.Tensor) -> None:
        def np32(t: torch.Tensor) -> np.ndarray:
            return np.ascontiguousarray(t.detach().numpy(), dtype=np.float32)

        def mat(conv: nn.Conv1d, tap: int = 0) -> np.ndarray:  # (in, out) of a kernel tap
            return np32(conv.weight[..., tap].T)

        c = net.inp.out_channels
        self._w_in, self._b_in = mat(net.inp), np32(net.inp.bias)
        # each block's two taps as one (2C, C) matrix over [input at t - d, input at t]
        self._taps = np.stack([np.concatenate([mat(v, 0), mat(v, 1)]) for v in net.convs])
        self._b_taps = np.stack([np32(v.bias) for v in net.convs])
        self._mix = np.stack([mat(m) for m in net.mixes])
        self._b_mix = np.stack([np32(m.bias) for m in net.mixes])
        # dense layers and head zero-padded to one width P
        widths = [c] + [d.out_channels for d in net.dense]
        p = max(widths)
        self._dense_w = np.zeros((len(net.dense), p, p), dtype=np.float32)
        self._dense_b = np.zeros((len(net.dense), p), dtype=np.float32)
        for k, d in enumerate(net.dense):
            self._dense_w[k, : d.in_channels, : d.out_channels] = mat(d)
            self._dense_b[k, : d.out_channels] = np32(d.bias)
        self._head_w = np.zeros((p, 4), dtype=np.float32)  # PolicyConfig: one dense layer or more
        self._head_w[: widths[-1]] = mat(net.head)
        self._head_b = np32(net.head.bias)
        lens = np.array(net.dilations, dtype=np.int64)
        self._lens, self._offs = lens, np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        with torch.inference_mode():
            h = net.inp(window.transpose(1, 2))
            bufs = []
            for d, conv, mix in zip(net.dilations, net.convs, net.mixes):
                bufs.append(np32(h[..., -d:].permute(2, 0, 1)))  # (d, B, C), oldest first
                h = h[..., d:] + mix(_ACT(conv(h)))
            for layer in net.dense:
                h = _ACT(layer(h))
            raw = net.head(h[..., -1:])[..., 0]
            out = torch.cat([torch.sigmoid(raw[:, :1]), torch.tanh(raw[:, 1:])], dim=1)
        b = window.shape[0]
        self._ring = np.ascontiguousarray(np.concatenate(bufs))  # (sum d, B, C)
        self._ptr = np.zeros(len(lens), dtype=np.int64)
        self._cat = np.empty((b, 2 * c), dtype=np.float32)
        self._out = np32(out)

    def push(self, features: np.ndarray) -> None:
        """Advance by one sample: the scaled features (B, F) float32 of the newest sample
        (a departed aircraft's saturated features give saturated or NaN commands, quietly)."""
        from pilotclone.policy.stream_kernel import tcn_step

        f = np.ascontiguousarray(features, dtype=np.float32)
        tcn_step(
            f, self._w_in, self._b_in, self._taps, self._b_taps, self._mix, self._b_mix,
            self._ring, self._offs, self._lens, self._ptr, self._cat, self._dense_w,
            self._dense_b, self._head_w, self._head_b, self._out,
        )  # fmt: skip

    def commands(self) -> np.ndarray:
        """Normalised commands (B, 4) float32 of the newest window (a copy)."""
        return self._out.copy()


class PolicyEnsemble(nn.Module):
    """``members`` composite LSTM autoencoders of one config flown as one pilot: the commands
    (and the reconstruction) are the members' means. Weights are named ``members.I.NAME``."""

    def __init__(self, n_features: int, config: PolicyConfig, members: int) -> None:
        super().__init__()
        if not (isinstance(members, int) and members >= 2):
            raise ValueError(f"an ensemble needs an integer >= 2 members, got {members!r}")
        self.n_features = n_features
        self.window = config.window
        self.members = nn.ModuleList(_network(n_features, config) for _ in range(members))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        outs = [m(x) for m in self.members]
        pred = torch.stack([o[0] for o in outs]).mean(dim=0)
        rec = torch.stack([o[1] for o in outs]).mean(dim=0)
        return pred, rec

    def act(self, x: torch.Tensor) -> torch.Tensor:
        """The mean of the members' normalised commands (B, 4)."""
        return torch.stack([m.act(x) for m in self.members]).mean(dim=0)

    def flying_parameters(self) -> list[nn.Parameter]:
        return [p for m in self.members for p in m.flying_parameters()]


def build_model(n_features: int, config: PolicyConfig, members: int = 1) -> nn.Module:
    """One network (``members == 1``) or an ensemble of ``members`` networks."""
    if members == 1:
        return _network(n_features, config)
    return PolicyEnsemble(n_features, config, members)


def network_of(state_dict: dict[str, torch.Tensor]) -> str | None:
    """Which network's weights ``state_dict`` holds (one network or an ensemble's), by the
    names of its first layer; None when it is neither."""
    names = {k.split(".", 2)[2] if k.startswith("members.") else k for k in state_dict}
    if any(n.startswith("encoder.") for n in names):
        return "lstm-ae"
    if any(n.startswith("inp.") for n in names):
        return "tcn"
    return None


def _network(n_features: int, config: PolicyConfig) -> nn.Module:
    cls = {"lstm-ae": CompositeLSTMAutoencoder, "tcn": CausalTCN}[config.network]
    return cls(n_features, config)
