"""MAML: the meta-learned prior θ* (paper Sec. 5, "Meta-Learning the Prior").

Objective, summed over tasks T (here: averaged over a batch of B windows):

    min_θ  Σ_T L(θ − η ∇θ L(θ, D_tr_T), D_val_T)       (MAML objective; φ_T = θ − η ∇θ L)

A task is one window of a rollout: its first K transitions are the support D_tr, the next M
transitions of the same rollout the query D_val (K and M may differ). One inner SGD step
(η = 0.01), Adam (0.001) outside, second order by default and first order on a flag (the inner
gradient treated as a constant). The inner step may be clipped to a gradient norm (``max_norm``),
as the online methods clip theirs, so that the prior is trained for the step it takes online.

:func:`meta_gradient` is the fast form: ``torch.func.grad`` of a ``torch.func.vmap`` over tasks,
itself holding the inner ``torch.func.grad`` (this form also compiles, docs/PERFORMANCE.md).
:func:`meta_gradient_loop` computes the same numbers with ordinary autograd, one task at a time;
the tests hold the two equal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch
from torch import Tensor
from torch.func import grad, grad_and_value, vmap

from mole_cli.errors import MoleError
from mole_cli.learning.fit import EpochCallback, EpochLog, TrainResult
from mole_cli.learning.functional import (
    IN_UNITS,
    INNER_LR,
    OUT_UNITS,
    LossFn,
    Params,
    StepSize,
    adam,
    sgd_step,
    step_for,
    unit_step,
)
from mole_cli.learning.model import DynamicsModel, as_loss_fn
from mole_cli.learning.transitions import Transitions

OUTER_LR = 0.001  # Adam, outer loop (paper appendix: 0.001)

# (n, k, m, generator) -> Transitions of shape (n, k + m, ...); RolloutBuffer.sample_windows fits.
WindowSampler = Callable[[int, int, int, torch.Generator], Transitions]


def adapt(model_or_loss: DynamicsModel | LossFn, params: Params, support: Transitions,
          lr: StepSize = INNER_LR) -> Params:
    """φ = θ − η ∇θ L(θ, support): one inner SGD step, detached (test-time adaptation).

    Shapes: support (K, ...) -> params of the same shapes.
    """
    return sgd_step(as_loss_fn(model_or_loss), params, support, lr, create_graph=False)


def _as_tuple(batch: Transitions) -> tuple[Tensor, Tensor, Tensor]:
    return batch.obs, batch.action, batch.next_obs


def split_tasks(tasks: Transitions, k: int, m: int | None = None) -> tuple[Transitions, Transitions]:
    """Support = first K transitions of each window, query = the next M (default: the rest).

    Shapes: tasks (B, L, ...) -> support (B, K, ...), query (B, M, ...).
    """
    length = len(tasks)
    m = length - k if m is None else m
    if k < 1 or m < 1 or k + m > length:
        raise MoleError(f"windows of {length} transitions cannot hold K={k} support + M={m} query")
    return tasks[:k], tasks[k:k + m]


def _clip(g: Params, max_norm: float | None) -> Params:
    """``functional.clip_grads`` written with tensor ops only, so that vmap batches it and autograd
    differentiates through the scale."""
    if not max_norm:
        return g
    norm = torch.sqrt(sum((v ** 2).sum() for v in g.values()).clamp_min(1e-24))
    return {n: v * torch.clamp(max_norm / norm, max=1.0) for n, v in g.items()}


@dataclass(frozen=True)
class MetaStepResult:
    """Detached 0-dim tensors for logging (no device sync until you ask for a float)."""

    outer_loss: Tensor  # mean over tasks of L(φ_T, D_val_T)
    pre_loss: Tensor | None  # mean over tasks of L(θ, D_val_T), the same query data before adapting (None: not asked)


def meta_gradient(model_or_loss: DynamicsModel | LossFn, params: Params, tasks: Transitions, k: int,
                  m: int | None = None, inner_lr: StepSize = INNER_LR, first_order: bool = False,
                  lowrank: bool | None = None, log_lr: Params | None = None,
                  max_norm: float | None = None, with_pre: bool = True) -> tuple[Params, MetaStepResult]:
    """∇θ of the mean MAML outer loss, vectorised over tasks.

    For the MLP ``DynamicsModel`` (``lowrank`` None or True) the adapted layers are applied as
    low-rank corrections (``maml_mlp``): no per-task weights, the same gradient. Any other
    ``LossFn`` (or ``lowrank=False``) goes through ``torch.func`` (vmap over tasks of grad).
    ``log_lr`` (learned step sizes exp(log_lr), per tensor or unit) adds ``lr:<name>`` gradients; low-rank only.
    ``max_norm`` (None or 0: not) clips each task's inner gradient to that global L2 norm.
    ``with_pre``: also the query loss before adapting (one more forward pass; else ``pre_loss`` is None).
    Shapes: tasks (B, K + M, ...) -> grads of the params' shapes.
    """
    support, query = split_tasks(tasks, k, m)
    if lowrank is None:
        lowrank = isinstance(model_or_loss, DynamicsModel)
    if log_lr is not None and not lowrank:
        raise MoleError("a learned inner step is meta-trained on the MLP DynamicsModel's low-rank path only")
    if lowrank:
        if not isinstance(model_or_loss, DynamicsModel):
            raise MoleError("the low-rank meta-gradient needs the MLP DynamicsModel, not a bare loss function")
        from mole_cli.learning.maml_mlp import mlp_meta_gradient

        grads, outer, pre = mlp_meta_gradient(model_or_loss, params, support, query, inner_lr, first_order, log_lr,
                                              max_norm, with_pre)
        return grads, MetaStepResult(outer, pre)
    loss_fn = as_loss_fn(model_or_loss)

    def task_outer(theta: Params, sup: tuple[Tensor, ...], qry: tuple[Tensor, ...]) -> Tensor:
        # vmap maps over tensors, so each window travels as a (obs, action, next_obs) tuple.
        sup, qry = Transitions(*sup), Transitions(*qry)
        g = grad(loss_fn)(theta, sup)
        if first_order:
            g = {n: v.detach() for n, v in g.items()}  # stop the gradient through ∇θ L
        g = _clip(g, max_norm)
        phi = {n: theta[n] - step_for(inner_lr, n) * g[n] for n in theta}
        return loss_fn(phi, qry)

    def objective(theta: Params) -> Tensor:
        per_task = vmap(task_outer, in_dims=(None, 0, 0))(theta, _as_tuple(support), _as_tuple(query))
        return per_task.mean()

    theta = {n: v.detach() for n, v in params.items()}
    grads, outer = grad_and_value(objective)(theta)
    pre = None
    if with_pre:
        with torch.no_grad():
            pre = loss_fn(theta, query)  # equal-size tasks: the pooled mean is the mean over tasks
    return grads, MetaStepResult(outer.detach(), pre)


def meta_gradient_loop(model_or_loss: DynamicsModel | LossFn, params: Params, tasks: Transitions,
                       k: int, m: int | None = None, inner_lr: StepSize = INNER_LR,
                       first_order: bool = False, max_norm: float | None = None) -> tuple[Params, MetaStepResult]:
    """The same as :func:`meta_gradient` with plain autograd, one task at a time (a reference).

    Shapes: tasks (B, K + M, ...) -> grads of the params' shapes.
    """
    loss_fn = as_loss_fn(model_or_loss)
    support, query = split_tasks(tasks, k, m)
    names = list(params)
    theta = [params[n].detach().requires_grad_(True) for n in names]
    n_tasks = support.obs.shape[0]
    outer_sum = pre_sum = torch.zeros((), device=theta[0].device)
    with torch.enable_grad():
        for b in range(n_tasks):
            sup = Transitions(support.obs[b], support.action[b], support.next_obs[b])
            qry = Transitions(query.obs[b], query.action[b], query.next_obs[b])
            inner = loss_fn(dict(zip(names, theta)), sup)
            g = _clip(dict(zip(names, torch.autograd.grad(inner, theta, create_graph=not first_order))), max_norm)
            phi = {n: t - step_for(inner_lr, n) * g[n] for n, t in zip(names, theta)}
            outer_sum = outer_sum + loss_fn(phi, qry)
            with torch.no_grad():
                pre_sum = pre_sum + loss_fn(dict(zip(names, theta)), qry)
        outer = outer_sum / n_tasks
        grads = torch.autograd.grad(outer, theta)
    return dict(zip(names, grads)), MetaStepResult(outer.detach(), pre_sum / n_tasks)


def make_optimizer(params: Params, lr: float = OUTER_LR) -> torch.optim.Adam:
    """Adam over the params dict's tensors, which become leaves updated in place."""
    for v in params.values():
        if not v.is_leaf:
            raise MoleError("meta-training needs leaf parameter tensors; pass clone_params(params)")
    return adam(list(params.values()), lr)


def meta_step(model_or_loss: DynamicsModel | LossFn, params: Params, optimizer: torch.optim.Optimizer,
              tasks: Transitions, k: int, m: int | None = None, inner_lr: StepSize = INNER_LR,
              first_order: bool = False, vectorised: bool = True, lowrank: bool | None = None,
              log_lr: Params | None = None, max_norm: float | None = None,
              with_pre: bool = True) -> MetaStepResult:
    """One outer Adam step on the MAML objective; ``params`` (the optimizer's tensors) change in place,
    and so do the learned ``log_lr`` step sizes when given (the optimizer must hold them too).
    ``max_norm`` clips each task's inner gradient, ``with_pre`` asks for the pre-adaptation
    loss (:func:`meta_gradient`; the per-task loop always gives it).

    Shapes: tasks (B, K + M, ...).
    """
    if vectorised or log_lr is not None:
        grads, result = meta_gradient(model_or_loss, params, tasks, k, m, inner_lr, first_order, lowrank, log_lr,
                                      max_norm, with_pre)
    else:
        grads, result = meta_gradient_loop(model_or_loss, params, tasks, k, m, inner_lr, first_order, max_norm)
    for name, value in params.items():
        value.grad = grads[name]
    for name, value in (log_lr or {}).items():
        value.grad = grads[f"lr:{name}"]
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    return result


def adapted_loss(model_or_loss: DynamicsModel | LossFn, params: Params, tasks: Transitions, k: int,
                 m: int | None = None, inner_lr: StepSize = INNER_LR, lowrank: bool | None = None,
                 max_norm: float | None = None) -> tuple[float, float]:
    """(loss before, loss after one adapt step) on the query part, averaged over tasks; no update.
    ``max_norm`` (None or 0: not) clips each task's support gradient to that global L2 norm first (the online
    methods' ``max_grad_norm``).

    For the MLP ``DynamicsModel`` (``lowrank`` None or True) the adapted loss comes from the
    low-rank form (``maml_mlp``), the same number without a weight-sized gradient per task: for
    256 validation windows of the paper's 3x500 model that is ~0.5 GB and ~1.5 s less per call,
    which meta-train makes once per epoch. Shapes: tasks (B, K + M, ...).
    """
    loss_fn = as_loss_fn(model_or_loss)
    support, query = split_tasks(tasks, k, m)
    if lowrank is None:
        lowrank = isinstance(model_or_loss, DynamicsModel)
    if lowrank:
        from mole_cli.learning.maml_mlp import mlp_maml_outer_loss

        params = {n: v.detach() for n, v in params.items()}
        with torch.no_grad():
            after = mlp_maml_outer_loss(model_or_loss, params, support, query, inner_lr, True, max_norm)
            before = loss_fn(params, query)
        return float(before), float(after)

    def one(sup: tuple[Tensor, ...], qry: tuple[Tensor, ...]) -> Tensor:
        g = _clip(grad(loss_fn)(params, Transitions(*sup)), max_norm)
        return loss_fn({n: params[n] - step_for(inner_lr, n) * g[n] for n in params}, Transitions(*qry))

    params = {n: v.detach() for n, v in params.items()}
    after = vmap(one)(_as_tuple(support), _as_tuple(query)).mean()
    before = loss_fn(params, query)
    return float(before), float(after)


def train_prior(model_or_loss: DynamicsModel | LossFn, params: Params, sample_windows: WindowSampler,
                epochs: int, steps_per_epoch: int, generator: torch.Generator, k: int = 16,
                m: int = 16, meta_batch: int = 16, inner_lr: StepSize = INNER_LR,
                outer_lr: float = OUTER_LR, first_order: bool = False,
                val_tasks: Transitions | None = None, callback: EpochCallback | None = None,
                vectorised: bool = True, learn_inner_lr: bool = False,
                inner_max_norm: float | None = None, with_pre: bool = False,
                learned_shape: str = "tensor") -> TrainResult:
    """Meta-train θ* from ``params`` (not modified): ``epochs × steps_per_epoch`` meta-steps.

    Each meta-step draws ``meta_batch`` windows of K + M transitions from ``sample_windows``
    with ``generator``; ``val_tasks`` (B, K + M, ...) gives a per-epoch adapted validation loss.
    ``learn_inner_lr``: the step sizes (one per parameter tensor, from ``inner_lr``) are learned
    by the same Adam as θ, in log space so they stay positive (per-layer Meta-SGD); the result's
    ``inner_lr`` holds them. ``learned_shape="units"``: one step size per unit instead, a vector per
    bias and η_jk = a_j b_k per weight (factored Meta-SGD, ``functional.unit_step``), from η.
    ``inner_max_norm`` clips each window's inner gradient to that norm, in training and in the
    validation loss. ``with_pre``: each epoch's log also holds the training
    windows' query loss before adapting (``EpochLog.pre_loss``; one more forward pass a meta-step,
    ~7% of a paper-size one, so only on request).
    """
    if epochs < 0 or steps_per_epoch < 1 or meta_batch < 1:
        raise MoleError(f"need epochs >= 0, steps_per_epoch >= 1, meta_batch >= 1; got "
                        f"{epochs}, {steps_per_epoch}, {meta_batch}")
    theta = {n: v.detach().clone() for n, v in params.items()}
    device = next(iter(theta.values())).device
    log_lr = _initial_log_steps(theta, inner_lr, learned_shape) if learn_inner_lr else None
    optimizer = make_optimizer(theta | {f"lr:{n}": v for n, v in (log_lr or {}).items()}, outer_lr)

    def current_lr() -> StepSize:
        if log_lr is None:
            return inner_lr
        return {n: v.detach().exp() if v.dim() else float(v.exp()) for n, v in log_lr.items()}

    if val_tasks is not None:
        val_tasks = val_tasks.to(device)
    history: list[EpochLog] = []
    for epoch in range(epochs):
        outer_sum = torch.zeros((), device=device)
        pre_sum = torch.zeros((), device=device) if with_pre else None
        for _ in range(steps_per_epoch):
            tasks = sample_windows(meta_batch, k, m, generator).to(device)
            result = meta_step(model_or_loss, theta, optimizer, tasks, k, m, inner_lr, first_order,
                               vectorised, log_lr=log_lr, max_norm=inner_max_norm, with_pre=with_pre)
            outer_sum += result.outer_loss
            if with_pre:
                pre_sum += result.pre_loss
        val_pre, val = (None, None) if val_tasks is None else adapted_loss(model_or_loss, theta, val_tasks,
                                                                             k, m, current_lr(),
                                                                             max_norm=inner_max_norm)
        log = EpochLog(epoch + 1, epochs, float(outer_sum) / steps_per_epoch, val,
                       None if pre_sum is None else float(pre_sum) / steps_per_epoch, val_pre)
        history.append(log)
        if callback is not None:
            callback(log)
    return TrainResult({n: v.detach() for n, v in theta.items()}, history,
                       current_lr() if learn_inner_lr else None)


#: How a learned inner step is shaped: one size per parameter tensor, or one per unit (factored).
LEARNED_SHAPES = ("tensor", "units")


def _initial_log_steps(theta: Params, inner_lr: StepSize, shape: str) -> Params:
    """log step sizes to learn, equal to ``inner_lr`` (a number, per tensor, or per unit already)."""
    if shape not in LEARNED_SHAPES:
        raise MoleError(f"unknown learned-step shape {shape!r}; valid choices: {', '.join(LEARNED_SHAPES)}")
    device = next(iter(theta.values())).device
    if shape == "tensor":
        return {n: torch.tensor(math.log(float(step_for(inner_lr, n))), device=device) for n in theta}
    logs: Params = {}
    for name, value in theta.items():
        if value.dim() == 2:
            units = unit_step(inner_lr, name)
            out_scale, in_scale = units if units is not None else (
                torch.full((value.shape[0],), float(step_for(inner_lr, name))), torch.ones(value.shape[1]))
            logs[name + OUT_UNITS] = out_scale.detach().to(device, torch.float32).log()
            logs[name + IN_UNITS] = in_scale.detach().to(device, torch.float32).log()
        else:
            step = torch.as_tensor(step_for(inner_lr, name), dtype=torch.float32)
            logs[name] = step.expand(value.shape).to(device).log().clone()
    return logs


def steps_per_epoch(n_transitions: int, meta_batch: int, k: int, m: int) -> int:
    """Meta-steps for one pass over the data: each step sees meta_batch · (K + M) transitions."""
    return max(1, -(-n_transitions // (meta_batch * (k + m))))
