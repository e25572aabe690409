"""A regression model for streams: the same MLP as the dynamics model, on z-scored features and targets.

The online methods, the mixture and MAML all work on ``Transitions``; a stream example (x, y)
travels as one with ``obs`` = x (N, D), an empty ``action`` (N, 0) and ``next_obs`` = y (N, T).
Nothing here knows of MuJoCo or the CLI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.functional import Params
from mole_cli.learning.model import mlp
from mole_cli.learning.transitions import Transitions

#: Hidden widths of a stream model (two layers: streams are low-dimensional tables).
STREAM_HIDDEN = (64, 64)


@dataclass(frozen=True)
class RegressorConfig:
    in_dim: int
    out_dim: int = 1
    hidden_sizes: tuple[int, ...] = STREAM_HIDDEN

    def __post_init__(self) -> None:
        if self.in_dim < 1 or self.out_dim < 1 or any(h < 1 for h in self.hidden_sizes):
            raise MoleError(f"a regressor needs positive widths, got in {self.in_dim}, out {self.out_dim}, "
                            f"hidden {self.hidden_sizes}")

    def layer_sizes(self) -> tuple[int, ...]:
        return (self.in_dim, *self.hidden_sizes, self.out_dim)

    def to_dict(self) -> dict:
        return {"in_dim": self.in_dim, "out_dim": self.out_dim, "hidden_sizes": list(self.hidden_sizes)}

    @classmethod
    def from_dict(cls, d: dict) -> "RegressorConfig":
        return cls(int(d["in_dim"]), int(d["out_dim"]), tuple(int(h) for h in d["hidden_sizes"]))


def init_regressor(config: RegressorConfig, generator: torch.Generator) -> Params:
    """Fresh float32 weights, ``nn.Linear``'s default init (uniform ±1/sqrt(fan_in))."""
    params: Params = {}
    sizes = config.layer_sizes()
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        bound = 1.0 / math.sqrt(fan_in)
        for name, shape in ((f"l{i}.weight", (fan_out, fan_in)), (f"l{i}.bias", (fan_out,))):
            params[name] = (torch.rand(shape, generator=generator) * 2.0 - 1.0) * bound
    return params


@dataclass
class Regressor:
    """Config + z-scoring around :func:`mlp`; every method takes the params explicitly."""

    config: RegressorConfig
    x_mean: Tensor
    x_std: Tensor
    y_mean: Tensor
    y_std: Tensor

    @classmethod
    def fit_scaling(cls, config: RegressorConfig, x: np.ndarray, y: np.ndarray) -> "Regressor":
        """Scaling from training data. Shapes: x (N, D), y (N, T)."""
        def stats(a: np.ndarray) -> tuple[Tensor, Tensor]:
            t = torch.as_tensor(a, dtype=torch.float32)
            return t.mean(0), t.std(0).clamp_min(1e-6)

        (xm, xs), (ym, ys) = stats(x), stats(y)
        return cls(config, xm, xs, ym, ys)

    def predict_normalised(self, params: Params, x: Tensor) -> Tensor:
        return mlp(params, (x - self.x_mean) / self.x_std)

    def predict(self, params: Params, x: Tensor) -> Tensor:
        """Shapes: x (..., D) -> (..., T), in the target's units."""
        return self.predict_normalised(params, x) * self.y_std + self.y_mean

    def loss(self, params: Params, batch: Transitions) -> Tensor:
        """Mean squared error on z-scored targets (a ``LossFn``); ``batch.obs`` holds x, ``next_obs`` y."""
        return (self.predict_normalised(params, batch.obs) - (batch.next_obs - self.y_mean) / self.y_std).square().mean()

    def tensors(self) -> dict[str, Tensor]:
        return {"x_mean": self.x_mean, "x_std": self.x_std, "y_mean": self.y_mean, "y_std": self.y_std}


def as_transitions(x: np.ndarray | Tensor, y: np.ndarray | Tensor) -> Transitions:
    """Examples as the ``Transitions`` the online methods take. Shapes: x (N, D), y (N, T)."""
    xt = torch.as_tensor(x, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    return Transitions(xt, xt.new_zeros((*xt.shape[:-1], 0)), yt)
