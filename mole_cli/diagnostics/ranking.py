"""Model quality where planning needs it: does a model rank action sequences by their true progress?

Per held-out state, the Spearman correlation between the model's predicted and the simulator's
H-step forward progress of the centre of mass (along the commanded heading) over random action
sequences. The states come from random times of rollouts under the family's training tasks, with
uniform random actions or a given policy. With the transitions that led to each state kept
(``held_out_states_with_recent``), a model adapted on them, as k-shot adaptation would at that moment
of a trial, is ranked on the same sequences as itself unadapted (``adapted_correlations``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable

import numpy as np
import torch

from mole_cli.learning.functional import Params, StepSize
from mole_cli.learning.transitions import Transitions
from mole_cli.planning.planner import PlannerConfig

N_STATES = 24
N_SEQUENCES = 256

#: (physics state, observation, task) at one moment of a held-out rollout.
HeldOutState = tuple[np.ndarray, np.ndarray, object]


def com_xy(env, obs: np.ndarray) -> np.ndarray:
    """The whole robot's centre of mass in the ground plane. Shapes: (..., S) -> (..., 2)."""
    names = list(env.obs_names)
    y = obs[..., names.index("com_y")] if "com_y" in names else np.zeros(obs.shape[:-1])
    return np.stack([obs[..., names.index("com_x")], y], axis=-1)


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Rank correlation of two samples (no ties expected: continuous values)."""
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def _draw(env, n_states: int, seed: int, rollout_steps: int, burn_in: int,
          policy: Callable[[np.ndarray], np.ndarray] | None, keep: int) -> list[tuple[HeldOutState, Transitions | None]]:
    import mujoco

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n_states:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        stop = int(rng.integers(burn_in, rollout_steps))
        recent: deque = deque(maxlen=max(keep, 1))
        for _ in range(stop):
            action = policy(obs) if policy else rng.uniform(env.action_space.low, env.action_space.high)
            nxt, *_ = env.step(action)
            recent.append((obs, action, nxt))
            obs = nxt
        state = np.empty(mujoco.mj_stateSize(env.model, spec))
        mujoco.mj_getState(env.model, env.data, state, spec)
        window = None
        if keep:
            window = Transitions(*(torch.as_tensor(np.stack(x), dtype=torch.float32) for x in zip(*recent)))
        out.append(((state, obs, env.task), window))
    return out


def held_out_states(env, n_states: int, seed: int, rollout_steps: int = 300, burn_in: int = 50,
                    policy: Callable[[np.ndarray], np.ndarray] | None = None) -> list[HeldOutState]:
    """(physics state, obs, task) at random times of rollouts under training tasks, with uniform
    random actions or with ``policy(obs) -> action`` (e.g. the planner on the model itself)."""
    return [s for s, _ in _draw(env, n_states, seed, rollout_steps, burn_in, policy, keep=0)]


def held_out_states_with_recent(env, n_states: int, seed: int, k: int, rollout_steps: int = 300,
                                burn_in: int = 50, policy: Callable[[np.ndarray], np.ndarray] | None = None,
                                ) -> list[tuple[HeldOutState, Transitions]]:
    """The states ``held_out_states`` draws (the same ones, for the same arguments), each with the
    last ``k`` transitions of its rollout that led to it (fewer where the rollout is younger)."""
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    return _draw(env, n_states, seed, rollout_steps, burn_in, policy, keep=k)


def ranking_correlation(env, model, params, n_states: int = N_STATES, n_sequences: int = N_SEQUENCES,
                        horizon: int = PlannerConfig.horizon, seed: int = 0,
                        policy: Callable[[np.ndarray], np.ndarray] | None = None, sequences: str = "uniform") -> float:
    """Mean over held-out states of ``state_correlations``."""
    return float(np.nanmean(state_correlations(env, model, params, n_states, n_sequences, horizon, seed,
                                               policy, sequences)))


def state_correlations(env, model, params: Params | list[Params] | None, n_states: int = N_STATES,
                       n_sequences: int = N_SEQUENCES, horizon: int = PlannerConfig.horizon, seed: int = 0,
                       policy: Callable[[np.ndarray], np.ndarray] | None = None,
                       sequences: str = "uniform", states: list[HeldOutState] | None = None) -> list[float]:
    """Per held-out state, Spearman(predicted, true H-step forward progress of the centre of mass
    along the heading) over ``n_sequences`` random action sequences: uniform in the action box, or
    (``gait``) gaits of the robot's family, uniform in its box, from a random phase. States come
    from random-action rollouts, or from rollouts of ``policy``, or are given: ``states``, as
    ``held_out_states`` returns, taken in ``env``'s current model. ``params`` is one parameter set
    for every state or a list of one per state. The sequences depend on ``seed`` and the states
    only, so two calls that differ in ``params`` rank the same sequences."""
    drawn = states if states is not None else held_out_states(env, n_states, seed, policy=policy)
    return _correlations(env, model, [params], drawn, n_sequences, horizon, seed, sequences)[0]


def _correlations(env, model, param_sets: list[Params | list[Params] | None], drawn: list[HeldOutState],
                  n_sequences: int, horizon: int, seed: int, sequences: str) -> list[list[float]]:
    """``state_correlations`` of each parameter set on the same states and sequences, the true
    progress simulated once per state."""
    import mujoco
    from mujoco import rollout

    for params in param_sets:
        if isinstance(params, list) and len(params) != len(drawn):
            raise ValueError(f"{len(params)} parameter sets for {len(drawn)} states")
    rng = np.random.default_rng(seed + 1)
    m, fs = env.model, env.frame_skip
    scratch = [mujoco.MjData(m)]
    corr: list[list[float]] = [[] for _ in param_sets]
    for i, (state, obs, task) in enumerate(drawn):
        env.apply_task(task)  # the rollout model carries the task (crippled gears); ctrl maps the rest
        heading = float(task.command.get("heading", 0.0))
        if sequences == "gait":
            fam = env.action_family()
            p = rng.uniform(fam.low.numpy(), fam.high.numpy(), (n_sequences, len(fam.names)))
            actions = fam.sequences(torch.as_tensor(p), rng.uniform(0, 2 * math.pi), horizon).transpose(0, 1).double().numpy()
        else:
            actions = rng.uniform(env.action_space.low, env.action_space.high, (n_sequences, horizon, env.action_space.shape[0]))
        ctrl = np.repeat(env.ctrl(actions), fs, axis=1)
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        rolled, sensors = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        last = horizon * fs - 1
        final = env.observe_states(rolled[:, last, 1:1 + nq], rolled[:, last, 1 + nq:1 + nq + nv],
                                   sensors[:, horizon * fs])
        direction = np.array([math.cos(heading), math.sin(heading)])
        true = (com_xy(env, final) - com_xy(env, obs)) @ direction
        a = torch.as_tensor(actions, dtype=torch.float32)
        for out, params in zip(corr, param_sets):
            here = params[i] if isinstance(params, list) else params
            with torch.no_grad():
                s = torch.as_tensor(obs, dtype=torch.float32).expand(n_sequences, -1)
                for h in range(horizon):
                    s = model.predict(here, s, a[:, h])
            pred = (com_xy(env, s.double().numpy()) - com_xy(env, obs)) @ direction
            out.append(spearman(pred, true))
    return corr


def adapted_correlations(env, model, params: Params, drawn: list[tuple[HeldOutState, Transitions]],
                         lr: StepSize, n_sequences: int = N_SEQUENCES, horizon: int = PlannerConfig.horizon,
                         seed: int = 0, sequences: str = "uniform") -> tuple[list[float], list[float]]:
    """Per state of ``drawn`` (``held_out_states_with_recent``): the correlation of the model as it
    is and after one SGD step of ``lr`` on that state's recent transitions (the k-shot update),
    both on the same action sequences and one simulation of their true progress."""
    from mole_cli.learning.maml import adapt

    stepped = [adapt(model, params, recent, lr) for _, recent in drawn]
    before, after = _correlations(env, model, [params, stepped], [s for s, _ in drawn], n_sequences, horizon,
                                  seed, sequences)
    return before, after
