"""Which online options each method reads: the table `mole trial` refuses the others by, bound to
what the methods do. Changing an option a method reads changes the parameters it plans with;
changing one it does not read changes nothing."""

import numpy as np
import pytest
import torch

from mole_cli.online.methods import METHOD_SETTINGS, METHODS
from mole_cli.options import METHOD_OPTIONS
from mole_cli.planning.agent import make_agent
from tests.test_action_gain import A, model_and_params, reversed_plant

#: Each option: (make_agent settings it is changed from, ... to).
CHANGES = {
    "--lr": ({"lr": 0.01}, {"lr": 0.05}),
    "--online-steps": ({"online_steps": 1}, {"online_steps": 3}),
    "--max-grad-norm": ({"max_grad_norm": None}, {"max_grad_norm": 1e-4}),
    "--mixture": ({"mixture": None}, {"mixture": {"m_steps": 3}}),
    "--online-optimizer": ({"online_optimizer": "sgd"}, {"online_optimizer": "adam"}),
    "--online-anchor": ({"online_anchor": 0.0}, {"online_anchor": 0.5}),
    "--adapt": ({"adapt": "network"}, {"adapt": "gains"}),
    "--gain-lr": ({"adapt": "both", "gain_lr": 1.0}, {"adapt": "both", "gain_lr": 5.0}),
}


def _planned(method: str, **settings) -> dict:
    model, params = model_and_params()
    data = reversed_plant(model, params, torch.tensor([-1.0, -1.0, 0.5]), n=24)
    agent = make_agent(model, params, method, -np.ones(A), np.ones(A), seed=0, k=8,
                       **{"lr": 0.01, "max_grad_norm": None, **settings})
    for t in range(len(data)):
        agent.observe(data.obs[t].numpy(), data.action[t].numpy(), data.next_obs[t].numpy())
    return agent.method.params_for_planning()


@pytest.mark.parametrize("method", sorted(METHODS))
def test_a_method_reads_exactly_the_options_the_trial_lets_it_take(method):
    assert [flag for flag, _ in METHOD_OPTIONS] == list(CHANGES)
    for flag, field in METHOD_OPTIONS:
        before, after = (_planned(method, **s) for s in CHANGES[flag])
        moved = any(not torch.equal(before[n], after[n]) for n in before)
        assert moved == (field in METHOD_SETTINGS[method]), (method, flag)
