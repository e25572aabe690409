"""The dynamics model's forward pass as the planner runs it: :meth:`DynamicsModel.predict` at
less cost.

A plan calls the model H times on N candidate rows (paper: 10 x 1000 through 3x500). The generic
:func:`~mole_cli.learning.model.mlp` allocates a fresh (N, 500) output per layer and call, and a fresh
ReLU output after it. Here, once per plan (``bind``), the weights are laid out for the pass, and
every layer writes into a buffer kept across calls.

* ``fp32``: each layer is one ``addmm(bias, x, W^T, out=buffer)`` on transposed weight views and
  the ReLU runs in place. The arithmetic is ``mlp``'s, so the numbers are identical (tested).
  (A contiguous W^T copy is no faster and changes the BLAS kernel, hence the last bits, at fewer
  than 16 rows.)
* ``bf16``: on 2 cores the matmuls are cheap enough that the passes around them cost a third of
  the plan, so those passes are removed:

  - **bias inside the matmul.** Each layer's input carries a column of ones and its bf16
    weight matrix a bias row: ``[x, 1] @ [[W^T], [b]] = x W^T + b``, one plain ``mm`` instead
    of a bias copy into the output followed by a GEMM. A hidden layer also writes the ones
    column of the next layer's input (weight 1 from the ones row, 0 elsewhere), so the column
    never has to be refilled; widths are padded with zeros to multiples of 32, the AMX tile
    width (500 -> 512: +5% FLOP, no slower).
  - **ReLU on the bit pattern.** A bf16 is negative exactly when its int16 view is, so
    ``clamp_min_(0)`` on that view is ReLU at integer speed (5x faster than bf16 ``relu_``
    here); the ones and padding columns pass through unchanged.
  - **target scale folded into the last layer**: it outputs Δs in raw units, so the result
    is ``obs + x`` (the fp32 ``obs`` promotes the bf16 output; states stay fp32).

  The input is z-scored in fp32 before the cast, as ``mlp`` does: z-scores lose less to bf16
  rounding than raw inputs would. The numbers are bf16 ones: within bf16 rounding of the
  autocast ``mlp``, not bit-identical to it (tested); the planner re-scores its finalists in
  fp32 (:mod:`mole_cli.planning.planner`). About 20% of the bf16 plan time is saved on 2 cores.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mole_cli.errors import MoleError
from mole_cli.learning.model import DynamicsModel, Normaliser, Params

#: bf16 layer widths (with their ones column) are padded to a multiple of this.
PAD = 32


def _padded(n: int) -> int:
    return -(-n // PAD) * PAD


class PlanningForward:
    """Buffered forward passes of one model; ``bind`` a parameter set before each plan.

    Buffers are keyed by (layer, rows, dtype), so the plan's N-row passes and its re-scoring's
    few-row passes each reuse their own. A returned prediction never aliases a buffer.
    """

    def __init__(self, model: DynamicsModel) -> None:
        self.model = model
        self._buffers: dict[tuple, Tensor] = {}

    def bind(self, params: Params, precision: str = "fp32"):
        """A ``predict(obs, action) -> next_obs`` over ``params``, for the planner.

        Shapes: obs (N, S), action (N, A) -> (N, S), fp32. Weights are bound (and cast) here,
        once, so call it again whenever the parameters change (every plan, for adapting methods).
        """
        if precision == "fp32":
            return self._bind_fp32(params)
        if precision == "bf16":
            return self._bind_bf16(params)
        raise MoleError(f"unknown planner precision {precision!r}; valid choices: fp32, bf16")

    def _bind_fp32(self, params: Params):
        dtype = torch.float32
        n_layers = len(params) // 2
        layers = [(params[f"l{i}.weight"].detach().to(dtype).t(),
                   params[f"l{i}.bias"].detach().to(dtype)) for i in range(n_layers)]
        model, buffers = self.model, self._buffers

        def predict(obs: Tensor, action: Tensor) -> Tensor:
            x = model.network_input(obs, action).to(dtype)
            rows = x.shape[0]
            for i, (weight_t, bias) in enumerate(layers):
                key = (i, rows, dtype)
                out = buffers.get(key)
                if out is None:
                    out = buffers[key] = torch.empty(rows, weight_t.shape[1], dtype=dtype, device=x.device)
                x = torch.addmm(bias, x, weight_t, out=out)
                if i < n_layers - 1:
                    x.relu_()
            # As in DynamicsModel.predict.
            return obs + model.normaliser.denormalise_target(x)

        return predict

    def _bind_bf16(self, params: Params):
        dtype = torch.bfloat16
        n_layers = len(params) // 2
        mats = bf16_layers(params, self.model.normaliser)
        n_in0 = params["l0.weight"].shape[1]
        model, buffers = self.model, self._buffers

        def predict(obs: Tensor, action: Tensor) -> Tensor:
            rows = obs.shape[0]
            x = buffers.get(("input", rows, dtype))
            if x is None:  # zeros but for the ones column; only [:, :n_in0] is ever rewritten
                x = buffers[("input", rows, dtype)] = torch.zeros(rows, mats[0].shape[0], dtype=dtype,
                                                                  device=obs.device)
                x[:, n_in0] = 1.0
            x[:, :n_in0].copy_(model.network_input(obs, action))
            for i, mat in enumerate(mats):
                key = (i, rows, dtype)
                out = buffers.get(key)
                if out is None:
                    out = buffers[key] = torch.empty(rows, mat.shape[1], dtype=dtype, device=obs.device)
                x = torch.mm(x, mat, out=out)
                if i < n_layers - 1:
                    x.view(torch.int16).clamp_min_(0)  # ReLU: negative bf16 <=> negative int16
            return obs + x

        return predict


def bf16_layers(params: Params, norm: Normaliser) -> list[Tensor]:
    """The bf16 pass's weight matrices, one per layer: (in + 1 padded, out [+ 1 padded]), the bias
    in row ``in``, a hidden layer's ones column for the next layer, the target scale folded into
    the last layer (raw-unit Δs)."""
    n_layers = len(params) // 2
    mats: list[Tensor] = []
    for i in range(n_layers):
        weight, bias = params[f"l{i}.weight"].detach(), params[f"l{i}.bias"].detach()
        n_out, n_in = weight.shape
        last = i == n_layers - 1
        if last:  # raw-unit Δs: z * std + mean
            weight, bias = weight * norm.out_std[:, None], bias * norm.out_std + norm.out_mean
        mat = torch.zeros(_padded(n_in + 1), n_out if last else _padded(n_out + 1), dtype=torch.bfloat16,
                          device=weight.device)
        mat[:n_in, :n_out] = weight.t()
        mat[n_in, :n_out] = bias
        if not last:
            mat[n_in, n_out] = 1.0  # the next layer's ones column
        mats.append(mat)
    return mats
