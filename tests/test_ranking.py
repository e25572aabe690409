"""The ranking diagnostic: held-out states with the transitions that led to them, and a model
ranked before and after one adapt step on the same action sequences."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import tasks
from mole_cli.diagnostics.ranking import (
    adapted_correlations,
    held_out_states,
    held_out_states_with_recent,
    state_correlations,
)
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.learning.transitions import Transitions
from mole_cli.stages.models import model_config_for


def _small_model(env, seed: int = 0):
    cfg = model_config_for(env, (16,))
    gen = torch.Generator().manual_seed(seed)
    obs = torch.randn(64, env.observation_space.shape[0], generator=gen, dtype=torch.float64).float()
    act = torch.rand(64, env.action_space.shape[0], generator=gen) * 2 - 1
    model = DynamicsModel(cfg, Normaliser.fit(Transitions(obs, act, obs + 0.1 * torch.randn_like(obs)), cfg))
    return model, init_params(cfg, gen)


def test_recent_transitions_lead_to_the_same_states():
    env = tasks.ENVS["cheetah"].make("malfunction")
    plain = held_out_states(env, 3, seed=4, rollout_steps=40, burn_in=10)
    with_recent = held_out_states_with_recent(env, 3, seed=4, k=16, rollout_steps=40, burn_in=10)
    for (state, obs, task), ((state2, obs2, task2), recent) in zip(plain, with_recent):
        np.testing.assert_array_equal(state, state2)
        np.testing.assert_array_equal(obs, obs2)
        assert task2.perturbation["action_scale"].tolist() == task.perturbation["action_scale"].tolist()
        assert len(recent) == 16  # every rollout is past its 10-step burn-in, longer than k
        np.testing.assert_allclose(recent.next_obs[-1].numpy(), obs, rtol=1e-6, atol=1e-6)  # the last one ends here
        np.testing.assert_array_equal(recent.obs[1:].numpy(), recent.next_obs[:-1].numpy())  # consecutive
    young = held_out_states_with_recent(env, 2, seed=4, k=64, rollout_steps=12, burn_in=5)
    assert all(len(r) < 12 for _, r in young)  # a rollout younger than k gives what it has
    with pytest.raises(ValueError, match="k must be >= 1"):
        held_out_states_with_recent(env, 1, seed=0, k=0)


def test_adapted_and_unadapted_rank_the_same_sequences():
    env = tasks.ENVS["cheetah"].make("malfunction")
    model, params = _small_model(env)
    drawn = held_out_states_with_recent(env, 3, seed=1, k=8, rollout_steps=30, burn_in=10)
    before, same = adapted_correlations(env, model, params, drawn, lr=0.0, n_sequences=32, horizon=3, seed=2)
    assert before == same  # a zero step leaves the model, and the sequences are the same ones
    again = state_correlations(env, model, params, n_sequences=32, horizon=3, seed=2, states=[s for s, _ in drawn])
    assert again == before
    _, moved = adapted_correlations(env, model, params, drawn, lr=1.0, n_sequences=32, horizon=3, seed=2)
    assert moved != before  # a real step is taken, one per state
    with pytest.raises(ValueError, match="2 parameter sets for 3 states"):
        state_correlations(env, model, [params, params], n_sequences=8, horizon=2, seed=0,
                           states=[s for s, _ in drawn])


@pytest.mark.parametrize("kind,lr", [("prior", 0.1), ("mbrl", 0.01)])
def test_ranking_cli_adapts_with_the_files_own_step(tmp_path, monkeypatch, kind, lr):
    from typer.testing import CliRunner

    import mole_cli.diagnostics.locomotion as loco

    monkeypatch.setattr(loco, "N_STATES", 2)
    out = tmp_path / "ranking.json"
    result = CliRunner().invoke(loco.app, ["ranking", "--env", "cheetah", "--family", "malfunction", "--model",
                                           f"mole_cli/priors/cheetah-malfunction/{kind}.safetensors",
                                           "--states", "random", "--adapt", "--draws", "2", "--json", str(out)])
    assert result.exit_code == 0, result.output
    row = json.loads(out.read_text())[0]
    assert row["n_states"] == 4 and row["adapt_k"] == 64 and row["adapt_lr"] == pytest.approx(lr)
    assert row["adapted_minus_unadapted"] == pytest.approx(row["spearman_adapted"] - row["spearman"], abs=1e-9)


def test_ranking_cli_refuses_no_draws():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "mole_cli.diagnostics.locomotion", "ranking", "--env", "cheetah",
                           "--family", "malfunction", "--model", "mole_cli/priors/cheetah-malfunction/mbrl.safetensors",
                           "--draws", "0"], capture_output=True, text=True)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1].endswith("--draws must be >= 1, got 0")
