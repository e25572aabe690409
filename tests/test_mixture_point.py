"""MOLe's mixture on the analytic point task's own A -> B -> A stream (paper Alg. 1).

The stream comes from ``tasks.point`` (normal, then both actuators reversed, then normal) under
±1 actions; the model is the point mass's exact parametric form with an unknown actuator gain per
axis, so a one-step proposal from the prior can land on the true gain and the test isolates the
mixture logic: exactly one new component for B, and A's component recalled when A returns.
"""

import numpy as np
import torch

import tasks
from mole_cli.learning.transitions import Transitions
from mole_cli.online.mixture import MixtureConfig, OnlineMixture
from tasks import point

K = 8


def point_gain_loss(params, batch):
    """Predicted velocity 0.8·v + dt·GAIN·(g ⊙ a) against the observed one (mean squared error)."""
    v, a, v_next = batch.obs[..., 2:], batch.action, batch.next_obs[..., 2:]
    pred = point.DAMPING * v + point.CONTROL_DT * point.GAIN * params["gain"] * a
    return ((pred - v_next) ** 2).mean()


def point_stream(schedule: str, seed: int):
    env = tasks.ENVS["point"].make("switch", schedule)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows, labels = [], []
    for _ in range(env.max_steps):
        action = rng.choice([-1.0, 1.0], size=2)
        nxt, _, _, _, info = env.step(action)
        rows.append((obs, action, nxt))
        labels.append(info["task"])
        obs = nxt
    o, a, n = (torch.tensor(np.array(x), dtype=torch.float32) for x in zip(*rows))
    return Transitions(o, a, n), labels


def test_point_a_b_a_creates_exactly_one_new_component_and_recalls_a():
    stream, labels = point_stream("aba", seed=0)
    assert labels[99] == "normal" and labels[100] == "reversed" and labels[200] == "normal"
    # dt·GAIN = 1 and a² = 1, so a proposal step of lr 1 lands on the window's gain. The M step
    # keeps the paper's β = 0.01. Since a one-step proposal here is exact, a new task needs clear
    # evidence (an MSE gap of about T·log(t/α)), or proposals adapted on windows that straddle
    # the switch spawn extra components. A sweep over 3 streams passed for (α, T, β) in
    # {(0.01, 0.3, 0.01), (0.1, 0.3, 0.01), (0.1, 0.3, 0.02), (0.01, 0.2, 0.02)}; this is one of them.
    config = MixtureConfig(alpha=0.1, lr=0.01, likelihood="temperature", temperature=0.3, proposal_lr=1.0)
    mix = OnlineMixture(point_gain_loss, {"gain": torch.ones(2)}, config)
    active, created = [], []
    for t in range(K, len(stream) + 1):
        newest = stream[t - K:t]
        older = stream[t - 2 * K:t - K] if t >= 2 * K else stream[0:0]
        step = mix.step(newest, older)
        active.append((t - 1, step.active))
        if step.created:
            created.append(t - 1)
    assert mix.n_components == 2, f"created at {created}"
    assert all(100 <= c < 100 + 2 * K + 2 for c in created)  # B is detected within a window of the switch
    by_t = dict(active)
    a_comp = by_t[90]
    b_comp = by_t[190]
    assert a_comp != b_comp
    assert all(by_t[t] == b_comp for t in range(100 + 2 * K + 2, 200))
    assert all(by_t[t] == a_comp for t in range(200 + K, 300))  # A's component is recalled
    assert (mix.components[b_comp]["gain"] < -0.3).all()  # B's component models the reversal
    assert (mix.components[a_comp]["gain"] > 0.5).all()  # A's component still models normal actuation
