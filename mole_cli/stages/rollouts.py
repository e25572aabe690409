"""Simulate and record: rollouts under tasks from a family's training distribution.

A policy is either uniform random actions or MPC through an agent; with a MAML prior the agent
k-shot adapts the model on the last K transitions every step (GrBAL-style on-policy collection,
paper Sec. 6 (5)). Rollout r of a collection is reset with a seed derived from (seed, r), so the
same seed gives the same data. Used by `mole collect`, the MBRL loop and the diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.planning.agent import Agent
from mole_cli.progress import progress
from mole_cli.runtime import derive_seeds
from tasks.base import DEFAULT_SCORE, MoleEnv

Policy = Callable[[MoleEnv, np.ndarray], np.ndarray]


def task_param_vector(task, width: int) -> np.ndarray:
    """A task's perturbation values (sorted keys, raveled), NaN-padded to ``width``."""
    values = [np.ravel(np.asarray(task.perturbation[k], dtype=np.float64)) for k in sorted(task.perturbation)]
    flat = np.concatenate(values) if values else np.zeros(0)
    out = np.full(width, np.nan)
    out[: min(width, flat.size)] = flat[:width]
    return out


@dataclass
class AgentPolicy:
    """MPC through an ``Agent`` (its method decides how the model adapts online), planning on ``score``."""

    agent: Agent
    score: str = DEFAULT_SCORE

    def __call__(self, env: MoleEnv, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs, env.score_fn(self.score)).action


def run_rollout(env: MoleEnv, steps: int, seed: int, policy: "Policy | None",
                action_rng: np.random.Generator, param_width: int, observe: Callable | None = None):
    """One rollout; returns (obs (T+1,S), actions (T,A), task labels, task params (T,P), rewards)."""
    obs, info = env.reset(seed=seed)
    observations, actions, labels, params, rewards = [obs], [], [], [], []
    for _ in range(steps):
        if policy is None:
            action = action_rng.uniform(env.action_space.low, env.action_space.high)
        else:
            action = policy(env, obs)
        action = np.clip(action, env.action_space.low, env.action_space.high)  # what the env applies
        next_obs, reward, _, _, info = env.step(action)
        if observe is not None:
            observe(obs, action, next_obs)
        observations.append(next_obs)
        actions.append(action)
        labels.append(info["task"])
        params.append(task_param_vector(env.task, param_width))
        rewards.append(reward)
        obs = next_obs
    return np.array(observations), np.array(actions), labels, np.array(params), np.array(rewards)


def param_width(env: MoleEnv) -> int:
    """Width of the per-row task-parameter vector: the widest named task of the family."""
    return max((sum(int(np.size(v)) for v in t.perturbation.values()) for t in env.family.tasks.values()),
               default=0)


def collect(env: MoleEnv, rollouts: int, steps: int, seed: int, stream: int = 0,
            make_policy: Callable[[], tuple[Policy, Callable | None]] | None = None,
            iteration: int = 0, label: str = "collect",
            task_stream: int | None = None) -> tuple[RolloutBuffer, list[float]]:
    """``rollouts`` rollouts of ``steps`` control steps, each under a freshly sampled training task.

    ``make_policy`` builds a fresh (policy, observe) pair per rollout (None: random actions).
    With ``task_stream``, rollout r runs under the task that rollout r of a collection on that
    stream (same seed) samples, from this stream's reset: the same tasks, other trajectories.
    Returns the buffer and each rollout's return.
    """
    width = param_width(env)
    buf = RolloutBuffer(env.observation_space.shape[0], env.action_space.shape[0])
    returns = []
    seeds = derive_seeds(seed, rollouts, stream)
    task_seeds = derive_seeds(seed, rollouts, task_stream) if task_stream is not None else [None] * rollouts
    fixed = env.fixed_schedule
    with progress() as bar:
        task = bar.add_task(label, total=rollouts)
        for r, (s, ts) in enumerate(zip(seeds, task_seeds)):
            if ts is not None:
                env.fixed_schedule = fixed
                env.reset(seed=ts)
                env.fixed_schedule = env.schedule
            policy, observe = make_policy() if make_policy else (None, None)
            try:
                obs, act, labels, params, rewards = run_rollout(env, steps, s, policy, np.random.default_rng(s),
                                                                width, observe)
            finally:
                env.fixed_schedule = fixed
            buf.add(obs, act, labels, iteration=iteration, extras={"task_params": params} if width else None)
            returns.append(float(rewards.sum()))
            bar.advance(task)
    return buf, returns
