"""Peers for `mole bench`: what a user would pick instead, driving the same model at the same budget.

torchrl's ``CEMPlanner`` plans through a ``ModelBasedEnvBase``: every horizon
step is an ``env.step`` over a TensorDict of all candidates. Here that environment's world model
is the same fp32 forward pass (``PlanningForward``) and the same reward the mole planners use, so
the time difference is the planner machinery's, not the network's. torchrl is optional (the
``peers`` extra); without it the rows are left out and the reason is logged. torchrl's
``MPPIPlanner`` weighs candidates by a value estimator's advantage (it needs a trained value
function), so it has no like-for-like counterpart of an MPPI on predicted returns and is not a peer.
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor

Predict = Callable[[Tensor, Tensor], Tensor]
Reward3 = Callable[[Tensor, Tensor, Tensor], Tensor]


def torchrl_missing() -> str | None:
    """Why the torchrl peers cannot run here, or None when they can."""
    try:
        import tensordict  # noqa: F401
        import torchrl  # noqa: F401
    except ImportError as exc:
        return f"torchrl is not installed ({exc.name}); pip install 'mole[peers]' adds it"
    return None


def torchrl_cem(predict: Predict, reward: Reward3, obs_dim: int, action_low, action_high, *,
                horizon: int, candidates: int, iterations: int, elites: int) -> Callable[[Tensor], Tensor]:
    """A ``plan(obs) -> first action`` of torchrl's CEM: ``iterations`` refits to the ``elites``
    best of ``candidates`` sequences (torchrl's ``optim_steps``, ``num_candidates``, ``top_k``)."""
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torchrl.data import Bounded, Composite, Unbounded
    from torchrl.envs.model_based import ModelBasedEnvBase
    from torchrl.modules.planners import CEMPlanner

    low = torch.as_tensor(action_low, dtype=torch.float32)
    high = torch.as_tensor(action_high, dtype=torch.float32)

    class Step(torch.nn.Module):
        def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
            lead = obs.shape[:-1]
            o, a = obs.reshape(-1, obs.shape[-1]), torch.maximum(torch.minimum(action, high), low)
            a = a.reshape(-1, a.shape[-1])
            nxt = predict(o, a)
            return nxt.reshape(*lead, -1), reward(o, a, nxt).reshape(*lead, 1)

    world = TensorDictModule(Step(), in_keys=["observation", "action"], out_keys=["observation", "reward"])

    class ModelEnv(ModelBasedEnvBase):
        def __init__(self) -> None:
            super().__init__(world, device="cpu", batch_size=torch.Size([]))
            self.observation_spec = Composite(observation=Unbounded((obs_dim,)))
            self.state_spec = Composite(observation=Unbounded((obs_dim,)))
            self.action_spec = Bounded(low, high, low.shape)
            self.reward_spec = Unbounded((1,))

        def _reset(self, tensordict):
            return tensordict

        def _set_seed(self, seed):
            return seed

    planner = CEMPlanner(ModelEnv(), horizon, iterations, candidates, elites)

    def plan(obs: Tensor) -> Tensor:
        td = TensorDict({"observation": obs.reshape(obs_dim)}, batch_size=[])
        with torch.no_grad():
            return planner.planning(td)

    return plan


def peer_plans(model, params, reward: Reward3, obs: Tensor, env, horizon: int, sizes: list[int],
               log: Callable[[str], None]) -> list[tuple[Callable[[], Tensor], tuple[str, float, str, str]]]:
    """``mole bench``'s peer rows: (plan call, (name, GFLOP, reference row, note)); none without torchrl."""
    from mole_cli.planning.forward import PlanningForward
    from mole_cli.planning.planner import planner_config
    from mole_cli.stages.timing import mlp_flop

    missing = torchrl_missing()
    if missing is not None:
        log(f"peer rows left out: {missing}")
        return []
    cem = planner_config("cem", horizon=horizon)
    peer = torchrl_cem(PlanningForward(model).bind(params, "fp32"), reward, model.config.obs_dim,
                       env.action_space.low, env.action_space.high, horizon=horizon,
                       candidates=cem.n_candidates, iterations=cem.iterations, elites=cem.elites)
    gflop = cem.iterations * horizon * mlp_flop(cem.n_candidates, sizes) / 1e9
    note = f"torchrl CEMPlanner, {cem.iterations} x {cem.n_candidates} candidates x horizon {horizon}, {cem.elites} elites"
    return [(lambda: peer(obs), ("peer torchrl cem fp32", gflop, "matmul fp32", note))]
