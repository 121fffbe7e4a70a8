"""Composite LSTM autoencoder (after Srivastava et al., 2015; thesis Sec. 3.1.2).

An LSTM encoder reads the window (B, W, F); its last hidden state ``z`` (B, H) is the
representation. A decoder LSTM, fed ``z`` at every step, reconstructs the window in reversed
order (B, W, F) through a linear layer. The prediction branch, a stack of LSTM layers run
for one step from ``z`` (cells from zero state) and a dense head, emits the four commands
normalised: throttle in 0..1 (sigmoid), surfaces in -1..1 of their limits (tanh). Transfer
learning trains only the last LSTM of the prediction branch and the head
(``trainable_for_transfer``).

The prediction branch runs one step, not W: at run time the cost per control step is the
encoder's W steps alone (see ``benchmarks/bench_policy.py``).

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

import torch
from torch import nn


@dataclass(frozen=True)
class PolicyConfig:
    """Sizes and training options of the learned pilot (validated on construction)."""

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

    def __post_init__(self) -> None:
        for name in (
            "window",
            "hidden",
            "encoder_layers",
            "pred_hidden",
            "pred_layers",
            "batch_size",
            "max_epochs",
            "patience",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"PolicyConfig.{name} must be an integer >= 1, got {v!r}")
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


class PolicyEnsemble(nn.Module):
    """``members`` composite LSTM autoencoders of one config flown as one pilot: the commands
    (and the reconstruction) are the members' means. Weights are named ``members.I.NAME``."""

    def __init__(self, n_features: int, config: PolicyConfig, members: int) -> None:
        super().__init__()
        if not (isinstance(members, int) and members >= 2):
            raise ValueError(f"an ensemble needs an integer >= 2 members, got {members!r}")
        self.n_features = n_features
        self.window = config.window
        self.members = nn.ModuleList(
            CompositeLSTMAutoencoder(n_features, config) for _ in range(members)
        )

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
        return CompositeLSTMAutoencoder(n_features, config)
    return PolicyEnsemble(n_features, config, members)
