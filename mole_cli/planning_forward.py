"""The dynamics model's forward pass as the planner runs it: :meth:`DynamicsModel.predict`'s
numbers, bit for bit, at less cost.

A plan calls the model H times on N candidate rows (paper: 10 x 1000 through 3x500). The generic
:func:`~mole_cli.model.mlp` allocates a fresh (N, 500) output per layer and call, and a fresh
ReLU output after it. Here, once per plan, the weights are taken as transposed views (cast to
bf16 for ``precision="bf16"``); each layer is one ``addmm(bias, x, W^T, out=buffer)`` into a
buffer kept across calls, and the ReLU runs in place. (A contiguous W^T copy is no faster and
changes the BLAS kernel, hence the last bits, at fewer than 16 rows.)
The arithmetic is the same as ``mlp`` (under autocast for bf16: the same operands are cast), so
results are identical (tested); about 5-8% of the fp32 plan time is saved on 2 cores.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mole_cli.model import DynamicsModel, Params

#: The dtype the matmuls run in for each planner precision (states stay fp32 either way).
DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}


class PlanningForward:
    """Buffered forward passes of one model; ``bind`` a parameter set before each plan.

    Buffers are keyed by (layer, rows, dtype), so the plan's N-row passes and its re-scoring's
    few-row passes each reuse their own. A returned prediction never aliases a buffer.
    """

    def __init__(self, model: DynamicsModel) -> None:
        self.model = model
        self._buffers: dict[tuple[int, int, torch.dtype], Tensor] = {}

    def bind(self, params: Params, precision: str = "fp32"):
        """A ``predict(obs, action) -> next_obs`` over ``params``, for the planner.

        Shapes: obs (N, S), action (N, A) -> (N, S). Weights are bound (and cast) here, once, so
        call it again whenever the parameters change (every plan, for adapting methods).
        """
        dtype = DTYPES[precision]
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
            # As in DynamicsModel.predict; the fp32 normaliser promotes a bf16 output to fp32.
            return obs + model.normaliser.denormalise_target(x)

        return predict
