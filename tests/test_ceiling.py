"""diagnostics.ceiling: the task fit finds task-specific dynamics, and only where there are some."""

import subprocess
import sys

import pytest
import torch

from mole_cli.diagnostics.ceiling import fine_tune, split_blocks, task_fit
from mole_cli.errors import MoleError
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.transitions import Transitions


def _buffer(offsets, steps=96, seed=0):
    """Rollouts of s' = s + 0.1 a + c_r (+ small noise), one offset c_r per rollout."""
    g = torch.Generator().manual_seed(seed)
    buf = RolloutBuffer(2, 1)
    for c in offsets:
        obs = [torch.randn(2, generator=g)]
        act = torch.rand(steps, 1, generator=g) * 2 - 1
        for t in range(steps):
            obs.append(obs[-1] + 0.1 * act[t] + torch.tensor(c) + 0.01 * torch.randn(2, generator=g))
        buf.add(torch.stack(obs), act, "task")
    return buf


def _pooled_fit(buf):
    """A plain model: one network fitted to every rollout's transitions together. It sees the action
    only (the drifting state would tell it the offset, as a slope under the robot does)."""
    cfg = ModelConfig(2, 1, (32, 32), input_keep=())
    model = DynamicsModel(cfg, Normaliser.identity(cfg))
    params = init_params(cfg, torch.Generator().manual_seed(0))
    _, params = list(fine_tune(model, params, buf.all_transitions(), 3e-3, [600]))[0]
    return model, params


def test_task_fit_gains_where_tasks_differ_and_not_where_they_are_alike():
    differ = _buffer([[0.3, -0.3], [-0.3, 0.3], [0.3, 0.3], [-0.3, -0.3]] * 2)
    alike = _buffer([[0.3, -0.3]] * 8)
    ratios = {}
    for name, buf in (("differ", differ), ("alike", alike)):
        model, params = _pooled_fit(buf)
        fits = task_fit(model, params, buf, m=8, blocks=3, lrs=(1e-3,), steps=(100,))
        for kind in ("same", "other"):
            ratios[name, kind] = fits[kind]["lr=0.001,steps=100"] / fits[kind]["none"]
    # The pooled model predicts the mean offset: only per-task offsets leave anything to learn, and
    # only from the task's own data (the next rollout has another offset).
    assert ratios["differ", "same"] < 0.1
    assert ratios["differ", "other"] > 1.0
    assert ratios["alike", "same"] > 0.9 and ratios["alike", "other"] > 0.9


def test_task_fit_leaves_the_given_params_alone():
    buf = _buffer([[0.2, 0.0], [0.0, 0.2]])
    model, params = _pooled_fit(buf)
    copy = {n: v.clone() for n, v in params.items()}
    task_fit(model, params, buf, m=8, blocks=2, lrs=(1e-3,), steps=(5,))
    assert all(torch.equal(copy[n], params[n]) for n in params)


def test_split_blocks_holds_out_whole_disjoint_blocks():
    t = _buffer([[0.0, 0.0]], steps=64).rollouts[0].transitions()
    fit, query = split_blocks(t, 3, 8, torch.Generator().manual_seed(0))
    assert query.obs.shape[0] == 24 and fit.obs.shape[0] == 40
    rows = {tuple(r.tolist()) for r in query.obs} | {tuple(r.tolist()) for r in fit.obs}
    assert len(rows) == 64
    with pytest.raises(MoleError, match="fewer than 9 blocks of 8"):
        split_blocks(t, 8, 8, torch.Generator())


def test_task_fit_needs_another_rollout_to_compare_with():
    buf = _buffer([[0.0, 0.0]])
    model, params = _pooled_fit(buf)
    with pytest.raises(MoleError, match="at least 2 rollouts"):
        task_fit(model, params, buf, m=8, blocks=2)


def test_cli_rejects_a_bad_count_in_one_line():
    out = subprocess.run([sys.executable, "-m", "mole_cli.diagnostics.ceiling", "--env", "cheetah",
                          "--family", "slopes", "--tasks", "0"], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["error: --tasks, --steps and --blocks must be positive; got 0, 300, 4"]


def test_cli_refuses_too_few_steps_for_the_blocks_before_any_rollout():
    out = subprocess.run([sys.executable, "-m", "mole_cli.diagnostics.ceiling", "--env", "cheetah",
                          "--family", "slopes", "--steps", "60", "--blocks", "4"], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: --steps 60 holds fewer than 5 blocks of the prior's M = 16; raise --steps or lower --blocks"]


def test_loss_is_what_the_fit_minimises():
    # fine_tune lowers the model's own loss on the batch it fits.
    buf = _buffer([[0.1, -0.1]])
    cfg = ModelConfig(2, 1, (8,))
    model = DynamicsModel(cfg, Normaliser.identity(cfg))
    params = init_params(cfg, torch.Generator().manual_seed(1))
    batch: Transitions = buf.all_transitions()
    losses = [float(model.loss(p, batch)) for _, p in fine_tune(model, params, batch, 1e-2, [1, 50])]
    assert losses[1] < losses[0] < float(model.loss(params, batch))


def test_task_fit_again_keeps_what_the_task_teaches_and_drops_what_the_trajectory_does():
    offsets = [[0.3, -0.3], [-0.3, 0.3], [0.3, 0.3], [-0.3, -0.3]] * 2
    buf = _buffer(offsets)
    model, params = _pooled_fit(buf)
    ratios = {}
    # A second rollout under each task (another start and noise) carries the task's offset; one
    # whose offset is not the first rollout's stands for a gain that belonged to the trajectory.
    for name, again in (("task", _buffer(offsets, seed=1)), ("trajectory", _buffer(offsets[1:] + offsets[:1], seed=1))):
        fits = task_fit(model, params, buf, m=8, blocks=3, lrs=(1e-3,), steps=(100,), again=again)
        ratios[name] = fits["again"]["lr=0.001,steps=100"] / fits["again"]["none"]
        assert fits["same"]["lr=0.001,steps=100"] / fits["same"]["none"] < 0.1  # the own fit gains either way
    assert ratios["task"] < 0.1
    assert ratios["trajectory"] > 1.0


def test_task_fit_again_needs_one_matching_rollout_per_task():
    buf = _buffer([[0.2, 0.0], [0.0, 0.2]])
    model, params = _pooled_fit(buf)
    with pytest.raises(MoleError, match="one per task"):
        task_fit(model, params, buf, m=8, blocks=2, lrs=(1e-3,), steps=(5,), again=_buffer([[0.2, 0.0]]))


def test_collect_on_a_task_stream_repeats_the_tasks_not_the_trajectories():
    import numpy as np

    import tasks
    from mole_cli.stages.rollouts import collect

    env = tasks.ENVS["point"].make("switch")
    first, _ = collect(env, 4, 6, 0, stream=7)
    again, _ = collect(env, 4, 6, 0, stream=8, task_stream=7)
    fresh, _ = collect(env, 4, 6, 0, stream=8)
    params = [[r.extras["task_params"] for r in b.rollouts] for b in (first, again, fresh)]
    assert all(np.array_equal(p, q, equal_nan=True) for p, q in zip(params[0], params[1]))
    assert not all(np.array_equal(p, q, equal_nan=True) for p, q in zip(params[0], params[2]))
    assert all(not torch.equal(a.obs, b.obs) for a, b in zip(first.rollouts, again.rollouts))
    assert env.fixed_schedule is None  # the repeat leaves the env sampling tasks again
