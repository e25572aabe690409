"""The dynamics model f_θ(s, a) -> Δs (paper Sec. 6 (2), appendix "Hyperparameters").

An MLP (paper: 3 hidden layers of 500, ReLU) maps z-scored inputs [s_kept, a] to z-scored state
deltas. Each transition is an independent Gaussian with mean f_θ(s, a) and a constant variance
σ² on the normalised targets, so the negative log-likelihood is a scaled mean squared error.
Parameters are an explicit ``dict[str, Tensor]`` (``l0.weight``, ``l0.bias``, ...) so MAML, the
online mixture and ``torch.func`` can differentiate, adapt and stack them; the network itself is
the pure function :func:`mlp`.

Absolute positions (root x, COM x) are not network inputs: the caller names them and passes the
indices of the observation columns to keep (``ModelConfig.input_keep``). Normalisation
statistics come from all aggregated training data (docs/REFERENCE.md) and are saved with the weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.functional import LossFn, Params
from mole_cli.learning.transitions import Transitions

STD_FLOOR = 1e-8  # smallest std used to z-score a column (a constant column maps to 0)


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the dynamics model; everything needed to rebuild it from a file."""

    obs_dim: int  # S, observation size
    action_dim: int  # A, action size
    hidden_sizes: tuple[int, ...] = (500, 500, 500)  # hidden widths, ReLU (paper: 3 x 500)
    input_keep: tuple[int, ...] | None = None  # obs columns fed to the net; None = all
    sigma2: float = 1.0  # constant Gaussian variance on normalised Δs

    def __post_init__(self) -> None:
        if self.obs_dim < 1 or self.action_dim < 0:
            raise MoleError(f"model dims need obs_dim >= 1 and action_dim >= 0; got obs_dim={self.obs_dim}, "
                            f"action_dim={self.action_dim}")
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        if any(h < 1 for h in self.hidden_sizes):
            raise MoleError(f"hidden sizes must be positive; got {list(self.hidden_sizes)}")
        keep = tuple(range(self.obs_dim)) if self.input_keep is None else tuple(int(i) for i in self.input_keep)
        if len(set(keep)) != len(keep) or any(not 0 <= i < self.obs_dim for i in keep):
            raise MoleError(f"input_keep must be distinct indices in [0, {self.obs_dim}); got {list(keep)}")
        object.__setattr__(self, "input_keep", keep)
        if not (self.sigma2 > 0 and math.isfinite(self.sigma2)):
            raise MoleError(f"sigma2 must be a positive number; got {self.sigma2}")

    @property
    def in_dim(self) -> int:
        """Network input width: kept obs columns plus the action."""
        return len(self.input_keep) + self.action_dim  # type: ignore[arg-type]

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """Widths from input to output, e.g. (25, 500, 500, 500, 21)."""
        return (self.in_dim, *self.hidden_sizes, self.obs_dim)

    def param_shapes(self) -> dict[str, tuple[int, ...]]:
        """The exact shape of every parameter, keyed as in :func:`init_params`."""
        sizes = self.layer_sizes
        shapes: dict[str, tuple[int, ...]] = {}
        for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
            shapes[f"l{i}.weight"] = (fan_out, fan_in)
            shapes[f"l{i}.bias"] = (fan_out,)
        return shapes

    def to_dict(self) -> dict:
        return {"obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "hidden_sizes": list(self.hidden_sizes), "input_keep": list(self.input_keep),  # type: ignore[arg-type]
                "sigma2": self.sigma2}

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        """Inverse of :meth:`to_dict`; raises KeyError/TypeError/ValueError/MoleError on bad input."""
        return cls(obs_dim=int(d["obs_dim"]), action_dim=int(d["action_dim"]),
                   hidden_sizes=tuple(int(h) for h in d["hidden_sizes"]),
                   input_keep=tuple(int(i) for i in d["input_keep"]), sigma2=float(d["sigma2"]))


def features(obs: Tensor, action: Tensor, keep: Tensor | None) -> Tensor:
    """Shapes: obs (..., S), action (..., A) -> (..., S_kept + A)."""
    kept = obs if keep is None else obs.index_select(-1, keep)
    return torch.cat([kept, action], dim=-1)


@dataclass
class Normaliser:
    """Z-score statistics of network inputs [s_kept, a] and of targets Δs.

    Shapes: in_mean, in_std (S_kept + A,); out_mean, out_std (S,).
    """

    in_mean: Tensor
    in_std: Tensor
    out_mean: Tensor
    out_std: Tensor

    TENSOR_NAMES = ("in_mean", "in_std", "out_mean", "out_std")

    @classmethod
    def fit(cls, data: Transitions, config: ModelConfig) -> "Normaliser":
        """Statistics over every transition in ``data`` (any leading dims), std floored at 1e-8.

        Shapes: data obs (..., N, S), action (..., N, A).
        """
        obs = data.obs.reshape(-1, data.obs.shape[-1]).double()
        if obs.shape[0] < 1:
            raise MoleError("cannot fit the normaliser on an empty data set")
        action = data.action.reshape(-1, data.action.shape[-1]).double()
        delta = data.next_obs.reshape(-1, data.next_obs.shape[-1]).double() - obs
        x = features(obs, action, _keep_index(config, obs.device))
        # Population std (not unbiased) so the training data maps to exactly std 1.
        stats = (x.mean(0), x.std(0, correction=0).clamp_min(STD_FLOOR),
                 delta.mean(0), delta.std(0, correction=0).clamp_min(STD_FLOOR))
        return cls(*(s.float() for s in stats))

    @classmethod
    def identity(cls, config: ModelConfig, device: torch.device | str | None = None) -> "Normaliser":
        """Mean 0, std 1: a model that has not seen data yet."""
        d_in, d_out = config.in_dim, config.obs_dim
        return cls(torch.zeros(d_in, device=device), torch.ones(d_in, device=device),
                   torch.zeros(d_out, device=device), torch.ones(d_out, device=device))

    def normalise_input(self, x: Tensor) -> Tensor:
        """Shapes: (..., S_kept + A) -> same."""
        return (x - self.in_mean) / self.in_std

    def normalise_target(self, delta: Tensor) -> Tensor:
        """Shapes: (..., S) -> same."""
        return (delta - self.out_mean) / self.out_std

    def denormalise_target(self, z: Tensor) -> Tensor:
        """Shapes: (..., S) -> same."""
        return z * self.out_std + self.out_mean

    def tensors(self) -> dict[str, Tensor]:
        return {name: getattr(self, name) for name in self.TENSOR_NAMES}

    def to(self, device: torch.device | str) -> "Normaliser":
        return Normaliser(**{k: v.to(device) for k, v in self.tensors().items()})


def _keep_index(config: ModelConfig, device: torch.device | str | None) -> Tensor | None:
    if config.input_keep == tuple(range(config.obs_dim)):
        return None  # keep everything: skip the gather
    return torch.tensor(config.input_keep, dtype=torch.long, device=device)


def init_params(config: ModelConfig, generator: torch.Generator,
                device: torch.device | str | None = None) -> Params:
    """Fresh float32 weights, PyTorch's default ``nn.Linear`` init (uniform ±1/sqrt(fan_in)).

    Drawn on the generator's device (CPU for a CPU generator), then moved to ``device``.
    """
    params: Params = {}
    for name, shape in config.param_shapes().items():
        fan_in = shape[1] if name.endswith("weight") else params[name.replace("bias", "weight")].shape[1]
        bound = 1.0 / math.sqrt(fan_in)
        u = torch.rand(shape, generator=generator, device=generator.device, dtype=torch.float32)
        params[name] = (u * 2.0 - 1.0) * bound
    return {k: v.to(device) if device is not None else v for k, v in params.items()}


def mlp(params: Params, x: Tensor) -> Tensor:
    """The network: linear layers ``l0 .. l{L-1}`` with ReLU between them, none after the last.

    Pure and vmap-friendly (works on any leading dims and on batched params).
    Shapes: x (..., D_in) -> (..., D_out).
    """
    n_layers = len(params) // 2
    for i in range(n_layers):
        x = F.linear(x, params[f"l{i}.weight"], params[f"l{i}.bias"])
        if i < n_layers - 1:
            x = F.relu(x)
    return x


@dataclass
class DynamicsModel:
    """Config + normaliser around :func:`mlp`; every method takes the params explicitly."""

    config: ModelConfig
    normaliser: Normaliser
    keep_index: Tensor | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.keep_index = _keep_index(self.config, self.normaliser.in_mean.device)

    @property
    def device(self) -> torch.device:
        return self.normaliser.in_mean.device

    def to(self, device: torch.device | str) -> "DynamicsModel":
        return DynamicsModel(self.config, self.normaliser.to(device))

    def network_input(self, obs: Tensor, action: Tensor) -> Tensor:
        """The network's input: kept obs columns and the action, z-scored.

        Shapes: obs (..., S), action (..., A) -> (..., S_kept + A).
        """
        return self.normaliser.normalise_input(features(obs, action, self.keep_index))

    def predict_delta_normalised(self, params: Params, obs: Tensor, action: Tensor) -> Tensor:
        """Network output, z-scored Δs.

        Shapes: obs (..., S), action (..., A) -> (..., S).
        """
        return mlp(params, self.network_input(obs, action))

    def predict(self, params: Params, obs: Tensor, action: Tensor) -> Tensor:
        """Predicted next observation in raw units: obs + denormalised Δs.

        Shapes: obs (..., S), action (..., A) -> (..., S).
        """
        return obs + self.normaliser.denormalise_target(self.predict_delta_normalised(params, obs, action))

    def sq_error(self, params: Params, batch: Transitions) -> Tensor:
        """Squared error on normalised Δs, per value.

        Shapes: batch (..., N, S/A) -> (..., N, S).
        """
        target = self.normaliser.normalise_target(batch.next_obs - batch.obs)
        return (self.predict_delta_normalised(params, batch.obs, batch.action) - target).square()

    def loss(self, params: Params, batch: Transitions) -> Tensor:
        """Mean squared error on normalised Δs over every value in the batch (a ``LossFn``).

        Equals −2σ²/(N·S) · :meth:`log_likelihood` for one window, so minimising it maximises
        the Gaussian likelihood. Shapes: batch (..., N, ...) -> scalar.
        """
        return self.sq_error(params, batch).mean()

    def log_likelihood(self, params: Params, batch: Transitions) -> Tensor:
        """Gaussian log-likelihood of a window, −0.5 · Σ err² / σ² over its N·S normalised values.

        The constant −0.5·N·S·log(2πσ²) is left out: it is the same for every parameter vector
        with the same σ², so it cancels when posteriors over components are normalised.
        Shapes: batch (..., N, ...) -> (...), one value per window.
        """
        return -0.5 * self.sq_error(params, batch).sum(dim=(-2, -1)) / self.config.sigma2


def as_loss_fn(model_or_loss: "DynamicsModel | LossFn") -> LossFn:
    """A ``LossFn`` from either a model (its :meth:`DynamicsModel.loss`) or a loss function."""
    return model_or_loss.loss if isinstance(model_or_loss, DynamicsModel) else model_or_loss
