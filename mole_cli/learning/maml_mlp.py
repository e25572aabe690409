"""The MAML meta-gradient of the MLP dynamics model without per-task weights (a fast path).

One inner SGD step on an MLP changes each weight matrix by a sum of K outer products:

    W_l' = W_l − η ∇_{W_l} L_sup = W_l − η D_lᵀ H_l        (D_l: K x out, H_l: K x in)

with H_l the support inputs of layer l and D_l the back-propagated loss gradients at its
pre-activations. So the adapted layer applied to query inputs h (M x in) is

    h W_l'ᵀ + b_l' = h W_lᵀ + b_l − η [(h H_lᵀ) D_l + 1ᵀ D_l]

— an (M x K) @ (K x out) correction instead of a new (out x in) matrix per task. A clipped step
(the online methods' gradient-norm clip) needs only each task's gradient norm, which the same
factors give without forming it: ||D_lᵀ H_l||² = Σ (H_l H_lᵀ) ⊙ (D_l D_lᵀ), and the bias part
||1ᵀ D_l||². Scaling every D_l of a task by min(1, c / norm) scales its whole step. Written with
differentiable torch ops (the support backward pass by hand), autograd then gives the exact
second-order MAML gradient (first order: D and H detached) while every large matmul runs over
all B tasks' rows at once. Same numbers as ``maml.meta_gradient`` up to float rounding; several
times faster on a CPU because nothing weight-sized is made per task.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from mole_cli.learning.functional import Params, StepSize, step_for, unit_step
from mole_cli.learning.model import DynamicsModel, features
from mole_cli.learning.transitions import Transitions


def _inputs_targets(model: DynamicsModel, batch: Transitions) -> tuple[Tensor, Tensor]:
    """Normalised network inputs and Δ targets. Shapes: (B, N, ...) -> (B, N, D_in), (B, N, S)."""
    norm = model.normaliser
    x = norm.normalise_input(features(batch.obs, batch.action, model.keep_index))
    y = norm.normalise_target(batch.next_obs - batch.obs)
    return x, y


def mlp_maml_outer_loss(model: DynamicsModel, params: Params, support: Transitions, query: Transitions,
                        inner_lr: StepSize, first_order: bool = False, max_norm: float | None = None) -> Tensor:
    """Mean over tasks of the query loss after one inner step on each task's support window.

    ``inner_lr``: one step size, or one per parameter tensor (weights and biases of a layer each
    have their own; tensors there are differentiated too, for a learned step), or per unit (a
    vector per bias, a weight's two factors ``W:out``, ``W:in``; ``functional.unit_step``). ``max_norm``
    (None or 0: not) clips each task's support gradient to that global L2 norm first.
    Shapes: support (B, K, ...), query (B, M, ...) -> scalar; differentiable w.r.t. ``params``.
    """
    n_layers = len(params) // 2
    weights = [params[f"l{i}.weight"] for i in range(n_layers)]
    biases = [params[f"l{i}.bias"] for i in range(n_layers)]
    x_sup, y_sup = _inputs_targets(model, support)
    x_qry, y_qry = _inputs_targets(model, query)

    # Support forward, keeping each layer's input H_l and ReLU mask.
    h, inputs, masks = x_sup, [], []
    for i in range(n_layers):
        inputs.append(h)
        z = F.linear(h, weights[i], biases[i])
        if i < n_layers - 1:
            masks.append(z > 0)
            h = torch.relu(z)
        else:
            h = z
    # Support backward by hand: D_l = ∂(per-task mean squared error)/∂z_l.
    per_task_values = y_sup.shape[-2] * y_sup.shape[-1]
    d = 2.0 * (h - y_sup) / per_task_values
    deltas = [d]
    for i in range(n_layers - 1, 0, -1):
        d = torch.matmul(d, weights[i]) * masks[i - 1]
        deltas.append(d)
    deltas.reverse()
    if first_order:
        inputs = [t.detach() for t in inputs]
        deltas = [t.detach() for t in deltas]
    if max_norm:
        scale = torch.clamp(max_norm / support_grad_norm(inputs, deltas), max=1.0)[:, None, None]
        deltas = [t * scale for t in deltas]

    # Query forward through the adapted layers, as low-rank corrections of the shared ones.
    h = x_qry
    for i in range(n_layers):
        lr_b, units = step_for(inner_lr, f"l{i}.bias"), unit_step(inner_lr, f"l{i}.weight")
        if units is None:
            correction = step_for(inner_lr, f"l{i}.weight") * torch.bmm(torch.bmm(h, inputs[i].transpose(1, 2)),
                                                                         deltas[i])
        else:  # a per-unit step η_jk = a_j b_k
            out_scale, in_scale = units
            correction = torch.bmm(torch.bmm(h * in_scale, inputs[i].transpose(1, 2)), deltas[i] * out_scale)
        correction = correction + lr_b * deltas[i].sum(1, keepdim=True)
        z = F.linear(h, weights[i], biases[i]) - correction
        h = torch.relu(z) if i < n_layers - 1 else z
    return (h - y_qry).square().mean()  # equal-size tasks: the pooled mean is the mean over tasks


def support_grad_norm(inputs: list[Tensor], deltas: list[Tensor]) -> Tensor:
    """Each task's global L2 norm of the support gradient, from its low-rank factors.

    Shapes: inputs[l] (B, K, in_l), deltas[l] (B, K, out_l) -> (B,).
    """
    squared = sum((torch.bmm(h, h.transpose(1, 2)) * torch.bmm(d, d.transpose(1, 2))).sum((1, 2))
                  + d.sum(1).square().sum(-1) for h, d in zip(inputs, deltas))
    return squared.clamp_min(1e-24).sqrt()


def mlp_meta_gradient(model: DynamicsModel, params: Params, support: Transitions, query: Transitions,
                      inner_lr: StepSize, first_order: bool = False,
                      log_lr: Params | None = None, max_norm: float | None = None,
                      with_pre: bool = True) -> tuple[Params, Tensor, Tensor | None]:
    """(∇θ of the outer loss, outer loss, query loss before adapting), all detached; the last is
    None unless ``with_pre`` (it costs a forward pass over the query rows, ~7% of a paper-size step).

    With ``log_lr`` (a 0-dim tensor per parameter tensor, or per-unit vectors keyed as
    ``mlp_maml_outer_loss`` reads them) the step sizes are exp(log_lr) and learned: the returned
    gradients then also hold ``lr:<name>`` entries, ∂outer/∂log_lr.
    """
    names = list(params)
    theta = [params[n].detach().requires_grad_(True) for n in names]
    log_names = list(log_lr or {})
    logs = [log_lr[n].detach().requires_grad_(True) for n in log_names]
    with torch.enable_grad():
        lr = {n: v.exp() for n, v in zip(log_names, logs)} if logs else inner_lr
        outer = mlp_maml_outer_loss(model, dict(zip(names, theta)), support, query, lr, first_order, max_norm)
        grads = torch.autograd.grad(outer, theta + logs)
    pre = None
    if with_pre:
        with torch.no_grad():
            pre = model.loss({n: params[n].detach() for n in names}, query)
    out = dict(zip(names, grads[:len(names)]))
    out |= {f"lr:{n}": g for n, g in zip(log_names, grads[len(names):])}
    return out, outer.detach(), pre
